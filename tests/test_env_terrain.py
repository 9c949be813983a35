"""The Go2 env on heightfield terrain: the rough grid, the curriculum over resets, a USD scene."""

import dataclasses

import numpy as np
import pytest
import torch
import warp as wp

from slr_warp.envs.factory import TerrainSpecError, make_env
from slr_warp.runners.config import train_config
from slr_warp.terrains.cli import main as terrain_main
from test_env import SAVED_STATE


def terrain_env(spec, num_envs=8, episode_length_s=1.0):
    cfg = train_config("slr", num_envs=num_envs, seed=2, terrain=spec)
    cfg.env = dataclasses.replace(cfg.env, episode_length_s=episode_length_s)
    return make_env(cfg, "cpu")


def test_rough_grid_runs_without_nans_and_the_curriculum_moves_levels():
    env = terrain_env("rough")
    curriculum = env.terrain.curriculum
    start = curriculum.levels.numpy().copy()
    assert start.min() >= 0 and start.max() <= 5
    # every env spawns on its cell: base above the cell origin
    origins = env.episodes.spawn_origin.numpy()
    assert np.all(np.abs(env.base_pos.numpy()[:, :2] - origins[:, :2]) <= 1.0 + 1e-5)
    generator = torch.Generator().manual_seed(0)
    levels_seen = [start]
    dones = []
    for _ in range(3 * env.max_episode_steps + 2):
        obs, reward, done, _ = env.step(0.3 * torch.randn(env.num_envs, 12, generator=generator))
        assert torch.isfinite(obs).all() and torch.isfinite(reward).all()
        levels_seen.append(curriculum.levels.numpy().copy())
        dones.append(done.cpu().numpy().astype(bool))
    assert env.diverged_worlds() == 0
    levels_seen = np.array(levels_seen)
    assert np.any(levels_seen != start), "the curriculum must change levels over resets"
    # levels move by at most one per reset (or jump to a random level only past the top)
    steps = np.abs(np.diff(levels_seen, axis=0))
    assert steps.max() <= 1
    # a level changes only in the step where that env's episode ended
    changed = steps > 0
    assert not np.any(changed & ~np.array(dones)), "levels moved for envs that were not reset"
    assert env.mean_terrain_level() == pytest.approx(levels_seen[-1].mean(), abs=1e-5)
    # the base height above the terrain is measured against the heightfield, not z = 0
    assert np.all(np.abs(env.kinematics.base_height.numpy()) < 0.6)


def test_the_saved_state_of_a_terrain_env_adds_the_curriculum_and_the_height_scan():
    cfg = train_config("slr", num_envs=2, seed=2, terrain="rough")
    cfg.env = dataclasses.replace(cfg.env, height_scan=True)
    env = make_env(cfg, "cpu")
    plain = set(SAVED_STATE)
    assert set(env.state_dict()) - plain == {"terrain_levels", "terrain_rng", "terrain_mean_level", "height_scan"}
    assert plain <= set(env.state_dict())
    from slr_warp.algorithms.shapes import EnvShapes
    from slr_warp.runners.config import env_shapes

    assert EnvShapes.of(env) == env_shapes(cfg.env) and EnvShapes.of(env).height_scan_dim == 17 * 11


def test_env_runs_on_a_usd_scene_from_the_terrain_cli(tmp_path):
    scene = tmp_path / "stairs.usda"
    code = terrain_main([str(scene), "--levels", "2", "--columns", "2", "--types", "stairs_up=1.0",
                         "--border", "2", "--seed", "3"])
    assert code == 0 and scene.is_file()
    env = terrain_env(str(scene), num_envs=4)
    grid = env.terrain.terrain
    assert grid.level_count == 2 and grid.column_count == 2
    for _ in range(5):
        obs, *_ = env.step(torch.zeros(4, 12))
    assert torch.isfinite(obs).all()


def test_bad_terrain_spec_is_a_clear_error(tmp_path):
    with pytest.raises(TerrainSpecError, match="unknown terrain"):
        terrain_env("moon")
    foreign = tmp_path / "foreign.usda"
    foreign.write_text("#usda 1.0\ndef Xform \"World\" {}\n")
    with pytest.raises(TerrainSpecError, match="foreign.usda"):
        terrain_env(str(foreign))


def test_a_diverged_world_keeps_its_terrain_level_however_far_it_was_thrown():
    env = terrain_env("rough", num_envs=4)
    env.reset()
    levels = env.terrain.curriculum.levels.numpy().copy()
    q = env.state_0.joint_q.numpy().reshape(4, -1)
    qd = env.state_0.joint_qd.numpy().reshape(4, -1)
    q[1:3, 0] += 6.0  # worlds 1 and 2 6 m from their spawn (half a cell is 4 m), 1 m up in the air
    q[1:3, 2] += 1.0
    qd[2, 0] = 1.0e4  # world 2 blows up
    wp.copy(env.state_0.joint_q, wp.array(q.ravel(), dtype=float))
    wp.copy(env.state_0.joint_qd, wp.array(qd.ravel(), dtype=float))
    steps = env.episodes.episode_step.numpy()
    steps[1:3] = env.max_episode_steps - 1  # both episodes end in the next step
    wp.copy(env.episodes.episode_step, wp.array(steps, dtype=wp.int32))
    _, _, done, _ = env.step(torch.zeros(4, 12))
    assert done[1] and done[2] and not done[0] and not done[3]
    assert env.diverged_worlds() == 1 and env.episode_end_reasons()["diverged"][2]
    after = env.terrain.curriculum.levels.numpy()
    assert after[1] == levels[1] + 1  # walked farther than half a cell: up a level
    assert after[2] == levels[2]  # diverged: no judgement
    assert after[0] == levels[0] and after[3] == levels[3]
