"""Play a policy with scripted commands and record the motion as a USD file.

The rollout uses the evaluation env config (no noise, randomisation or pushes) and a command
script: a list of (vx [m/s], vy [m/s], yaw rate [rad/s], duration [s]) segments given to every
robot in turn (a robot that falls is reset and continues the script). Every policy step is one
USD time sample (50 per second at the default 50 Hz policy rate), written by Newton's
``ViewerUSD`` with the robots and the terrain; open it in any USD viewer (usdview, Omniverse,
Blender). On a ground plane all robots start at the origin, so the recording spreads them
``spacing`` metres apart along y; on a heightfield they keep their true positions.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from slr_warp.evaluation.command_script import DEFAULT_SCRIPT, CommandSegment, parse_segment
from slr_warp.evaluation.loading import load_actor
from slr_warp.evaluation.rollout import duration_steps, evaluation_config, scripted_commands_config, set_commands

__all__ = ["CommandSegment", "DEFAULT_SCRIPT", "parse_segment", "record_usd"]


def _ground(spec: str, seed: int, tracks=None):
    """``terrain_from_spec``, plus ``"tests"``: the terrain-test tracks, ``tracks`` (``TrackSpec``s)
    or the default suite, with the robots spread over them in equal blocks."""
    from slr_warp.envs.terrain import terrain_from_spec

    if spec == "tests":
        from slr_warp.evaluation.terrain_suite import build_test_terrain, default_suite
        from slr_warp.evaluation.track_ground import TrackGround

        return TrackGround(build_test_terrain(tracks or default_suite(), seed=seed))
    return terrain_from_spec(spec, seed=seed)


def record_usd(policy_path: str | Path, out_path: str | Path, script: Sequence[CommandSegment] = DEFAULT_SCRIPT,
               num_envs: int = 2, terrain: str = "plane", device: str = "cpu", seed: int = 1,
               spacing: float = 2.0) -> dict[str, Any]:
    """Roll out ``policy_path`` (checkpoint or exported TorchScript) and write ``out_path`` (.usd,
    .usda or .usdc). Returns a summary: frames, fps, duration [s], falls and the final base
    positions [m]."""
    import newton.viewer
    import warp as wp

    from slr_warp.envs.go2_env import Go2Env

    if not script:
        raise ValueError("the command script is empty")
    actor = load_actor(policy_path, device)
    duration = sum(s.duration_s for s in script)
    cfg = scripted_commands_config(evaluation_config(actor.env_cfg, num_envs, seed=seed, duration_s=duration))
    ground = _ground(terrain, seed)
    env = Go2Env(cfg, device=device, terrain=ground)
    fps = int(round(1.0 / cfg.policy_dt))
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    viewer = newton.viewer.ViewerUSD(str(out_path), fps=fps, up_axis="Z", num_frames=None)
    viewer.set_model(env.model)
    viewer.set_world_offsets((0.0, spacing, 0.0) if ground is None else (0.0, 0.0, 0.0))
    env.reset()
    falls = torch.zeros(num_envs, dtype=torch.int64, device=env.obs_t.device)
    frame = 0
    viewer.begin_frame(0.0)
    viewer.log_state(env.state_0)
    viewer.end_frame()
    with torch.inference_mode():
        for k, segment in enumerate(script):
            command = torch.tensor([segment.vx, segment.vy, segment.yaw_rate], device=env.obs_t.device)
            command = command.expand(num_envs, 3).clone()
            set_commands(env, command)
            for _ in range(duration_steps(segment.duration_s, cfg.policy_dt)):
                _, _, done, info = env.step(actor.act(env.obs_t, env.history_t))
                frame += 1
                viewer.begin_frame(frame * cfg.policy_dt)
                viewer.log_state(env.state_0)
                viewer.end_frame()
                if bool(done.any()):
                    falls += info["terminated"].long()
                    set_commands(env, command, done.bool())
    viewer.close()
    return {
        "usd": str(out_path), "frames": frame + 1, "fps": fps, "duration_s": frame * cfg.policy_dt,
        "num_envs": num_envs, "terrain": terrain, "method": actor.method, "policy": str(policy_path),
        "falls": falls.cpu().tolist(), "final_base_pos_m": wp.to_torch(env.base_pos).cpu().tolist(),
        "script": [s.__dict__ for s in script],
    }
