"""The reward feature's host side: the class that binds the reward inputs, allocates the reward
buffers and the terms' state once and launches ``kernels/rewards.py`` (its config,
:class:`~slr_warp.envs.config.RewardConfig`, has one weight per row of ``kernels/reward_terms.py``
and one field per parameter of the rows)."""

from __future__ import annotations

import torch
import warp as wp

from slr_warp.envs.config import RewardConfig
from slr_warp.envs.feature import Feature
from slr_warp.kernels import rewards as rk
from slr_warp.kernels.reward_terms import PARAMS, REWARD_TERMS, TERMS
from slr_warp.kernels.rewards import RewardInputs

__all__ = ["RewardComputer"]


class RewardComputer(Feature):
    """Reward buffers allocated once and one fused launch per policy step.

    ``inputs`` names the arrays the terms read (every array input of
    :class:`~slr_warp.kernels.rewards.RewardInputs`: N envs, J joints, F feet); they are read at
    every :meth:`compute`, so they must keep their addresses. The rows' parameters come from
    ``config``; ``term_state`` holds the state arrays (``TermState``) of the terms that are on.

    Outputs (Warp arrays on ``device``; wrap with ``wp.to_torch``):
        reward             (N,)   float32  total reward of the step (clipped at 0 if configured)
        term_values        (N, K) float32  weight * dt_policy * raw term, columns in REWARD_TERMS order
        episode_sums       (N, K) float32  running sum of term_values since the env's last reset
        episode_term_means (K,)   float32  written by reset_episode_sums(): mean episode sum of the
                                           reset envs divided by the episode length [1/s]
        reset_count        (1,)   int32    number of envs in the last reset_episode_sums() mask
        term_totals        (K,)   float32  their summed episode sums per term
    and torch views of the first, second, fourth and fifth: ``reward_t``, ``term_values_t``,
    ``episode_term_means_t``, ``reset_count_t``.
    """

    term_names = REWARD_TERMS

    def __init__(self, config: RewardConfig, num_envs: int, inputs: dict[str, wp.array], *, dt_policy: float,
                 joint_acc_dt: float | None = None, device: wp.DeviceLike = None):
        joint_acc_dt = dt_policy if joint_acc_dt is None else joint_acc_dt
        if not (dt_policy > 0.0 and joint_acc_dt > 0.0):
            raise ValueError(f"dt_policy and joint_acc_dt must be > 0 s, got {dt_policy}, {joint_acc_dt}")
        self.config = config
        self.num_envs = int(num_envs)
        self.device = wp.get_device(device)
        self.dt_policy = float(dt_policy)
        self.inputs = _inputs_struct(inputs, self.num_envs)
        s = self.inputs
        s.joint_acc_dt = float(joint_acc_dt)
        s.policy_dt = self.dt_policy
        for param in PARAMS:
            setattr(s, param.name, float(getattr(config, param.name)))
        self.term_state: dict[str, wp.array] = {}
        for term in TERMS:
            for state in term.state:
                array = wp.zeros(getattr(s, state.like).shape, dtype=rk.STATE_DTYPES[state.dtype], device=self.device)
                setattr(s, state.name, array)
                if getattr(config, term.name) != 0.0:  # a term that is off is not evaluated: no state to keep
                    self.term_state[state.name] = array
        k = len(REWARD_TERMS)
        self.weights = wp.array(config.weights(), dtype=float, device=self.device)
        self.reward = wp.zeros(self.num_envs, dtype=float, device=self.device)
        self.term_values = wp.zeros((self.num_envs, k), dtype=float, device=self.device)
        self.episode_sums = wp.zeros((self.num_envs, k), dtype=float, device=self.device)
        self.episode_term_means = wp.zeros(k, dtype=float, device=self.device)
        self.reset_count = wp.zeros(1, dtype=wp.int32, device=self.device)
        self.term_totals = wp.zeros(k, dtype=float, device=self.device)
        t = wp.to_torch  # torch views, made once (shared memory)
        self.reward_t, self.term_values_t = t(self.reward), t(self.term_values)
        self.episode_term_means_t, self.reset_count_t = t(self.episode_term_means), t(self.reset_count)

    def compute(self) -> wp.array:
        """Evaluate every term for every env from the current inputs; returns ``self.reward``."""
        wp.launch(
            rk.compute_rewards,
            dim=self.num_envs,
            inputs=[self.inputs, self.weights, self.dt_policy, int(bool(self.config.only_positive_rewards))],
            outputs=[self.reward, self.term_values, self.episode_sums],
            device=self.device,
        )
        return self.reward

    def drop_diverged(self, diverged: wp.array) -> None:
        """Zero the reward, terms and episode sums of the worlds flagged in ``diverged`` ((N,) int32):
        their state was not finite, so their reward may not be either."""
        wp.launch(
            rk.drop_diverged_rewards_kernel,
            dim=self.num_envs,
            inputs=[diverged],
            outputs=[self.reward, self.term_values, self.episode_sums],
            device=self.device,
        )

    def reset_episode_sums(self, reset_mask: wp.array, episode_length_s: float) -> wp.array:
        """Write per-term episode means of the masked envs, then zero their episode sums.

        reset_mask: (N,) bool, int32 or uint8; non-zero marks an env being reset.
        episode_length_s: episode length [s] to divide by (legged_gym divides by the
        maximum episode length, ``max_episode_length_s``, when it logs ``rew_<name>``).
        Returns ``self.episode_term_means`` (K,), 0 for every term if no env was masked.
        Everything stays on the device: no host synchronisation.
        """
        if reset_mask.ndim != 1 or reset_mask.shape[0] != self.num_envs:
            raise ValueError(f"reset_mask must have shape ({self.num_envs},), got {reset_mask.shape}")
        if episode_length_s <= 0.0:
            raise ValueError(f"episode_length_s must be > 0, got {episode_length_s}")
        self.term_totals.zero_()
        self.reset_count.zero_()
        wp.launch(
            rk.collect_and_reset_episode_sums,
            dim=(self.num_envs, len(REWARD_TERMS)),
            inputs=[reset_mask],
            outputs=[self.episode_sums, self.term_totals, self.reset_count],
            device=self.device,
        )
        wp.launch(
            rk.episode_term_means,
            dim=len(REWARD_TERMS),
            inputs=[self.term_totals, self.reset_count, float(episode_length_s)],
            outputs=[self.episode_term_means],
            device=self.device,
        )
        return self.episode_term_means

    def start_episodes(self, done: wp.array) -> None:
        """Zero the terms' state of the worlds in ``done`` ((N,) int32), whose episode starts."""
        for array in self.term_state.values():
            wp.launch(rk.zero_term_state_kernel, dim=array.shape, inputs=[done], outputs=[array], device=self.device)

    def restart(self) -> None:
        """Zero the running episode sums and the terms' state (as before the first step)."""
        self.episode_sums.zero_()
        for array in self.term_state.values():
            array.zero_()

    def carried_arrays(self) -> dict[str, wp.array]:
        return {"episode_sums": self.episode_sums, **self.term_state}

    def upgrade_state(self, state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Episode sums saved before terms were added to the end of the table get a zero column for
        each (those terms were not summed)."""
        sums, k = state.get("episode_sums"), len(REWARD_TERMS)
        if sums is not None and sums.ndim == 2 and sums.shape[1] < k:
            state = {**state, "episode_sums": torch.nn.functional.pad(sums, (0, k - sums.shape[1]))}
        return state


def _inputs_struct(arrays: dict[str, wp.array], n: int) -> RewardInputs:
    """A :class:`RewardInputs` holding ``arrays``, each checked against its field's dtype and N."""
    s = RewardInputs()
    wanted = {name: var.type for name, var in RewardInputs.vars.items()
              if name in rk.INPUTS and isinstance(var.type, wp.array)}
    missing, unknown = set(wanted) - set(arrays), set(arrays) - set(wanted)
    if missing or unknown:
        raise ValueError(f"reward inputs: missing {sorted(missing)}, unknown {sorted(unknown)}")
    columns: dict[type, tuple[str, int]] = {}
    for name, arr in arrays.items():
        want = wanted[name]
        if not isinstance(arr, wp.array):
            raise TypeError(f"{name} must be a wp.array, got {type(arr).__name__}")
        if arr.dtype != want.dtype:
            raise TypeError(f"{name} must have dtype {want.dtype.__name__}, got {arr.dtype.__name__}")
        if arr.ndim != want.ndim or arr.shape[0] != n:
            raise ValueError(f"{name} must be a {want.ndim}-d array with {n} rows, got shape {tuple(arr.shape)}")
        if arr.ndim == 2:  # the joint arrays share J columns, the foot arrays F
            first, cols = columns.setdefault(arr.dtype, (name, arr.shape[1]))
            if arr.shape[1] != cols:
                raise ValueError(f"{name} has {arr.shape[1]} columns where {first} has {cols}")
        setattr(s, name, arr)
    return s
