"""On-device episode statistics: accumulated every step, read once per iteration."""

from __future__ import annotations

import torch


class EpisodeStats:
    """Running per-env return and length, and totals over the episodes finished this iteration:
    mean return, length, reward terms, and the share of the episodes that ended for each reason.

    ``update`` is pure tensor arithmetic on the env's device (no host sync); ``summary`` reads the
    totals once and starts a new iteration.
    """

    def __init__(self, num_envs: int, term_names: tuple[str, ...], device: torch.device | str,
                 end_reasons: tuple[str, ...] = ()):
        self.term_names = term_names
        self.end_reasons = end_reasons
        z = lambda *s: torch.zeros(*s, device=device)  # noqa: E731
        self.episode_return = z(num_envs)
        self.episode_length = z(num_envs)
        self.finished = z(())
        self.return_sum = z(())
        self.length_sum = z(())
        self.term_sum = z(len(term_names))
        self.term_count = z(())
        self.end_count = z(len(end_reasons))

    def update(self, reward: torch.Tensor, done: torch.Tensor, term_means: torch.Tensor, term_count: torch.Tensor,
               ends: dict[str, torch.Tensor] | None = None):
        """Add one step: ``reward``/``done`` (N,), per-term means of the episodes that ended (K,),
        and ``ends``: one (N,) bool mask per name in ``end_reasons`` (why each ended episode ended)."""
        done_f = done.to(self.episode_return.dtype)
        self.episode_return += reward
        self.episode_length += 1.0
        self.finished += done_f.sum()
        self.return_sum += (self.episode_return * done_f).sum()
        self.length_sum += (self.episode_length * done_f).sum()
        count = term_count.to(self.term_sum.dtype).reshape(())
        self.term_sum += term_means * count
        self.term_count += count
        if self.end_reasons:
            self.end_count += torch.stack([ends[name].sum() for name in self.end_reasons]).to(self.end_count.dtype)
        self.episode_return *= 1.0 - done_f
        self.episode_length *= 1.0 - done_f

    def summary(self) -> dict[str, float]:
        """Means over the episodes that finished since the last call (empty if none did)."""
        finished = float(self.finished)
        out: dict[str, float] = {}
        if finished > 0:
            out["episode/reward"] = float(self.return_sum) / finished
            out["episode/length"] = float(self.length_sum) / finished
            fractions = (self.end_count / finished).tolist()
            out.update({f"episode/end_{name}": value for name, value in zip(self.end_reasons, fractions)})
        count = float(self.term_count)
        if count > 0:
            means = (self.term_sum / count).tolist()
            out.update({f"episode/rew_{name}": value for name, value in zip(self.term_names, means)})
        for t in (self.finished, self.return_sum, self.length_sum, self.term_sum, self.term_count, self.end_count):
            t.zero_()
        return out

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The running return and length of every env's episode (what a resumed run continues)."""
        return {"episode_return": self.episode_return.clone(), "episode_length": self.episode_length.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        for name in ("episode_return", "episode_length"):
            getattr(self, name).copy_(state[name])
