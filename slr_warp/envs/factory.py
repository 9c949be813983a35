"""Build the env a run's config describes (terrain spec included)."""

from __future__ import annotations

from slr_warp.envs.go2_env import Go2Env
from slr_warp.envs.terrain import TerrainSpecError, terrain_from_spec

__all__ = ["TerrainSpecError", "make_env"]


def make_env(cfg, device: str) -> Go2Env:
    """A Go2Env for a TrainConfig ``cfg`` on ``device`` (raises TerrainSpecError on a bad --terrain)."""
    return Go2Env(cfg.env, device=device, terrain=terrain_from_spec(cfg.terrain, seed=cfg.seed))
