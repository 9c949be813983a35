"""Sim-to-sim check: the exported ONNX policy walking in plain MuJoCo (CPU, ``mujoco`` package).

The robot is our ``assets/go2/go2.xml`` with a ground plane added (friction 1.0, Newton's default
ground); the policy runs at 1 / (sim_dt * decimation) Hz (50 Hz) and a PD law
``tau = clip(Kp (q_target - q) - Kd qdot, -effort_limit, effort_limit)`` at 1 / sim_dt (200 Hz),
applied as generalised joint forces, with the gains, scales and rates of the policy's
metadata JSON; the targets follow the actions by the metadata's rule (per-joint action scale,
action filter). The observation is built as ``Go2Env`` builds it (no noise): base angular
velocity in the base frame, projected gravity, scaled commands, joint positions minus default,
joint velocities, previous raw action; the history starts filled with the first observation.
The robot starts at the spawn height with the default pose facing +x; a fall is a trunk
(base or head geometry) contact with the ground or a tilt above ``max_tilt_rad``, the env's
termination rules.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from slr_warp.robots import go2

__all__ = ["Sim2SimProtocol", "build_mujoco_model", "observation", "run_sim2sim", "targets_and_action"]

TRUNK_GEOMS = ("base_box", "head")


@dataclass(frozen=True)
class Sim2SimProtocol:
    """Command held for the whole run and how "walks" is judged.

    Attributes:
        command: (vx [m/s], vy [m/s], yaw rate [rad/s]).
        duration_s: simulated time [s].
        max_tilt_rad: tilt that counts as a fall.
        walk_fraction: walks = no fall and a distance along the commanded direction of at least
            this fraction of |v_cmd| * duration.
    """

    command: tuple[float, float, float] = (0.5, 0.0, 0.0)
    duration_s: float = 10.0
    max_tilt_rad: float = 1.0
    walk_fraction: float = 0.5


def build_mujoco_model(ground_friction: float = 1.0):
    """``mujoco.MjModel`` of go2.xml plus a ground plane."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(go2.MJCF_PATH))
    spec.worldbody.add_geom(
        name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.05],
        friction=[ground_friction, 0.005, 0.0001], contype=1, conaffinity=1,
    )  # explicit: the model's default geom class has contype 0 (robot geoms only touch terrain)
    return spec.compile()


def observation(qpos: np.ndarray, qvel: np.ndarray, command: np.ndarray, last_action: np.ndarray,
                default: np.ndarray, scales: np.ndarray, clip: float) -> np.ndarray:
    """The env's o_t (45,) float32 from MuJoCo state.

    ``qpos`` (19,): base position, quaternion (w, x, y, z), 12 joints; ``qvel`` (18,): base
    linear velocity (world frame), angular velocity (base frame, MuJoCo's free-joint
    convention), 12 joint velocities.
    """
    rotation = _rotation(qpos[3:7])
    gravity_b = rotation.T @ np.array([0.0, 0.0, -1.0])
    raw = np.concatenate([qvel[3:6], gravity_b, command, qpos[7:19] - default, qvel[6:18], last_action])
    return np.clip(raw * scales, -clip, clip).astype(np.float32)


def _rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = quat_wxyz / np.linalg.norm(quat_wxyz)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def run_sim2sim(onnx_path: str | Path, protocol: Sim2SimProtocol = Sim2SimProtocol(),
                metadata_path: str | Path | None = None) -> dict[str, Any]:
    """Run the ONNX policy in MuJoCo; returns distances [m], whether it fell and "walks".

    ``metadata_path`` defaults to the ``.json`` beside the ``.onnx`` (``export_policy`` writes both).
    """
    import mujoco
    import onnxruntime as ort

    onnx_path = Path(onnx_path)
    meta_file = Path(metadata_path or onnx_path.with_suffix(".json"))
    try:
        meta = json.loads(meta_file.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"policy metadata '{meta_file}' is not the JSON that export writes beside the .onnx ({exc})") from exc
    try:
        input_name, output_name = meta["input"]["name"], meta["output"]["name"]
        sim_dt, decimation, obs_clip = float(meta["sim_dt"]), int(meta["decimation"]), float(meta["observation_clip"])
        default = np.asarray(meta["default_joint_pos"], dtype=np.float64)
        scales = np.asarray(meta["observation_scales"], dtype=np.float64)
        kp, kd = np.asarray(meta["kp"], dtype=np.float64), np.asarray(meta["kd"], dtype=np.float64)
        effort = np.asarray(meta["effort_limit"], dtype=np.float64)
        history_length = int(meta["history_length"])
        scale = np.asarray(meta.get("joint_action_scale", [meta["action_scale"]] * 12), dtype=np.float64)
        weight, clip = float(meta.get("action_filter", 0.0)), float(meta["action_clip"])
    except (KeyError, TypeError, ValueError) as exc:
        what = f"has no entry {exc}" if isinstance(exc, KeyError) else f"holds a value of the wrong kind ({exc})"
        raise ValueError(f"policy metadata '{meta_file}' {what}: pass the .json that export writes beside the "
                         ".onnx") from exc
    try:
        session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime's own error types: not a model, a damaged file, ...
        raise ValueError(f"'{onnx_path}' is not a loadable ONNX policy ({str(exc).splitlines()[0]})") from exc
    model = build_mujoco_model()
    model.opt.timestep = sim_dt
    data = mujoco.MjData(model)
    if not 0.0 <= weight < 1.0:
        raise ValueError(f"{onnx_path}: action_filter must lie in [0, 1), the metadata says {weight}")
    command = np.asarray(protocol.command, dtype=np.float64)
    trunk = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name) for name in TRUNK_GEOMS}
    ground = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ground")

    data.qpos[:3] = (0.0, 0.0, go2.SPAWN_HEIGHT)
    data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    data.qpos[7:19] = default
    mujoco.mj_forward(model, data)
    last_action = np.zeros(12)
    history = None
    steps = int(round(protocol.duration_s / (sim_dt * decimation)))
    fell_at, heights = None, []
    for step in range(steps):
        obs = observation(data.qpos, data.qvel, command, last_action, default, scales, obs_clip)
        if history is None:  # after a reset every row holds the first observation
            history = np.repeat(obs[None], history_length, 0)
        else:
            history = np.concatenate([history[1:], obs[None]])
        out = session.run([output_name], {input_name: history[None].astype(np.float32)})[0][0].astype(np.float64)
        target, last_action = targets_and_action(
            out, output_name == "actions", last_action, default, scale, weight, clip
        )
        for _ in range(decimation):
            torque = kp * (target - data.qpos[7:19]) - kd * data.qvel[6:18]
            data.qfrc_applied[6:18] = np.clip(torque, -effort, effort)
            mujoco.mj_step(model, data)
        heights.append(float(data.qpos[2]))
        if _fallen(data, trunk, ground, protocol.max_tilt_rad):
            fell_at = (step + 1) * sim_dt * decimation
            break
    duration = steps * sim_dt * decimation
    return _summary(data, command, protocol, fell_at, duration, heights, onnx_path)


def targets_and_action(
    out: np.ndarray, out_is_action: bool, last_action: np.ndarray, default: np.ndarray, scale: np.ndarray,
    weight: float, clip: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(joint targets (12,) rad, the raw action a_t for the next observation) from the exported
    policy's output ``out``: raw actions, or targets
    ``default + scale * ((1 - w) clip(a_t) + w clip(a_(t-1)))`` inverted for a_t (exact while
    |a_t| < clip)."""
    previous = np.clip(last_action, -clip, clip)
    if out_is_action:
        return default + scale * ((1.0 - weight) * np.clip(out, -clip, clip) + weight * previous), out
    return out, ((out - default) / scale - weight * previous) / (1.0 - weight)


def _fallen(data, trunk: set[int], ground: int, max_tilt: float) -> bool:
    up_z = _rotation(data.qpos[3:7])[2, 2]
    if up_z < np.cos(max_tilt):
        return True
    for k in range(data.ncon):
        pair = {int(data.contact[k].geom1), int(data.contact[k].geom2)}
        if ground in pair and pair & trunk and data.contact[k].dist <= 0.0:
            return True
    return False


def _summary(data, command: np.ndarray, protocol: Sim2SimProtocol, fell_at: float | None, duration: float,
             heights: list[float], onnx_path: Path) -> dict[str, Any]:
    displacement = np.asarray(data.qpos[:2], dtype=np.float64).copy()
    speed = float(np.linalg.norm(command[:2]))
    direction = command[:2] / speed if speed > 0 else np.zeros(2)
    along = float(displacement @ direction)
    elapsed = fell_at if fell_at is not None else duration
    wanted = speed * duration * protocol.walk_fraction
    walks = fell_at is None and (along >= wanted if speed > 0 else True)
    return {
        "policy": str(onnx_path), "simulator": "mujoco", "command": list(protocol.command),
        "duration_s": duration, "elapsed_s": elapsed, "fell": fell_at is not None, "fall_time_s": fell_at,
        "distance_m": float(np.linalg.norm(displacement)), "distance_along_command_m": along,
        "commanded_distance_m": speed * duration, "mean_speed_along_command": along / elapsed if elapsed else 0.0,
        "mean_base_height_m": float(np.mean(heights)) if heights else None, "walks": bool(walks),
    }
