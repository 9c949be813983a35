"""Build the env a run's config describes (terrain spec included)."""

from __future__ import annotations

import dataclasses

from slr_warp.envs.go2_env import Go2Env
from slr_warp.envs.terrain import TerrainSpecError, terrain_from_spec

__all__ = ["TerrainSpecError", "make_env"]


def make_env(cfg, device: str, seed_offset: int = 0) -> Go2Env:
    """A Go2Env for a TrainConfig ``cfg`` on ``device`` (raises TerrainSpecError on a bad --terrain).

    ``seed_offset`` (a process's rank) shifts the env's seed so that parallel processes simulate
    different worlds on the same terrain.
    """
    env_cfg = dataclasses.replace(cfg.env, seed=cfg.env.seed + seed_offset)
    return Go2Env(env_cfg, device=device, terrain=terrain_from_spec(cfg.terrain, seed=cfg.seed))
