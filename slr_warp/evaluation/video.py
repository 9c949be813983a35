"""A video of a policy walking: the rollout of ``play`` rendered with MuJoCo's offscreen renderer.

The policy runs in the evaluation env (Newton, any device) with a command script; every
``policy steps / fps`` steps the robots' generalised positions are kept. The frames are then
drawn by ``mujoco.Renderer`` from the same MJCF (``assets/go2/go2.xml``) with the ground (a plane,
or the terrain's heightfield) and a camera that follows each robot; several robots are drawn
side by side, one tile each, with the command of the moment written on every frame. MP4 is
written through imageio's ffmpeg plugin, GIF through its Pillow plugin.

Headless rendering needs an OpenGL backend: ``MUJOCO_GL=egl`` (the default here: NVIDIA's EGL
on a GPU machine, Mesa's software EGL on a CPU machine), ``osmesa`` or, with a display, ``glfw``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from slr_warp.evaluation.command_script import DEFAULT_SCRIPT, CommandSegment
from slr_warp.evaluation.loading import EvaluationError, load_actor
from slr_warp.evaluation.progress import progress
from slr_warp.evaluation.rollout import duration_steps, evaluation_config, scripted_commands_config, set_commands

__all__ = ["VideoProtocol", "record_video", "render_frames"]

VIDEO_SUFFIXES = (".mp4", ".gif")


@dataclass(frozen=True)
class VideoProtocol:
    """Settings of a video.

    Attributes:
        robots: robots rolled out and drawn side by side.
        width, height: size of one robot's tile [px].
        fps: frames per second of the video (the policy runs at 50 Hz; every k-th step is drawn).
        distance, elevation_deg, azimuth_deg: the following camera: distance from the base [m],
            angle above the horizon and heading (0: looking along +x from behind... see MuJoCo's
            ``mjvCamera``) [deg].
    """

    robots: int = 1
    width: int = 640
    height: int = 480
    fps: int = 25
    distance: float = 2.2
    elevation_deg: float = -20.0
    azimuth_deg: float = 135.0

    def __post_init__(self) -> None:
        if self.robots < 1 or self.width < 16 or self.height < 16 or self.fps < 1:
            raise ValueError("need robots >= 1, width and height >= 16 px and fps >= 1")


def _rollout(policy_path, script: Sequence[CommandSegment], protocol: VideoProtocol, terrain: str, device: str,
             seed: int) -> dict[str, Any]:
    """Run the script; returns kept MuJoCo qpos (F, R, 19), commands (F, 3), times (F,), falls (R,)."""
    from slr_warp.envs.go2_env import Go2Env
    from slr_warp.evaluation.play import _ground

    actor = load_actor(policy_path, device)
    duration = sum(s.duration_s for s in script)
    cfg = scripted_commands_config(evaluation_config(actor.env_cfg, protocol.robots, seed=seed, duration_s=duration))
    ground = _ground(terrain, seed)
    env = Go2Env(cfg, device=device, terrain=ground)
    stride = max(1, int(round(1.0 / (cfg.policy_dt * protocol.fps))))
    steps = sum(duration_steps(s.duration_s, cfg.policy_dt) for s in script)
    env.reset()
    qpos, commands, times = [], [], []
    falls = torch.zeros(protocol.robots, dtype=torch.int64)
    step = 0

    def keep(command):
        q = env.state_0.joint_q.numpy().reshape(protocol.robots, -1).astype(np.float64)
        q = np.concatenate([q[:, :3], q[:, 6:7], q[:, 3:6], q[:, 7:]], axis=1)  # Newton's (x,y,z,w) -> (w,x,y,z)
        qpos.append(q)
        commands.append(np.array(command, dtype=np.float64))
        times.append(step * cfg.policy_dt)

    with torch.inference_mode(), progress("rollout", steps) as advance:
        keep((script[0].vx, script[0].vy, script[0].yaw_rate))
        for segment in script:
            values = (segment.vx, segment.vy, segment.yaw_rate)
            command = torch.tensor(values, device=env.obs_t.device).expand(protocol.robots, 3).clone()
            set_commands(env, command)
            for _ in range(duration_steps(segment.duration_s, cfg.policy_dt)):
                _, _, done, info = env.step(actor.act(env.obs_t, env.history_t))
                step += 1
                if bool(done.any()):
                    falls += info["terminated"].long().cpu()
                    set_commands(env, command, done.bool())
                if step % stride == 0:
                    keep(values)
                advance(1)
    return {"qpos": np.stack(qpos), "commands": np.stack(commands), "times": np.array(times), "falls": falls.numpy(),
            "ground": ground, "fps": 1.0 / (cfg.policy_dt * stride)}


def _scene(ground):
    """The Go2 MJCF with a light and the ground: a plane, or the heightfield of ``ground``."""
    import mujoco

    from slr_warp.paths import GO2_MJCF

    spec = mujoco.MjSpec.from_file(str(GO2_MJCF))
    spec.visual.headlight.ambient = [0.5, 0.5, 0.5]
    spec.visual.headlight.diffuse = [0.7, 0.7, 0.7]
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 3840, 2160
    world = spec.worldbody
    world.add_light(pos=[0.0, 0.0, 6.0], dir=[0.0, 0.0, -1.0], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    checker = spec.add_texture(name="ground_checker", type=mujoco.mjtTexture.mjTEXTURE_2D,
                               builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                               rgb1=[0.62, 0.66, 0.7], rgb2=[0.5, 0.54, 0.58])
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     width=256, height=256, rgb1=[0.55, 0.7, 0.9], rgb2=[0.95, 0.97, 1.0])
    material = spec.add_material(name="ground_material", texrepeat=[1.0, 1.0], reflectance=0.1)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = checker.name
    if ground is None:
        world.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.05], material="ground_material",
                       contype=0, conaffinity=0)
        return spec.compile()
    terrain = ground.terrain
    heights = np.asarray(terrain.heights, dtype=np.float64)
    ny, nx = heights.shape
    low, high = float(heights.min()), float(heights.max())
    span = max(high - low, 1e-3)
    half_x, half_y = 0.5 * (nx - 1) * terrain.horizontal_scale, 0.5 * (ny - 1) * terrain.horizontal_scale
    spec.add_hfield(name="terrain", nrow=ny, ncol=nx, size=[half_x, half_y, span, 0.05],
                    userdata=((heights - low) / span).ravel().tolist())
    world.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain", material="ground_material",
                   pos=[terrain.origin_xy[0] + half_x, terrain.origin_xy[1] + half_y, low], contype=0, conaffinity=0)
    model = spec.compile()
    model.hfield_data[:] = ((heights - low) / span).ravel()
    return model


def _renderer(model, height: int, width: int):
    """``mujoco.Renderer`` on the OpenGL backend that ``MUJOCO_GL`` names (default ``egl``).

    MuJoCo reads ``MUJOCO_GL`` once, when it is first imported; Newton imports it before any
    video is asked for, so the backend is chosen here for this renderer (MuJoCo's
    ``gl_context.GLContext``, which the renderer instantiates, is set while it is built).
    """
    import os

    import mujoco
    from mujoco.rendering.classic import gl_context

    backend = os.environ.get("MUJOCO_GL", "egl").strip().lower() or "egl"
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    previous = getattr(gl_context, "GLContext", None)
    gl_context.GLContext = GLContext
    try:
        return mujoco.Renderer(model, height, width)
    finally:
        gl_context.GLContext = previous


def render_frames(record: dict[str, Any], protocol: VideoProtocol) -> np.ndarray:
    """(F, H, R * W, 3) uint8 frames of a rollout record (see :func:`_rollout`)."""
    import mujoco
    from PIL import Image, ImageDraw

    model = _scene(record["ground"])
    data = mujoco.MjData(model)
    try:
        renderer = _renderer(model, protocol.height, protocol.width)
    except Exception as exc:  # no GL context could be made
        raise EvaluationError(
            f"no OpenGL backend for offscreen rendering ({type(exc).__name__}: {exc}); set MUJOCO_GL=egl (a GPU's "
            "or Mesa's EGL, package libegl-mesa0) or MUJOCO_GL=osmesa (libosmesa6) before starting") from exc
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance, camera.elevation, camera.azimuth = protocol.distance, protocol.elevation_deg, protocol.azimuth_deg
    frames = []
    try:
        with progress("rendering", len(record["qpos"])) as advance:
            for qpos, command, time_s in zip(record["qpos"], record["commands"], record["times"]):
                tiles = []
                for q in qpos:
                    data.qpos[:] = q
                    mujoco.mj_forward(model, data)
                    camera.lookat[:] = q[:3]
                    renderer.update_scene(data, camera)
                    tiles.append(renderer.render())
                frame = Image.fromarray(np.concatenate(tiles, axis=1))
                draw = ImageDraw.Draw(frame)
                text = (f"t {time_s:5.1f} s   command vx {command[0]:+.2f} m/s  vy {command[1]:+.2f} m/s  "
                        f"yaw {command[2]:+.2f} rad/s")
                draw.rectangle(draw.textbbox((8, 6), text), fill=(0, 0, 0))
                draw.text((8, 6), text, fill=(255, 255, 255))
                frames.append(np.asarray(frame))
                advance(1)
    finally:
        renderer.close()
    return np.stack(frames)


def record_video(policy_path: str | Path, out_path: str | Path, script: Sequence[CommandSegment] = DEFAULT_SCRIPT,
                 protocol: VideoProtocol = VideoProtocol(), terrain: str = "plane", device: str = "cpu",
                 seed: int = 1) -> dict[str, Any]:
    """Roll out ``policy_path`` (checkpoint or exported TorchScript) with ``script`` and write
    ``out_path`` (.mp4 or .gif). Returns a summary: frames, fps, size, duration, falls, and how
    far each robot's base moved [m]."""
    import imageio.v2 as imageio

    out_path = Path(out_path)
    if out_path.suffix.lower() not in VIDEO_SUFFIXES:
        raise EvaluationError(f"'{out_path}': the video is written as .mp4 or .gif")
    if not script:
        raise EvaluationError("the command script is empty")
    record = _rollout(policy_path, script, protocol, terrain, device, seed)
    frames = render_frames(record, protocol)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fps = record["fps"]
    if out_path.suffix.lower() == ".gif":
        imageio.mimsave(out_path, list(frames), duration=1000.0 / fps, loop=0)
    else:  # H.264 needs even sizes: the tiles' sizes are kept as asked, ffmpeg pads if needed
        imageio.mimsave(out_path, list(frames), fps=fps, codec="libx264", quality=7, macro_block_size=2)
    moved = np.linalg.norm(record["qpos"][-1, :, :2] - record["qpos"][0, :, :2], axis=-1)
    return {"path": str(out_path), "frames": int(frames.shape[0]), "fps": fps,
            "size": [int(frames.shape[2]), int(frames.shape[1])], "duration_s": float(record["times"][-1]),
            "falls": record["falls"].tolist(), "base_moved_m": moved.tolist()}
