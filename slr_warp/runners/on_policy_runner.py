"""The training loop: collect under inference mode, compute returns, update, log, checkpoint."""

from __future__ import annotations

import time
from pathlib import Path

import torch
from rich.console import Console

from slr_warp.algorithms.captured_update import CapturedUpdate
from slr_warp.algorithms.factory import build_algorithm_and_spec, build_storage
from slr_warp.algorithms.shapes import EnvShapes
from slr_warp.kernels.reward_terms import REWARD_TERMS
from slr_warp.kernels.resets import END_REASONS
from slr_warp.runners import checkpoint as ckpt
from slr_warp.runners.captured_act import CapturedAct
from slr_warp.runners.config import TrainConfig, to_json
from slr_warp.runners.episode_stats import EpisodeStats
from slr_warp.runners.non_finite import NonFiniteGuard, NonFiniteTraining, non_finite_entries


class OnPolicyRunner:
    """Trains ``cfg.algorithm`` on ``env`` and writes TensorBoard logs and checkpoints to ``log_dir``."""

    def __init__(self, env, cfg: TrainConfig, log_dir: str | Path, console: Console | None = None,
                 distributed=None):
        self.env = env
        self.distributed = distributed
        self.is_main = distributed is None or distributed.is_main
        self.cfg = cfg
        self.log_dir = Path(log_dir)
        self.device = torch.device(env.device)
        self.console = console or Console(soft_wrap=True)  # one line per iteration, also in log files
        a = cfg.algorithm
        shapes = EnvShapes.of(env)
        self.alg, self.spec = build_algorithm_and_spec(a, shapes, self.device)
        self.spec.check_env(env)
        self.uses_history = self.spec.uses_history
        self.storage = build_storage(a, env.num_envs, shapes, self.device, spec=self.spec)
        if distributed is not None:
            distributed.broadcast_module(self.alg.policy)  # identical start on every rank
            self.alg.distributed = distributed
        self.stats = EpisodeStats(env.num_envs, REWARD_TERMS, self.device, end_reasons=END_REASONS)
        self.iteration = 0
        self._writer = None
        self._act = None  # the rollout's policy step, captured on first use where enabled
        self._update = None  # the learning phase, its minibatch step captured on first use where enabled
        self.guard = NonFiniteGuard(self.alg)  # a non-finite learning phase is rolled back, never kept
        self._at_boundary = True  # False while an iteration's rollout and update run

    # ------------------------------------------------------------------ logging
    @property
    def writer(self):
        if self._writer is None:
            from torch.utils.tensorboard import SummaryWriter

            self._writer = SummaryWriter(log_dir=str(self.log_dir), flush_secs=10)
        return self._writer

    def _synchronize(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)

    # ------------------------------------------------------------------ loop
    def collect(self) -> None:
        """Fill the rollout storage with ``num_steps_per_env`` steps of every env.

        The method's extras (privileged e_t, base velocity, ...) are read for the state the
        policy acts in, given to the policy's training path and stored with the step.
        """
        env, storage, spec = self.env, self.storage, self.spec
        with torch.inference_mode():
            if self._act is None:
                self._act = CapturedAct(self.policy_step, self.device, enabled=self.cfg.runner.capture_policy)
            for _ in range(storage.num_steps):
                obs, hist = env.obs_t, self._history()
                step, extras = self._act()
                storage.add_policy_step(
                    obs, hist, step.actions, step.log_prob, step.value, step.mean, step.std, extras=extras
                )
                _, reward, done, info = env.step(step.actions)
                storage.add_env_step(reward, done, info["time_out"], info["history"] if self.uses_history else None)
                self.stats.update(reward, done, env.episode_reward_means_t, env.episode_reset_count_t,
                                  env.episode_end_reasons())
            self.alg.compute_returns(storage, env.obs_t, self._history(), spec.read_extras(env))

    def update(self) -> dict[str, float]:
        """The learning phase on the collected rollout (PPO + the method's extensions); rolled
        back when it leaves a non-finite loss or weight (``train/skipped_updates`` counts them)."""
        self.guard.snapshot()
        warmup = self.cfg.runner.critic_warmup_iterations
        if warmup and self.iteration == warmup:  # the policy's first update after the warm-up starts small
            self.alg.learning_rate = self.cfg.algorithm.ppo.lr_min
        if self.warming_up:
            losses = self.alg.update(self.storage, critic_only=True)
        elif not self.cfg.runner.capture_update:
            losses = self.alg.update(self.storage)
        else:
            if self._update is None:  # after any checkpoint load: the optimiser's state is final here
                self._update = CapturedUpdate(self.alg, self.storage)
            losses = self._update.update()
        if not self.guard.check(losses):
            self.console.print(f"[yellow]iteration {self.iteration + 1}: non-finite losses or weights, the update "
                               f"was rolled back ({self.guard.in_a_row} in a row)[/yellow]")
        return losses

    @property
    def warming_up(self) -> bool:
        """True while the next learning phase trains the critic alone (``runner.critic_warmup_iterations``)."""
        return self.iteration < self.cfg.runner.critic_warmup_iterations

    def _history(self):
        """The env's live history view when the method reads o^H, else None."""
        return self.env.history_t if self.uses_history else None

    def policy_step(self):
        """(PolicyStep, extras) for the env's current state, read from its live views."""
        extras = self.spec.read_extras(self.env)
        return self.alg.policy.act(self.env.obs_t, self._history(), extras), extras

    def learn(self, num_iterations: int, after_iteration=None, stop=None) -> list[dict[str, float]]:
        """Run ``num_iterations`` more iterations; returns each iteration's logged scalars.

        ``after_iteration(runner, scalars) -> bool`` (one process only) is called at every
        iteration boundary, after the logging and the periodic checkpoint; True ends the run
        there, with a checkpoint of that iteration. ``stop`` (a :class:`~slr_warp.signals.StopSignal`
        of a deferred stop) ends the run the same way at the boundary after its signal came. A
        KeyboardInterrupt inside an iteration ends it at once without a checkpoint: the state in
        the middle of an iteration cannot be resumed exactly, and the last checkpoint stays the
        newest one.
        """
        if self.is_main:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            ckpt.remove_stale_temporaries(self.log_dir)  # of a process killed while it saved
            ckpt.write_text_atomic(self.log_dir / "config.json", to_json(self.cfg))
        if self.iteration == 0 and self.cfg.runner.random_episode_start:
            self.env.spread_episode_steps()  # a fresh run; a resumed one carries its env state
        history = []
        start = time.perf_counter()
        first = self.iteration
        last = self.iteration + num_iterations
        steps_per_iteration = self.storage.num_steps * self.env.num_envs
        try:
            self._loop(num_iterations, history, start, first, last, steps_per_iteration, after_iteration, stop)
        except KeyboardInterrupt:
            if self.is_main:
                held = ckpt.checkpoints_by_iteration(self.log_dir)
                newest = f"the newest is {held[max(held)].name}" if held else "none was written"
                if self._at_boundary and self.iteration in held:
                    told = f"after iteration {self.iteration}: its checkpoint {held[self.iteration].name} is written"
                elif self._at_boundary:
                    told = (f"at the end of iteration {self.iteration}, before its checkpoint was complete: not "
                            f"written ({newest})")
                else:
                    told = f"during iteration {self.iteration + 1}: no checkpoint written ({newest})"
                self.console.print(f"stopped at once {told}")
        if self.is_main:
            self.writer.flush()
        return history

    def _loop(self, num_iterations: int, history: list, start: float, first: int, last: int,
              steps_per_iteration: int, after_iteration=None, stop=None) -> None:
        for _ in range(num_iterations):
            self._at_boundary = False
            t0 = time.perf_counter()
            self.collect()
            self._synchronize()
            t1 = time.perf_counter()
            losses = self.update()
            self._synchronize()
            t2 = time.perf_counter()
            self.iteration += 1
            self._at_boundary = True
            scalars = {f"loss/{k}": v for k, v in losses.items() if k != "lr"}
            scalars["train/learning_rate"] = losses["lr"]
            scalars["train/action_std"] = float(self.alg.policy.action_std.detach().mean())
            scalars["train/skipped_updates"] = float(self.guard.skipped)
            scalars["train/critic_warmup"] = float(self.iteration <= self.cfg.runner.critic_warmup_iterations)
            scalars.update(self.stats.summary())
            scalars["perf/collection_time"] = t1 - t0
            scalars["perf/learning_time"] = t2 - t1
            scalars["perf/env_steps_per_s"] = steps_per_iteration / (t2 - t0)
            if self.distributed is not None:
                scalars["perf/total_env_steps_per_s"] = scalars["perf/env_steps_per_s"] * self.distributed.world_size
            scalars["train/diverged_worlds"] = float(self.env.diverged_count_t[0])
            scalars["train/clamped_contacts"] = float(self.env.clamped_contacts())
            usage = self.env.solver_usage()
            scalars["perf/contact_buffer_use"] = usage["contacts"]
            scalars["perf/constraint_buffer_use"] = usage["constraints"]
            if max(usage.values()) >= 1.0 and self.is_main:
                self.console.print(
                    "[yellow]MuJoCo-Warp buffers are full (contacts dropped): raise env.solver.nconmax/njmax[/yellow]"
                )
            level = self.env.mean_terrain_level()
            if level is not None:
                scalars["terrain/mean_level"] = level
            max_command = self.env.max_command_x()
            if max_command is not None:
                scalars["curriculum/max_command_x"] = max_command
            history.append(scalars)
            if not self.is_main:
                continue
            for key, value in scalars.items():
                self.writer.add_scalar(key, value, self.iteration)
            self._print(scalars, first, last, time.perf_counter() - start)
            saved = self.iteration % self.cfg.runner.save_interval == 0 or self.iteration == last
            if saved:
                self.save(self.log_dir / f"model_{self.iteration}.pt")
            stopping = after_iteration is not None and after_iteration(self, scalars)
            if stop is not None and stop.signum is not None:
                self.console.print(f"interrupted at iteration {self.iteration}: writing a checkpoint")
                stopping = True
            if stopping:
                if not saved:
                    self.save(self.log_dir / f"model_{self.iteration}.pt")
                return

    def _print(self, s: dict[str, float], first: int, last: int, elapsed: float) -> None:
        done = self.iteration - first
        eta = elapsed / max(done, 1) * (last - self.iteration)
        reward = s.get("episode/reward", float("nan"))
        length = s.get("episode/length", float("nan"))
        level = s.get("terrain/mean_level")
        level_text = f" level {level:4.2f}" if level is not None else ""
        surrogate = s.get("loss/surrogate", float("nan"))
        policy_text = "critic warm-up" if s.get("train/critic_warmup") else f"surr {surrogate:+.4f}"
        self.console.print(
            f"[bold]it {self.iteration:>5}/{last}[/bold]  {s['perf/env_steps_per_s']:>9.0f} steps/s  "
            f"reward {reward:8.3f}  ep len {length:6.1f}{level_text}  "
            f"value {s['loss/value']:.4f}  {policy_text}  "
            f"std {s['train/action_std']:.3f}  ETA {eta:6.0f} s",
            highlight=False,
        )

    # ------------------------------------------------------------------ checkpoints
    def save(self, path: str | Path) -> None:
        """Everything needed to continue exactly: model, optimiser, lr, iteration, RNG, env state."""
        payload = {
            "iteration": self.iteration,
            "config": to_json(self.cfg),
            "algorithm": self.alg.state_dict(),
            "env": self.env.state_dict(),
            "episode_stats": self.stats.state_dict(),
            "rng": {"torch": torch.get_rng_state()},
        }
        if self.device.type == "cuda":
            payload["rng"]["cuda"] = torch.cuda.get_rng_state(self.device)
        bad = non_finite_entries(payload["algorithm"])
        if bad:  # never a checkpoint that would resume into NaN
            raise NonFiniteTraining(f"not writing {path}: non-finite values in {', '.join(bad[:5])}")
        ckpt.write_atomic(Path(path), payload)

    def load(self, path: str | Path, state: dict | None = None) -> None:
        """Resume from a checkpoint written by :meth:`save` for the same configuration, or start
        from the weights of one without run state (an imported policy, iteration 0).

        ``state``: the checkpoint at ``path`` already read (:func:`checkpoint.read`, on any
        device), so that it is not read twice; its tensors are copied to this run's devices.
        """
        if state is None:
            state = ckpt.read(Path(path), map_location=self.device)
        ckpt.check_compatible(state, self.cfg)
        if ckpt.starts_from_weights(state):  # an imported policy: a new run from its weights
            self.alg.load_state_dict(state["algorithm"], load_optimizer=False)
            return
        try:
            self.alg.load_state_dict(state["algorithm"])
            if self.is_main:  # the checkpoint holds rank 0's envs; other ranks keep their own
                self.env.load_state_dict(state["env"])
                if "episode_stats" in state:  # absent from checkpoints written before it was saved
                    self.stats.load_state_dict(state["episode_stats"])
            torch.set_rng_state(state["rng"]["torch"].cpu())
            if "cuda" in state["rng"] and self.device.type == "cuda":
                torch.cuda.set_rng_state(state["rng"]["cuda"].cpu(), self.device)
            self.iteration = int(state["iteration"])
        except (KeyError, RuntimeError, TypeError, ValueError, AttributeError) as exc:
            missing = f"no entry {exc}" if isinstance(exc, KeyError) else str(exc).splitlines()[0]
            raise ckpt.CheckpointError(f"'{path}' matches this configuration but its contents are incomplete or "
                                       f"damaged ({missing}); resume from another checkpoint of the run") from exc
