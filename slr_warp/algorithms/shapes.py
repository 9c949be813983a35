"""The sizes of what the learning code reads from an env, as one named value."""

from __future__ import annotations

from typing import NamedTuple


class EnvShapes(NamedTuple):
    """Per-env sizes: o_t (``obs_dim``), a_t (``action_dim``), the rows of o^H (``history_length``),
    e_t (``privileged_dim``) and the height scan (``height_scan_dim``, 0 when the env has none).
    For the Go2 env: 45, 12, 10, 10, 187 (see :meth:`of`)."""

    obs_dim: int
    action_dim: int
    history_length: int
    privileged_dim: int
    height_scan_dim: int

    @classmethod
    def of(cls, env) -> EnvShapes:
        """The sizes of a built env (``Go2Env`` or anything with its attributes)."""
        scan = getattr(env, "height_scan_t", None)
        return cls(int(env.num_obs), int(env.num_actions), int(env.history_length), int(env.privileged_t.shape[1]),
                   0 if scan is None else int(scan.shape[1]))
