"""Terrain trials as ``slr-eval terrain`` runs them, plus what the report leaves out: why and where
each trial ended (trunk contact by head or body, tilt; the base's sideways offset from the track
centre line then), optionally with a lateral command steering back to the centre line, or with
trunk contacts not ending the trial. For docs/experiments/2026-12-22-test-stairs.md.

    python docs/experiments/2026-12-22-test-stairs.py CHECKPOINT --track box_stairs_up:height=0.16 \
        [--trials 16] [--steer 1.0] [--trunk-contact-continues] [--horizontal-scale 0.058] [--seed 1]
"""

from __future__ import annotations

import argparse
import collections
import dataclasses

import numpy as np
import torch
import warp as wp

from slr_warp.envs.go2_env import Go2Env
from slr_warp.evaluation.loading import load_actor
from slr_warp.evaluation.rollout import duration_steps, evaluation_config, straight_walk_config
from slr_warp.evaluation.terrain_metrics import TrialTracker, edges_passed
from slr_warp.evaluation.terrain_suite import build_test_terrain, parse_track
from slr_warp.evaluation.track_ground import TrackGround


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("checkpoint")
    p.add_argument("--track", action="append", required=True)
    p.add_argument("--trials", type=int, default=16)
    p.add_argument("--steer", type=float, default=0.0, help="vy = -steer * (y - y_centre), within +-0.3 m/s")
    p.add_argument("--trunk-contact-continues", action="store_true")
    p.add_argument("--horizontal-scale", type=float, default=0.058)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()

    actor = load_actor(args.checkpoint, "cpu")
    suite = build_test_terrain([parse_track(t) for t in args.track], horizontal_scale=args.horizontal_scale,
                               seed=args.seed)
    tracks, n = suite.tracks, len(suite.tracks) * args.trials
    cfg = straight_walk_config(evaluation_config(actor.env_cfg, n, seed=args.seed, duration_s=20.0, xy_offset=0.2), 0.5)
    if args.trunk_contact_continues:
        cfg = dataclasses.replace(cfg, termination=dataclasses.replace(cfg.termination, base_contact=False))
    env = Go2Env(cfg, device="cpu", terrain=TrackGround(suite))
    track_of = np.array([i * len(tracks) // n for i in range(n)])
    geometry = torch.tensor([[tracks[k].spawn_x, tracks[k].x_target, tracks[k].y_center] for k in track_of],
                            dtype=torch.float64)
    tracker = TrialTracker(geometry[:, 0], geometry[:, 1], geometry[:, 2], 0.5 * suite.track_width)
    geom_name = env.solver.mj_model.geom  # name lookup of MuJoCo geoms by id
    reasons, fall_dy, max_dy = [collections.Counter() for _ in tracks], [[] for _ in tracks], np.zeros(n)
    env.reset()
    pos = wp.to_torch(env.base_pos)
    with torch.inference_mode():
        for step in range(duration_steps(20.0, cfg.policy_dt)):
            before, active = pos.clone().double(), tracker.active.clone()
            if args.steer > 0.0:  # an operator's lateral correction; heading mode keeps steering the yaw
                env.commands_t[:, 1] = (-args.steer * (before[:, 1] - geometry[:, 2])).clamp(-0.3, 0.3).float()
            _, _, done, _ = env.step(actor.act(env.obs_t, env.history_t))
            dy = (before[:, 1] - geometry[:, 2]).abs().numpy()
            max_dy = np.where(active.numpy(), np.maximum(max_dy, dy), max_dy)
            ended = (active & done.bool()).numpy()
            if ended.any():
                why = {k: v.numpy() for k, v in env.episode_end_reasons().items()}
                d = env.solver.mjw_data
                count = int(d.nacon.numpy()[0])
                pairs, world, dist = d.contact.geom.numpy()[:count], d.contact.worldid.numpy()[:count], d.contact.dist.numpy()[:count]
                for e in np.flatnonzero(ended):
                    reason = next((k for k, v in why.items() if v[e]), "?")
                    if reason == "trunk_contact":
                        touched = {geom_name(int(g)).name.rsplit("/", 1)[-1] for pair, w, dd in zip(pairs, world, dist)
                                   if w == e and dd <= 0.0 for g in pair}
                        reason += ":" + "+".join(t for t in ("head", "base_box") if any(t in name for name in touched))
                    reasons[track_of[e]][reason] += 1
                    fall_dy[track_of[e]].append(float(before[e, 1] - geometry[e, 2]))
            tracker.update(pos, done, (step + 1) * cfg.policy_dt)
            if not bool(tracker.active.any()):
                break
    out = tracker.outcomes()
    for k, track in enumerate(tracks):
        rows = track_of == k
        climbed = edges_passed(out["x_max"][rows], track.edges) if len(track.edges) else np.zeros(rows.sum())
        print(f"{track.label}: success {out['success'][rows].mean():.2f}, falls {out['fell'][rows].mean():.2f}, "
              f"off track {out['off_track'][rows].mean():.2f}, progress {out['progress'][rows].mean():.2f}, "
              f"stairs/edges climbed {climbed.mean():.2f} of {len(track.edges)}, max |dy| median "
              f"{np.median(max_dy[rows]):.2f} m; falls by {dict(reasons[k])}, their dy median "
              f"{np.median(fall_dy[k]) if fall_dy[k] else float('nan'):.2f} m")


if __name__ == "__main__":
    main()
