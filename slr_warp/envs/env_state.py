"""Save and restore everything a Go2Env carries from step to step (for exact resume)."""

from __future__ import annotations

import torch
import warp as wp

import newton


def carried_arrays(env) -> dict[str, wp.array]:
    """Every array whose value carries from one step to the next (the env's full state): the
    physics state, the step counter and what each of ``env.features`` names."""
    arrays = {
        "joint_q": env.state_0.joint_q,
        "joint_qd": env.state_0.joint_qd,
        "qacc_warmstart": env.solver.mjw_data.qacc_warmstart,
        "step_counter": env.step_counter,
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
    """Restore a :meth:`state_dict`; shapes must match (same env count and model).

    The randomised model properties are handed to the solver again; the contact damping
    (restitution) is restored after that, since the solver rewrites it from the materials.
    """
    arrays = carried_arrays(env)
    for name, array in arrays.items():
        if name not in state:
            raise KeyError(f"env state lacks '{name}'")
        view = wp.to_torch(array)
        value = state[name]
        if tuple(value.shape) != tuple(view.shape):
            raise ValueError(f"env state '{name}' has shape {tuple(value.shape)}, this env {tuple(view.shape)}")
        view.copy_(value.to(view.device))
    with wp.ScopedDevice(env.device):
        env.solver.notify_model_changed(
            newton.ModelFlags.BODY_INERTIAL_PROPERTIES | newton.ModelFlags.SHAPE_PROPERTIES
        )
    wp.to_torch(arrays["geom_solref"]).copy_(state["geom_solref"].to(env.obs_t.device))
