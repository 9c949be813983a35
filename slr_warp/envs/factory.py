"""Build the env a run's config describes (terrain spec included)."""

from __future__ import annotations

from slr_warp.envs.go2_env import Go2Env


class TerrainSpecError(ValueError):
    """A --terrain value that cannot be built."""


TERRAINS = ("plane",)


def make_terrain(spec: str):
    """The terrain object for ``spec`` (None for a ground plane)."""
    if spec == "plane":
        return None
    raise TerrainSpecError(f"unknown terrain '{spec}': choose one of {', '.join(TERRAINS)}")


def make_env(cfg, device: str) -> Go2Env:
    """A Go2Env for a TrainConfig ``cfg`` on ``device``."""
    return Go2Env(cfg.env, device=device, terrain=make_terrain(cfg.terrain))
