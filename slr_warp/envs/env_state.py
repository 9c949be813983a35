"""Save and restore everything a Go2Env carries from step to step (for exact resume)."""

from __future__ import annotations

import torch
import warp as wp

import newton


def carried_arrays(env) -> dict[str, wp.array]:
    """Every array whose value carries from one step to the next (the env's full state)."""
    arrays = {
        "joint_q": env.state_0.joint_q,
        "joint_qd": env.state_0.joint_qd,
        "qacc_warmstart": env.solver.mjw_data.qacc_warmstart,
        "actions": env.actions,
        "actions_prev": env.actions_prev,
        "actions_prev2": env.actions_prev2,
        "joint_vel": env.joint_vel,
        "commands": env.commands,
        "heading_target": env.heading_target,
        "command_ranges": env.command_curriculum.ranges,
        "command_curriculum_tally": env.command_curriculum.tally,
        "episode_step": env.episode_step,
        "step_counter": env.step_counter,
        "diverged_count": env.diverged_count,
        "episode_sums": env.reward_computer.episode_sums,
        "obs": env.obs,
        "history": env.history,
        "spawn_origin": env.spawn_origin,
        "kp": env.kp,
        "kd": env.kd,
        "motor_strength": env.motor_strength,
        "joint_targets_prev": env.joint_targets_prev,
        "delay": env.randomizer.delay,
        "external_force": env.randomizer.external_force,
        "external_force_left": env.randomizer.external_force_left,
        "friction": env.randomizer.friction,
        "restitution": env.randomizer.restitution,
        "payload": env.randomizer.payload,
        "com_offset": env.randomizer.com_offset,
        "body_mass": env.model.body_mass,
        "body_inv_mass": env.model.body_inv_mass,
        "body_com": env.model.body_com,
        "body_inertia": env.model.body_inertia,
        "body_inv_inertia": env.model.body_inv_inertia,
        "shape_material_mu": env.model.shape_material_mu,
        "geom_solref": env.solver.mjw_model.geom_solref,
    }
    # derived from the state, but kept so that a restored env reads exactly as it did
    arrays.update({
        "body_q": env.state_0.body_q, "body_qd": env.state_0.body_qd, "base_pos": env.base_pos,
        "base_quat": env.base_quat, "base_lin_vel_b": env.base_lin_vel_b, "base_ang_vel_b": env.base_ang_vel_b,
        "projected_gravity": env.projected_gravity, "base_height": env.base_height, "end_base_pos": env.end_base_pos,
        "joint_pos": env.joint_pos, "foot_pos_w": env.foot_pos_w, "foot_pos_b": env.foot_pos_b,
        "foot_vel_b": env.foot_vel_b, "foot_contact": env.foot_contact, "foot_height": env.foot_height,
        "privileged": env.privileged,
    })
    if env.height_scan is not None:
        arrays["height_scan"] = env.height_scan.heights
    if env.terrain is not None:
        c = env.terrain.curriculum
        arrays.update({"terrain_levels": c.levels, "terrain_rng": c.rng_state, "terrain_mean_level": c.mean_level})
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
