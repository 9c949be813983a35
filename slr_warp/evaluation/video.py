"""A video of a policy walking: the rollout of ``play`` rendered with MuJoCo's offscreen renderer.

The policy runs in the evaluation env (Newton, any device) with a command script; every
``policy steps / fps`` steps the robots' generalised positions are kept, with the base velocity
measured over the last ``MEASURED_S``. The frames are then drawn by ``mujoco.Renderer`` from the
same MJCF (``assets/go2/go2.xml``) in the scene of :mod:`slr_warp.evaluation.video_scene`: the
ground (a plane, or the terrain's heightfield), lights and a camera that follow each robot;
several robots are drawn side by side, one tile each, with the command of the moment and the
measured velocity written on every tile. MP4 is written through imageio's ffmpeg plugin, GIF
through its Pillow plugin.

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
MEASURED_S = 0.5
"""The caption's measured velocity is the mean over this many seconds of policy steps, up to the frame."""
AZIMUTH_DEG, TRACKS_AZIMUTH_DEG = 135.0, 15.0
"""The camera's default headings (see :class:`VideoProtocol`) [deg]."""


@dataclass(frozen=True)
class VideoProtocol:
    """Settings of a video.

    Attributes:
        robots: robots rolled out and drawn side by side.
        width, height: size of one robot's tile [px].
        fps: frames per second of the video (the policy runs at 50 Hz; every k-th step is drawn).
        distance, elevation_deg, azimuth_deg: the following camera: distance from the base [m],
            angle above the horizon (negative: looking down; raised where a terrain would hide
            the robot) and heading of the line of sight (MuJoCo's ``mjvCamera``: 0 looks along
            +x, 90 along +y) [deg]. None: 135, a three-quarter view of a robot walking along
            +x from its front right; on the terrain-test tracks 15, from behind, since the
            neighbouring tracks' walls would block a view from the side.
    """

    robots: int = 1
    width: int = 640
    height: int = 480
    fps: int = 25
    distance: float = 2.2
    elevation_deg: float = -20.0
    azimuth_deg: float | None = None

    def __post_init__(self) -> None:
        if self.robots < 1 or self.width < 16 or self.height < 16 or self.fps < 1:
            raise ValueError("need robots >= 1, width and height >= 16 px and fps >= 1")


def _rollout(policy_path, script: Sequence[CommandSegment], protocol: VideoProtocol, terrain: str, device: str,
             seed: int, tracks=None) -> dict[str, Any]:
    """Run the script; returns kept MuJoCo qpos (F, R, 19), commands (F, 3), measured base-frame
    (vx, vy, yaw rate) (F, R, 3) averaged over MEASURED_S, times (F,), falls (R,), the ground and fps."""
    from collections import deque

    from slr_warp.envs.go2_env import Go2Env
    from slr_warp.evaluation.play import _ground

    actor = load_actor(policy_path, device)
    duration = sum(s.duration_s for s in script)
    cfg = scripted_commands_config(evaluation_config(actor.env_cfg, protocol.robots, seed=seed, duration_s=duration))
    ground = _ground(terrain, seed, tracks)
    env = Go2Env(cfg, device=device, terrain=ground)
    stride = max(1, int(round(1.0 / (cfg.policy_dt * protocol.fps))))
    steps = sum(duration_steps(s.duration_s, cfg.policy_dt) for s in script)
    env.reset()
    qpos, commands, measured, times = [], [], [], []
    recent = deque(maxlen=max(1, int(round(MEASURED_S / cfg.policy_dt))))
    falls = torch.zeros(protocol.robots, dtype=torch.int64)
    step = 0

    def measure():
        lin, ang = env.base_lin_vel_t, env.base_ang_vel_t
        recent.append(torch.stack((lin[:, 0], lin[:, 1], ang[:, 2]), -1).cpu().numpy().astype(np.float64))

    def keep(command):
        q = env.state_0.joint_q.numpy().reshape(protocol.robots, -1).astype(np.float64)
        q = np.concatenate([q[:, :3], q[:, 6:7], q[:, 3:6], q[:, 7:]], axis=1)  # Newton's (x,y,z,w) -> (w,x,y,z)
        qpos.append(q)
        commands.append(np.array(command, dtype=np.float64))
        measured.append(np.mean(recent, axis=0))
        times.append(step * cfg.policy_dt)

    with torch.inference_mode(), progress("rollout", steps) as advance:
        measure()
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
                measure()
                if step % stride == 0:
                    keep(values)
                advance(1)
    return {"qpos": np.stack(qpos), "commands": np.stack(commands), "measured": np.stack(measured),
            "times": np.array(times), "falls": falls.numpy(), "ground": ground, "tracks": terrain == "tests",
            "fps": 1.0 / (cfg.policy_dt * stride)}


def render_frames(record: dict[str, Any], protocol: VideoProtocol) -> np.ndarray:
    """(F, H, R * W, 3) uint8 frames of a rollout record (see :func:`_rollout`): one tile per
    robot, its camera following it, and a caption on each. Each robot's tile is drawn in a scene
    of its own, whose ground reaches just beyond that robot's path."""
    from PIL import Image

    from slr_warp.evaluation import video_scene as scene

    azimuth = protocol.azimuth_deg
    if azimuth is None:
        azimuth = TRACKS_AZIMUTH_DEG if record["tracks"] else AZIMUTH_DEG
    frames, robots = record["qpos"].shape[:2]
    with progress("rendering", frames * robots) as advance:
        tiles = [_render_robot(record, r, protocol, azimuth, advance) for r in range(robots)]
    out = np.concatenate(tiles, axis=2)
    for f in range(frames):
        frame = Image.fromarray(out[f])
        for r in range(robots):
            lines = scene.caption_lines(record["times"][f], record["commands"][f], record["measured"][f, r])
            scene.draw_caption(frame, lines, r * protocol.width, protocol.width)
        out[f] = np.asarray(frame)
    return out


def _render_robot(record: dict[str, Any], robot: int, protocol: VideoProtocol, azimuth: float,
                  advance) -> np.ndarray:
    """(F, H, W, 3) uint8: robot ``robot``'s tiles, without caption."""
    import mujoco

    from slr_warp.evaluation import video_scene as scene

    ground = record["ground"]
    terrain = None if ground is None else ground.terrain
    qpos = record["qpos"][:, robot]
    model = scene.build_scene(ground, qpos[:, :2], (protocol.width, protocol.height))
    data = mujoco.MjData(model)
    try:
        renderer = scene.make_renderer(model, protocol.height, protocol.width)
    except Exception as exc:  # no GL context could be made
        raise EvaluationError(
            f"no OpenGL backend for offscreen rendering ({type(exc).__name__}: {exc}); set MUJOCO_GL=egl (a GPU's "
            "or Mesa's EGL, package libegl-mesa0) or MUJOCO_GL=osmesa (libosmesa6) before starting") from exc
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance, camera.azimuth = protocol.distance, azimuth
    lookat, elevation = scene.follow_camera(qpos[:, :3], record["fps"], protocol.distance, protocol.elevation_deg,
                                            azimuth, terrain)
    tiles = np.empty((len(qpos), protocol.height, protocol.width, 3), np.uint8)
    try:
        for f, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            camera.lookat[:], camera.elevation = lookat[f], elevation[f]
            renderer.update_scene(data, camera)
            tiles[f] = renderer.render()
            advance(1)
    finally:
        renderer.close()
    return tiles


def record_video(policy_path: str | Path, out_path: str | Path, script: Sequence[CommandSegment] = DEFAULT_SCRIPT,
                 protocol: VideoProtocol = VideoProtocol(), terrain: str = "plane", device: str = "cpu",
                 seed: int = 1, tracks=None) -> dict[str, Any]:
    """Roll out ``policy_path`` (checkpoint or exported TorchScript) with ``script`` and write
    ``out_path`` (.mp4 or .gif); ``tracks`` (``TrackSpec``s) lays the terrain-test tracks of
    ``terrain="tests"`` (default: the whole suite). Returns a summary: frames, fps, size,
    duration, falls, and how far each robot's base moved [m]."""
    import imageio.v2 as imageio

    out_path = Path(out_path)
    if out_path.suffix.lower() not in VIDEO_SUFFIXES:
        raise EvaluationError(f"'{out_path}': the video is written as .mp4 or .gif")
    if not script:
        raise EvaluationError("the command script is empty")
    record = _rollout(policy_path, script, protocol, terrain, device, seed, tracks)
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
