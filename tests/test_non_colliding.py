"""Leg geoms taken out of collision (``EnvConfig.non_colliding_geoms``, bench ``--non-colliding``)."""

import dataclasses

import numpy as np
import pytest
import torch

from slr_warp.tools.bench import main as bench_main
from slr_warp.envs.config import validate
from slr_warp.envs.factory import make_env
from slr_warp.robots import go2
from slr_warp.runners.config import train_config


def _env(non_colliding, num_envs=4):
    cfg = train_config("slr", num_envs=num_envs, seed=2, terrain="rough")
    cfg.env = dataclasses.replace(cfg.env, non_colliding_geoms=tuple(non_colliding))
    return make_env(cfg, "cpu")


def _mujoco_robot_geoms(env) -> list[str]:
    """Leaf names of the Newton shapes behind world 0's MuJoCo geoms (the terrain left out)."""
    labels = env.model.shape_label
    shapes = env.solver.mjc_geom_to_newton_shape.numpy()[0]
    names = [labels[s].rsplit("/", 1)[-1] for s in shapes if 0 <= s < env.layout.shape_stride]
    return names


def test_groups_and_names_expand_and_feet_or_trunk_are_refused():
    assert go2.leg_geoms(["hips"]) == ("FL_hip_cyl", "FR_hip_cyl", "RL_hip_cyl", "RR_hip_cyl")
    assert go2.leg_geoms("calves") == go2.LEG_GEOM_GROUPS["calves"]  # one string is one name, not letters
    assert go2.leg_geoms(["FL_thigh_box", "thighs"]) == go2.LEG_GEOM_GROUPS["thighs"]  # no repeats
    assert go2.leg_geoms([]) == ()
    for name in ("FL_foot", "base_box", "head", "hip"):
        with pytest.raises(ValueError, match="feet and trunk geoms always collide"):
            go2.leg_geoms([name])
    cfg = train_config("slr", num_envs=2).env
    validate(dataclasses.replace(cfg, non_colliding_geoms=("hips", "RR_calf_cap")))
    with pytest.raises(ValueError, match="non_colliding_geoms: 'FL_foot'"):
        validate(dataclasses.replace(cfg, non_colliding_geoms=("FL_foot",)))


def test_excluded_geoms_leave_mujoco_but_not_the_model():
    full, lean = _env(()), _env(("hips", "thighs"))
    every = _mujoco_robot_geoms(full)
    assert sorted(every) == sorted(
        [go2.BASE_COLLISION_NAME, "head", *go2.FOOT_NAMES, *(g for grp in go2.LEG_GEOM_GROUPS.values() for g in grp)]
    )
    excluded = set(go2.LEG_GEOM_GROUPS["hips"] + go2.LEG_GEOM_GROUPS["thighs"])
    assert sorted(_mujoco_robot_geoms(lean)) == sorted(set(every) - excluded)
    # the Newton model keeps every shape, and the bodies their masses and inertias
    assert lean.model.shape_count == full.model.shape_count
    np.testing.assert_array_equal(lean.model.body_mass.numpy(), full.model.body_mass.numpy())
    np.testing.assert_array_equal(lean.model.body_inertia.numpy(), full.model.body_inertia.numpy())
    # feet and trunk are still found, so contact observations and the fall termination work
    classes = lean.contacts.geom_class.numpy()
    assert sorted(classes[(classes >= 0) & (classes < 4)]) == [0, 1, 2, 3]
    for _ in range(20):
        obs, reward, _, _ = lean.step(torch.zeros(lean.num_envs, 12))
    assert torch.isfinite(obs).all() and torch.isfinite(reward).all()
    assert lean.diverged_worlds() == 0


def test_bench_refuses_a_foot_and_records_the_geoms(tmp_path, capsys):
    with pytest.raises(SystemExit) as err:
        bench_main(["--device", "cpu", "--non-colliding", "FL_foot"])
    assert err.value.code == 2
    assert "--non-colliding: 'FL_foot'" in capsys.readouterr().err
    out = tmp_path / "sweep.json"
    assert bench_main(["--device", "cpu", "--num-envs", "2", "--terrain", "rough", "--steps", "2",
                       "--solver-sweep", "10,20", "--non-colliding", "calves", "--json", str(out)]) == 0
    import json

    (row,) = json.loads(out.read_text())["solver_sweep"]
    assert row["non_colliding"] == list(go2.LEG_GEOM_GROUPS["calves"])
    assert "Not colliding: FL_calf_cap, FR_calf_cap, RL_calf_cap, RR_calf_cap" in capsys.readouterr().out


def test_train_cli_saves_the_geom_names_and_resume_must_match(tmp_path, capsys):
    import json

    from slr_warp.cli.train import main as train_main

    run = tmp_path / "lean"
    args = ["--device", "cpu", "--num-envs", "2", "--max-iterations", "1", "--terrain", "plane", "--log-dir", str(run)]
    assert train_main(args + ["--non-colliding", "hips", "FL_calf_cap"]) == 0
    saved = json.loads((run / "config.json").read_text())["env"]["non_colliding_geoms"]
    assert saved == [*go2.LEG_GEOM_GROUPS["hips"], "FL_calf_cap"]
    resume = ["--device", "cpu", "--num-envs", "2", "--max-iterations", "2", "--terrain", "plane",
              "--resume", str(run / "model_1.pt")]
    assert train_main(resume) == 2  # every geom colliding is another configuration
    assert "non_colliding_geoms" in capsys.readouterr().err
    # the group and its names are the same configuration
    assert train_main(resume + ["--non-colliding", *go2.LEG_GEOM_GROUPS["hips"], "FL_calf_cap"]) == 0
    assert train_main(args + ["--non-colliding", "feet"]) == 2
    assert "--non-colliding: 'feet'" in capsys.readouterr().err
