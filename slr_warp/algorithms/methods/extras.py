"""Training-only quantities: their rollout-extra names, sizes and how they are read from the env.

Every name below is a per-sample field of :class:`~slr_warp.algorithms.storage.RolloutStorage`
(``extra_fields``) and a key of ``Batch.extras`` / the policies' ``privileged`` argument.
Values are read when the policy acts, so they describe the state s_t the action was taken in.

* ``"privileged"`` (10,): e_t = [friction, restitution, 4 foot heights above the terrain [m],
  4 foot contacts (0/1)] (``env.privileged_t``);
* ``"base_lin_vel"`` (3,): base linear velocity in the body frame [m/s]
  (``env.base_lin_vel_t``, true value, no noise);
* ``"height_scan"`` (P,): terrain height minus base height at the scan points [m]
  (``env.height_scan_t``, only when the env is built with ``height_scan=True``);
* ``"privileged_valid"`` (): optional per-sample weight of the losses that regress e_t (all
  ones when absent). ``Go2Env`` refreshes e_t and the height scan of worlds right after
  their reset, so its samples need no mask; an env that cannot may store this field.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping

import torch
from torch import Tensor

PRIVILEGED = "privileged"
BASE_LIN_VEL = "base_lin_vel"
HEIGHT_SCAN = "height_scan"
PRIVILEGED_VALID = "privileged_valid"

BASE_LIN_VEL_DIM = 3


def _height_scan(env) -> Tensor:
    scan = getattr(env, "height_scan_t", None)
    if scan is None:
        raise ValueError(
            "this method's critic reads the height scan: build the env with EnvConfig.height_scan = True"
        )
    return scan


_READERS: dict[str, Callable[[object], Tensor]] = {
    PRIVILEGED: lambda env: env.privileged_t,
    BASE_LIN_VEL: lambda env: env.base_lin_vel_t,
    HEIGHT_SCAN: _height_scan,
}


def read_extras(env, names: Iterable[str]) -> dict[str, Tensor]:
    """The env's current values of ``names``: name -> (N, ...) tensor (views where possible).

    Raises:
        KeyError: an unknown name; ValueError: the env does not provide it (height scan off).
    """
    out = {}
    for name in names:
        if name not in _READERS:
            raise KeyError(f"unknown rollout extra {name!r}; known: {sorted(_READERS)}")
        out[name] = _READERS[name](env)
    return out


def check_extras(env, fields: Mapping[str, tuple[int, ...]]) -> None:
    """Raise ValueError unless ``env`` provides every field with the registered per-env shape."""
    for name, value in read_extras(env, fields).items():
        if tuple(value.shape[1:]) != tuple(fields[name]):
            raise ValueError(
                f"env's {name!r} has per-env shape {tuple(value.shape[1:])}, the method expects "
                f"{tuple(fields[name])}"
            )


def require(privileged: Mapping[str, Tensor] | None, name: str, user: str) -> Tensor:
    """``privileged[name]`` or a ValueError saying that ``user`` needs it in training."""
    if privileged is None or name not in privileged:
        raise ValueError(
            f"{user} needs the rollout extra {name!r} during training (deployed policies use "
            "act_inference, which reads proprioception only)"
        )
    return privileged[name]


def valid_mask(privileged: Mapping[str, Tensor], like: Tensor) -> Tensor:
    """(B,) float mask ``privileged_valid`` (all ones when absent), on ``like``'s device."""
    mask = privileged.get(PRIVILEGED_VALID) if privileged is not None else None
    if mask is None:
        return torch.ones(like.shape[0], device=like.device, dtype=like.dtype)
    return mask.reshape(-1).to(like.dtype)
