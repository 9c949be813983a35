"""Batched Go2 locomotion environment on Newton (MuJoCo-Warp), all per-step work in Warp kernels.

``env.step(actions)`` takes and returns torch tensors on the env's device that share memory with
Warp arrays. One step = actions -> joint targets, ``decimation`` physics substeps each with a PD
torque kernel, then base state, terminations, rewards, resets, commands and observations. With
``use_cuda_graph`` the whole step is captured once and replayed (on CPU as well as CUDA).

Each feature owns its buffers and launches (``slr_warp/envs/<feature>.py``, kernels in
``kernels/<feature>.py``) and writes only its own buffers; this class builds them, wires their
inputs, fixes the step order and asks them (:class:`~slr_warp.envs.feature.Feature`) to act.
"""

from __future__ import annotations

import numpy as np
import torch
import warp as wp

import newton
from mujoco_warp import OverflowType
from slr_warp.envs import env_state
from slr_warp.envs.commands import CommandGenerator
from slr_warp.envs.config import EnvConfig, validate
from slr_warp.envs.contact_depth import ContactDepthLimit
from slr_warp.envs.contacts import ContactFlags
from slr_warp.envs.device import resolve_device, share_stream_with_torch
from slr_warp.envs.foot_contact import FootSurfaceContact
from slr_warp.envs.kinematics import Kinematics
from slr_warp.envs.observations import OBS_DIM, Observations
from slr_warp.envs.pd_control import PDController
from slr_warp.envs.privileged import PrivilegedObservations
from slr_warp.envs.random_streams import StepCounter
from slr_warp.envs.randomization import DomainRandomizer
from slr_warp.envs.resets import Episodes
from slr_warp.envs.rewards import RewardComputer
from slr_warp.envs.scene import build_scene, geom_foot_ids
from slr_warp.envs.terrain import HeightGrid
from slr_warp.robots import go2

ACTION_DIM = go2.JOINT_COUNT


def _view(feature: str, name: str, doc: str) -> property:
    """A read-only env attribute for ``feature.name`` (the arrays and views other code reads)."""
    return property(lambda self: getattr(getattr(self, feature), name), doc=doc)


class Go2Env:
    """N Go2 worlds in one Newton model; see the module docstring for the step."""

    num_obs = OBS_DIM
    num_actions = ACTION_DIM

    # torch views (shared memory, overwritten by the next step) and the arrays read from outside
    obs_t = _view("observations", "obs_t", "(N, 45) o_t")
    history_t = _view("observations", "history_t", "(N, H, 45) the last H observations, oldest first")
    actions_t = _view("pd_control", "actions_t", "(N, 12) a_t")
    commands = _view("command_generator", "commands", "(N,) wp.vec3 commands (vx, vy [m/s], yaw rate [rad/s])")
    commands_t = _view("command_generator", "commands_t", "(N, 3) commands")
    reward_t = _view("reward_computer", "reward_t", "(N,) reward of the last step")
    reward_terms_t = _view("reward_computer", "term_values_t", "(N, K) reward terms of the last step")
    episode_reward_means_t = _view("reward_computer", "episode_term_means_t",
                                   "(K,) mean episode sum per term of the worlds reset at the last step [1/s]")
    episode_reset_count_t = _view("reward_computer", "reset_count_t", "(1,) worlds reset at the last step")
    done_t = _view("episodes", "done_t", "(N,) int32, 1 where the episode ended at the last step")
    episode_step_t = _view("episodes", "episode_step_t", "(N,) int32 policy steps since each world's reset")
    diverged_count_t = _view("episodes", "diverged_count_t", "(1,) worlds reset for diverging so far")
    base_pos = _view("kinematics", "base_pos", "(N,) wp.vec3 base positions [m]")
    base_pos_t = _view("kinematics", "base_pos_t", "(N, 3) base positions [m]")
    end_base_pos_t = _view("kinematics", "end_base_pos_t", "(N, 3) base positions at the end of the last step, "
                                                           "before resets [m]")
    base_lin_vel_t = _view("kinematics", "base_lin_vel_t", "(N, 3) base linear velocity, base frame [m/s]")
    base_ang_vel_t = _view("kinematics", "base_ang_vel_t", "(N, 3) base angular velocity, base frame [rad/s]")
    projected_gravity = _view("kinematics", "projected_gravity", "(N,) wp.vec3 gravity direction, base frame")
    privileged_t = _view("privileged_observations", "privileged_t", "(N, 10) e_t")
    height_scan_t = _view("privileged_observations", "height_scan_t", "(N, points) height scan, or None")
    step_counter = _view("random_streams", "step_counter", "(1,) int policy steps and resets so far")

    def __init__(self, cfg: EnvConfig, device: str = "cpu", terrain=None):
        validate(cfg)
        self.cfg = cfg
        self.device = resolve_device(device)
        wp.init()
        share_stream_with_torch(self.device, cfg.cuda_stream)
        self.num_envs = cfg.num_envs
        self.history_length = cfg.observations.history_length
        self.max_episode_steps = cfg.max_episode_steps
        self.terrain = terrain

        with wp.ScopedDevice(self.device):
            self.model, self.layout = build_scene(
                cfg.num_envs, self.device, terrain, cfg.init_state.spawn_height, cfg.non_colliding_geoms
            )
            s = cfg.solver
            self.solver = newton.solvers.SolverMuJoCo(
                self.model,
                njmax=s.njmax,
                nconmax=s.nconmax,
                iterations=s.iterations,
                ls_iterations=s.ls_iterations,
                integrator=s.integrator,
                cone=s.cone,
            )
            # Hitting the solver's iteration limits is normal while robots fall; keep the printed
            # warnings to buffer overflows (which drop contacts; see solver_usage()).
            opt = self.solver.mjw_model.opt
            opt.warn_overflow = int(opt.warn_overflow) & ~int(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS)
            self.foot_surface = None
            if s.foot_contact == "surface" and terrain is not None:
                feet = geom_foot_ids(self.solver, self.layout)
                self.foot_surface = FootSurfaceContact(self.solver, feet, self.device)
            self.depth_limit = None
            if s.contact_depth_limit > 0.0:
                self.depth_limit = ContactDepthLimit(self.solver, s.contact_depth_limit, self.device)
            self.state_0 = self.model.state()
            self.state_1 = self.model.state()
            self.control = self.model.control()
            if terrain is not None:
                terrain.setup(
                    self.num_envs, self.device, episode_length_s=cfg.episode_length_s, seed=cfg.seed,
                    body_stride=self.layout.body_stride, base_body=self.layout.base_body,
                )
            self.randomizer = DomainRandomizer(cfg, self.model, self.solver, self.layout, self.device)
            self._build_features()
            self.randomizer.randomize_model()
            self.graph = None
            self._warm_up()
            if cfg.use_cuda_graph:
                self._capture()

    def _build_features(self) -> None:
        n, d, cfg, lay = self.num_envs, self.device, self.cfg, self.layout
        grid = HeightGrid.flat(device=d) if self.terrain is None else self.terrain.grid
        self.pd_control = PDController(cfg, lay, self.randomizer, d)
        self.kinematics = Kinematics(n, self.model, lay, grid, d)
        self.command_generator = CommandGenerator(cfg, d)
        self.contacts = ContactFlags(n, self.solver, lay, d)
        self.privileged_observations = PrivilegedObservations(n, grid, self.randomizer, lay, cfg.height_scan, d)
        self.episodes = Episodes(cfg, lay, None if self.terrain is None else self.terrain.env_origins, d)
        self.observations = Observations(cfg, lay, d)
        kin, pd = self.kinematics, self.pd_control
        reward_inputs = {name: getattr(kin, name) for name in (
            "base_lin_vel_b", "base_ang_vel_b", "projected_gravity", "base_height", "joint_vel", "joint_vel_prev",
            "foot_pos_b", "foot_vel_b")}
        reward_inputs.update(commands=self.command_generator.commands, actions=pd.actions,
                             actions_prev=pd.actions_prev, actions_prev2=pd.actions_prev2,
                             joint_torque=pd.joint_torques, foot_contact=self.contacts.foot_contact)
        self.reward_computer = RewardComputer(cfg.rewards, n, reward_inputs, dt_policy=cfg.policy_dt, device=d)
        self.random_streams = StepCounter(d)  # every random draw is keyed by it

    @property
    def features(self) -> tuple:
        """The parts that own buffers (each a :class:`~slr_warp.envs.feature.Feature`): their carried
        arrays with the physics state make the env's saved state; the env restarts them after its
        warm-up step and tells them when a saved state was loaded."""
        parts = (self.random_streams, self.pd_control, self.kinematics, self.contacts, self.privileged_observations,
                 self.episodes, self.command_generator, self.observations, self.reward_computer, self.randomizer)
        return parts if self.terrain is None else (*parts, self.terrain)

    # ------------------------------------------------------------------ stepping
    def _physics(self) -> None:
        """Joint targets from the actions, then ``decimation`` PD + solver substeps."""
        pd = self.pd_control
        pd.compute_targets()
        for substep in range(self.cfg.decimation):
            pd.apply_torques(self.state_0, self.control, substep)
            self.solver.step(self.state_0, self.state_1, self.control, None, self.cfg.sim_dt)
            self.state_0, self.state_1 = self.state_1, self.state_0
        pd.hold_targets()

    def _rewards(self) -> None:
        """Reward of the step just simulated (before resets), per-term episode sums for logging."""
        rc = self.reward_computer
        rc.compute()
        rc.drop_diverged(self.episodes.diverged)
        rc.reset_episode_sums(self.episodes.done, self.cfg.episode_length_s)
        self.command_generator.update_curriculum(rc.term_totals, rc.reset_count, self.step_counter)

    def _reset_done(self, shift_actions: bool, curriculum: bool) -> None:
        """Re-initialise the worlds flagged in ``done`` and clear their solver buffers.

        With ``shift_actions`` the action history of the other worlds moves on by one step; with
        ``curriculum`` the terrain curriculum moves the finished worlds (not the diverged ones) up or down
        a level first.
        """
        ep = self.episodes
        if curriculum and self.terrain is not None:
            ep.update_terrain_curriculum(self.terrain, self.state_0.body_q, self.command_generator.commands_2d)
        self.pd_control.shift_actions(ep.done, shift_actions)
        ep.reset_state(self.state_0, self.pd_control.default_joint_pos, self.step_counter)
        self.contacts.forget(ep.done)
        self.reward_computer.start_episodes(ep.done)
        self.pd_control.randomize(ep.done, self.step_counter)
        self.solver.reset(self.state_0, world_mask=ep.world_mask, flags=0)

    def _refresh_reset_worlds(self) -> None:
        """Forward kinematics of the worlds just reset, then their joint, foot and privileged state.

        The solver updates bodies only when it steps; without this, a reset world's first
        observation of e_t (and joint velocity history) would describe the previous episode.
        """
        s, priv = self.state_0, self.privileged_observations
        newton.eval_fk(self.model, s.joint_q, s.joint_qd, s, mask=self.episodes.world_mask[: self.num_envs])
        self.kinematics.update(s)
        priv.update(self.kinematics.foot_pos_w, self.contacts.foot_contact, self.episodes.done, s.body_q,
                    only_reset=True)

    def _observe(self, only_reset: bool = False) -> None:
        """Commands, o_t and the history, from the base state that ``_refresh_reset_worlds`` just
        computed for the (possibly reset) current state.

        With ``only_reset`` the worlds not flagged in ``done`` are left exactly as they were.
        """
        kin, done = self.kinematics, self.episodes.done
        self.command_generator.update(kin.base_quat, self.episodes.episode_step, self.step_counter, done, only_reset)
        self.observations.observe(
            kin.base_ang_vel_b, kin.projected_gravity, self.command_generator.commands, self.state_0,
            self.pd_control.default_joint_pos, self.pd_control.actions_prev, self.step_counter, done, only_reset,
        )
        self.random_streams.advance()

    def set_commands(self, commands: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Set (vx, vy, yaw rate) of the envs in ``mask`` (all when None) now, between steps.

        The observation and the newest history row (every row for an env just reset) see the new
        command at once. With
        ``commands.resample_time_s <= 0`` and heading mode off, commands stay as set (also across
        resets): the way to script evaluations.
        """
        with wp.ScopedDevice(self.device):
            changed = self.command_generator.set(commands, mask)
            self.observations.show_commands(self.command_generator.commands, changed, self.episodes.episode_step)

    def _step_graph_body(self) -> None:
        kin = self.kinematics
        kin.keep_joint_vel()
        self._physics()
        kin.update(self.state_0)
        kin.keep_end_base_pos()
        self.contacts.update()
        self.privileged_observations.update(kin.foot_pos_w, self.contacts.foot_contact, self.episodes.done,
                                            self.state_0.body_q)
        self.episodes.terminate(self.state_0, kin.projected_gravity, self.contacts.trunk_contact)
        self._rewards()
        self._reset_done(shift_actions=True, curriculum=True)
        self.randomizer.perturb(self.episodes.episode_step, self.state_0.joint_qd, self.step_counter)
        self._refresh_reset_worlds()
        self._observe()

    def _warm_up(self) -> None:
        """Run one step (compiles every kernel, lets the solver allocate), then start afresh.

        Afterwards every buffer that carries state between steps is as it was before the first
        step, so graph replay and eager stepping produce the same trajectories.
        """
        self.reset()
        self._step_graph_body()
        for feature in self.features:
            feature.restart()
        self.solver.reset(self.state_0, flags=0)
        self.reset()

    def _capture(self) -> None:
        """Capture one env step into a graph (replayed by ``step``)."""
        with wp.ScopedCapture(device=self.device) as capture:
            self._step_graph_body()
        self.graph = capture.graph

    def step(self, actions: torch.Tensor):
        """Advance every world by one policy step (``decimation`` physics steps).

        Args:
            actions: (num_envs, 12) float32 tensor on the env's device.

        Returns:
            (obs (N, 45), reward (N,), done (N,) int32, info) where ``info`` holds ``time_out``
            (N,), ``terminated`` (N,) and ``history`` (N, H, 45). All are views of Warp arrays,
            overwritten by the next step: clone what must be kept.
        """
        if actions.shape != self.actions_t.shape:
            raise ValueError(f"actions must have shape {tuple(self.actions_t.shape)}, got {tuple(actions.shape)}")
        self.actions_t.copy_(actions)
        with wp.ScopedDevice(self.device):
            if self.graph is not None:
                wp.capture_launch(self.graph)
            else:
                self._step_graph_body()
        return self.obs_t, self.reward_t, self.done_t, self.info

    @property
    def info(self) -> dict:
        ep = self.episodes
        return {"time_out": ep.time_out_t, "terminated": ep.terminated_t, "history": self.history_t}

    def reset(self, mask: torch.Tensor | np.ndarray | None = None):
        """Reset the worlds in ``mask`` (bool, num_envs; all when None) and observe.

        Not captured: call it between steps (e.g. at start-up or to reset a subset for evaluation).
        Returns (obs, history) views.
        """
        with wp.ScopedDevice(self.device):
            self.episodes.mark(mask)
            self._reset_done(shift_actions=False, curriculum=False)
            self._refresh_reset_worlds()
            self._observe(only_reset=True)
            self.episodes.unmark()
        return self.obs_t, self.history_t

    def spread_episode_steps(self) -> None:
        """Move every world to a uniformly random step of its episode, in [0, max_episode_steps).

        For the start of training, so that time-outs, command resamples and terrain-level changes
        come spread over the iterations instead of for the whole batch at once; each world's first
        episode is shortened by its draw. The state is not otherwise touched. Not captured: call it
        between steps. Seeded by the env's seed.
        """
        with wp.ScopedDevice(self.device):
            self.episodes.spread_episode_steps()

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Copies of the env's full state, so that a resumed run continues the same trajectories."""
        return env_state.state_dict(self)

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore a :meth:`state_dict` (same env count and model)."""
        env_state.load_state_dict(self, state)

    def randomize_model(self) -> None:
        """Redraw the randomised model properties of every env (outside the step graph)."""
        with wp.ScopedDevice(self.device):
            self.randomizer.randomize_model()

    def max_command_x(self) -> float | None:
        """Upper bound of the forward command range [m/s] (host sync), or None without the command
        curriculum."""
        return self.command_generator.curriculum.max_lin_vel_x()

    def mean_terrain_level(self) -> float | None:
        """Mean curriculum level over envs (host sync), or None on terrain without levels."""
        if self.terrain is None or not self.terrain.use_curriculum:
            return None
        return self.terrain.mean_level()

    def solver_usage(self) -> dict[str, float]:
        """Fill of MuJoCo-Warp's preallocated buffers after the last step (host sync).

        ``contacts``: contacts of all worlds / ``naconmax``; ``constraints``: the fullest world's
        constraint rows / ``njmax``. At 1.0 the buffer overflowed and contacts were dropped:
        raise ``SolverConfig.nconmax`` / ``njmax``.
        """
        d = self.solver.mjw_data
        return {
            "contacts": float(d.nacon.numpy()[0]) / d.naconmax,
            "constraints": float(d.nefc.numpy().max()) / d.njmax,
        }

    def episode_end_reasons(self) -> dict[str, torch.Tensor]:
        """Why each world's episode ended at the last step: (N,) bool masks in ``END_REASONS``
        order, one true per ended world.

        ``diverged`` (non-finite or exploding state), else ``trunk_contact`` (the trunk touched the
        terrain, when ``termination.base_contact`` is on), else ``tilt`` (the base tilted past
        ``termination.max_tilt_rad``), else ``time_out``, as the termination kernel decided them.
        Views on the device, no host sync.
        """
        return self.episodes.end_reasons()

    def clamped_contacts(self) -> int:
        """Contacts whose depth was clamped (``SolverConfig.contact_depth_limit``) so far (host sync)."""
        return 0 if self.depth_limit is None else int(self.depth_limit.clamped_count.numpy()[0])

    def diverged_worlds(self) -> int:
        """Number of world resets caused by non-finite or exploding state so far (host sync)."""
        return self.episodes.diverged_worlds()
