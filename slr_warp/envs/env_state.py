"""Save and restore everything a Go2Env carries from step to step (for exact resume): the physics
state and what each of the env's features names (``Feature.carried_arrays``)."""

from __future__ import annotations

import torch
import warp as wp


def carried_arrays(env) -> dict[str, wp.array]:
    """Every array whose value carries from one step to the next (the env's full state): the
    physics state and what each of ``env.features`` names."""
    arrays = {
        "joint_q": env.state_0.joint_q,
        "joint_qd": env.state_0.joint_qd,
        "qacc_warmstart": env.solver.mjw_data.qacc_warmstart,
        # derived from the state, but kept so that a restored env reads exactly as it did
        "body_q": env.state_0.body_q,
        "body_qd": env.state_0.body_qd,
    }
    for feature in env.features:
        for name, array in feature.carried_arrays().items():
            if name in arrays:
                raise ValueError(f"two parts of the env save an array named '{name}'")
            arrays[name] = array
    return arrays


def state_dict(env) -> dict[str, torch.Tensor]:
    """Copies of the env's full state, so that a resumed run continues the same trajectories."""
    return {name: wp.to_torch(a).clone() for name, a in carried_arrays(env).items()}

def load_state_dict(env, state: dict[str, torch.Tensor]) -> None:
    """Restore a :meth:`state_dict`; shapes must match (same env count and model), after each
    feature has brought an older state to its shapes (``Feature.upgrade_state``). Then every
    feature brings what depends on its arrays in line (``Feature.after_load``)."""
    arrays = carried_arrays(env)
    for feature in env.features:
        state = feature.upgrade_state(state)
    for name, array in arrays.items():
        if name not in state:
            raise KeyError(f"env state lacks '{name}'")
        view = wp.to_torch(array)
        value = state[name]
        if tuple(value.shape) != tuple(view.shape):
            raise ValueError(f"env state '{name}' has shape {tuple(value.shape)}, this env {tuple(view.shape)}")
        view.copy_(value.to(view.device))
    with wp.ScopedDevice(env.device):
        for feature in env.features:
            feature.after_load()
