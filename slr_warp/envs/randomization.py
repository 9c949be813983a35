"""Domain randomisation for Go2Env: allocates once, launches the kernels of ``kernels/randomization``."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

import newton
from slr_warp.envs.config import EnvConfig
from slr_warp.envs.feature import Feature
from slr_warp.envs.scene import RobotLayout
from slr_warp.kernels import randomization as dr_k


class DomainRandomizer(Feature):
    """Per-env model and perturbation randomisation (the actuation drawn at resets is the PD
    control's, :meth:`PDController.randomize`).

    Privileged quantities (what the paper's baselines may observe) are kept per env:
    ``friction`` (N,) [-1 when not randomised: nominal materials], ``restitution`` (N,),
    ``payload`` (N,) [kg], ``com_offset`` (N,) wp.vec3 [m].
    """

    def __init__(self, cfg: EnvConfig, model: newton.Model, solver, layout: RobotLayout, device: str):
        self.cfg = cfg
        self.r = cfg.randomization
        self.model = model
        self.solver = solver
        self.layout = layout
        self.device = device
        n = cfg.num_envs
        self.num_envs = n
        self._model_draws = 0
        # nominal values of world 0 (every world starts as a copy of the same robot)
        b, s = layout.body_stride, layout.shape_stride
        self.nominal_mass = wp.array(model.body_mass.numpy()[:b], dtype=float, device=device)
        self.nominal_com = wp.array(model.body_com.numpy()[:b], dtype=wp.vec3, device=device)
        self.nominal_inertia = wp.array(model.body_inertia.numpy()[:b], dtype=wp.mat33, device=device)
        self.nominal_mu = wp.array(model.shape_material_mu.numpy()[:s], dtype=float, device=device)
        self.friction = wp.full(n, -1.0, dtype=float, device=device)
        self.restitution = wp.zeros(n, dtype=float, device=device)
        self.payload = wp.zeros(n, dtype=float, device=device)
        self.com_offset = wp.zeros(n, dtype=wp.vec3, device=device)
        self.external_force = wp.zeros(n, dtype=wp.vec3, device=device)
        # physics substeps the current external force still acts for, from the next step's start
        self.external_force_left = wp.zeros(n, dtype=wp.int32, device=device)
        self._ground_shapes = np.nonzero(model.shape_world.numpy() < 0)[0]

    @property
    def model_randomized(self) -> bool:
        r = self.r
        return any((r.trunk_mass, r.link_mass, r.com_offset, r.payload, r.friction, r.restitution))

    def randomize_model(self) -> None:
        """Draw masses, CoM, payload, friction and restitution for every env and tell the solver.

        Not captured in the step graph (the solver recomputes derived constants): call it at
        start-up and, if wanted, between iterations.
        """
        if not self.model_randomized:
            return
        r, m, lay = self.r, self.model, self.layout
        robot_shapes = lay.shape_stride * self.num_envs
        shape_mu = m.shape_material_mu[:robot_shapes]
        wp.launch(
            dr_k.randomize_model_kernel,
            dim=self.num_envs,
            inputs=[
                self.nominal_mass, self.nominal_com, self.nominal_inertia, self.nominal_mu,
                lay.body_stride, lay.shape_stride, lay.base_body,
                wp.vec4i(int(r.trunk_mass), int(r.link_mass), int(r.com_offset), int(r.payload)),
                wp.vec2(*r.trunk_mass_factor), wp.vec2(*r.link_mass_factor), wp.vec2(*r.com_offset_range),
                wp.vec2(*r.payload_mass), int(r.friction), wp.vec2(*r.friction_range), r.ground_friction,
                int(r.restitution), wp.vec2(*r.restitution_range), self.cfg.seed, self._model_draws,
            ],
            outputs=[
                m.body_mass, m.body_inv_mass, m.body_com, m.body_inertia, m.body_inv_inertia, shape_mu,
                self.friction, self.restitution, self.payload, self.com_offset,
            ],
            device=self.device,
        )
        self._model_draws += 1
        if r.friction:
            # MuJoCo takes the larger friction of two touching geoms: a frictionless ground lets
            # the robot's shapes (holding the robot-ground mean) decide every contact.
            mu = m.shape_material_mu.numpy()
            mu[self._ground_shapes] = 0.0
            m.shape_material_mu.assign(mu)
        self.solver.notify_model_changed(
            newton.ModelFlags.BODY_INERTIAL_PROPERTIES | newton.ModelFlags.SHAPE_PROPERTIES
        )
        if r.restitution:
            solref = self.solver.mjw_model.geom_solref
            wp.launch(
                dr_k.restitution_kernel,
                dim=solref.shape,
                inputs=[self.restitution, r.ground_restitution, r.restitution_min_damping_ratio],
                outputs=[solref],
                device=self.device,
            )

    def perturb(self, episode_step: wp.array, joint_qd: wp.array, step_counter: wp.array) -> None:
        """Velocity pushes and external forces on their intervals (captured in the step)."""
        r, dt = self.r, self.cfg.policy_dt
        force_substeps = max(1, round(r.external_force_duration_s / self.cfg.sim_dt))
        wp.launch(
            dr_k.perturbation_kernel,
            dim=self.num_envs,
            inputs=[
                episode_step, self.layout.dof_stride, int(r.push), max(1, math.ceil(r.push_interval_s / dt)),
                r.push_velocity_xy, int(r.external_force), max(1, round(r.external_force_interval_s / dt)),
                wp.vec2(*r.external_force_range), force_substeps, self.cfg.decimation, self.cfg.seed, step_counter,
            ],
            outputs=[joint_qd, self.external_force, self.external_force_left],
            device=self.device,
        )

    def restart(self) -> None:
        """Clear the external force (as before the first step)."""
        self.external_force.zero_()
        self.external_force_left.zero_()

    def after_load(self) -> None:
        """Hand the restored model properties to the solver. The solver rewrites the contact damping
        (restitution) from the materials then, so the restored one is put back after that."""
        solref = self.solver.mjw_model.geom_solref
        restored = wp.clone(solref)
        self.solver.notify_model_changed(
            newton.ModelFlags.BODY_INERTIAL_PROPERTIES | newton.ModelFlags.SHAPE_PROPERTIES
        )
        wp.copy(solref, restored)

    def carried_arrays(self) -> dict[str, wp.array]:
        """The per-env draws and the model properties they changed (the solver's contact damping included)."""
        m = self.model
        return {
            "external_force": self.external_force,
            "external_force_left": self.external_force_left, "friction": self.friction,
            "restitution": self.restitution, "payload": self.payload, "com_offset": self.com_offset,
            "body_mass": m.body_mass, "body_inv_mass": m.body_inv_mass, "body_com": m.body_com,
            "body_inertia": m.body_inertia, "body_inv_inertia": m.body_inv_inertia,
            "shape_material_mu": m.shape_material_mu, "geom_solref": self.solver.mjw_model.geom_solref,
        }
