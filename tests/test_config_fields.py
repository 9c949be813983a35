"""One builder and one check for every config: declared ranges, the same refusal in every command."""

import dataclasses
import math

import pytest

from slr_warp.config_fields import config_problems, field_problems, ranged
from slr_warp.runners.config import ConfigError, build_config, to_dict, train_config


@dataclasses.dataclass
class _Toy:
    rate: float = ranged(0.5, "(0, 1]", "a rate")
    count: int = ranged(3, ">= 1")
    span: tuple[float, float] = ranged((0.2, 0.4), ">= 0", ordered=True)
    tilt: float = ranged(1.0, "(0, pi]")
    maybe: float | None = ranged(None, "> 0")


@pytest.mark.parametrize("change, message", [
    ({"rate": 0.0}, "rate (a rate) must be in (0, 1], got 0.0"),
    ({"rate": 1.5}, "rate (a rate) must be in (0, 1], got 1.5"),
    ({"count": 0}, "count must be >= 1, got 0"),
    ({"count": 2.5}, "count must be a whole number, got 2.5"),
    ({"count": True}, "count must be a whole number, got True"),
    ({"span": (0.4, 0.2)}, "span range (0.4, 0.2) has min > max"),
    ({"span": (-1.0, 0.2)}, "span every value must be >= 0, got (-1.0, 0.2)"),
    ({"span": (0.1,)}, "span must be 2 values (a number, a number), got (0.1,)"),
    ({"tilt": 3.2}, "tilt must be in (0, pi], got 3.2"),
    ({"maybe": -1.0}, "maybe must be > 0, got -1.0"),
    ({"rate": 1e39}, "rate = 1e+39 is not a finite float32"),
    ({"rate": math.nan}, "rate = nan is not a finite float32"),
])
def test_a_declared_range_refuses_what_lies_outside_it(change, message):
    problems = config_problems(dataclasses.replace(_Toy(), **change))
    assert problems == [problems[0]] and problems[0].startswith(message), problems


def test_the_bounds_are_where_the_declaration_puts_them():
    assert config_problems(_Toy(rate=1.0, count=1, span=(0.0, 0.0), tilt=math.pi, maybe=2.0)) == []
    with pytest.raises(TypeError, match="declares no valid values"):
        field_problems("x", 1.0, float, None)  # a field without a declaration is a programming error
    with pytest.raises(ValueError, match="unreadable interval"):
        ranged(1.0, "between 0 and 1")


# values that were once accepted and make no sense: each is refused with one line, exit 2, before work
NONSENSE = [
    (["--set", "env.termination.max_tilt_rad=6.2"], "env.termination.max_tilt_rad"),
    (["--set", "env.termination.max_tilt_rad=-1"], "env.termination.max_tilt_rad"),
    (["--spawn", "released", "--termination", "released", "--set", "env.termination.max_tilt_rad=6.28"],
     "must be in (0, pi], got 6.28"),
    (["--set", "algorithm.ppo.entropy_coef=-1"], "algorithm.ppo.entropy_coef (the entropy bonus) must be >= 0"),
    (["--set", "algorithm.slr.coef=-1"], "algorithm.slr.coef"),
    (["--set", "algorithm.ppo.lr_factor=-2"], "algorithm.ppo.lr_factor"),
    (["--set", "algorithm.ppo.lr_max=1e30"], "algorithm.ppo.lr_max must be in (0, 1], got 1e+30"),
    (["--set", "algorithm.explicit.learning_rate=-1"], "algorithm.explicit.learning_rate must be in (0, 1]"),
    (["--set", "env.randomization.kp_factor=-1,-0.5"], "env.randomization.kp_factor every value must be > 0"),
    (["--set", "env.randomization.link_mass_factor=-1,0"], "env.randomization.link_mass_factor every value must be > 0"),
    (["--set", "env.randomization.payload_mass=-100,-50"], "would leave the trunk"),
    (["--set", "env.init_state.spawn_height=-1"], "env.init_state.spawn_height must be > 0"),
    (["--set", "env.sim_dt=10"], "env.sim_dt (the physics step [s]) must be in (0, 0.05], got 10.0"),
    (["--set", "env.solver.iterations=0"], "env.solver.iterations must be >= 1, got 0"),
    (["--set", "algorithm.network.actor_hidden_dims=0"], "algorithm.network.actor_hidden_dims every value must be >= 1"),
    (["--set", "env.action_scale=-1"], "env.action_scale must be > 0"),
    (["--set", "env.randomization.push_interval_s=0"], "env.randomization.push_interval_s must be > 0"),
    (["--set", "env.randomization.external_force_interval_s=0"], "external_force_interval_s must be > 0"),
    (["--seed", "-1"], "--seed (a 32-bit seed) must be in [0, 2147483647], got -1"),
    (["--set", "env.solver.integrator=bogus"], "'bogus' is not one of implicitfast, implicit, euler, rk4, discrete"),
    (["--set", "env.solver.cone=bogus"], "'bogus' is not one of pyramidal, elliptic"),
    (["--set", "algorithm.network.activation=bogus"], "'bogus' is not one of elu, relu, tanh, leaky_relu"),
    (["--set", "algorithm.ppo.lr_min=-1", "algorithm.ppo.learning_rate=-0.001"], "algorithm.ppo.learning_rate must be in"),
    (["--set", "env.solver.nconmax=0"], "env.solver.nconmax must be >= 1, got 0"),
    (["--num-envs", "0"], "--num-envs must be >= 1, got 0"),
    (["--kp", "0"], "--kp (N m/rad) must be > 0, got 0.0"),
]


@pytest.mark.parametrize("argv, message", NONSENSE)
def test_nonsense_is_refused_with_one_line_before_anything_is_built(argv, message, tmp_path, capsys, monkeypatch):
    import slr_warp.envs.factory as factory
    from slr_warp.cli.train import main as train_main

    def no_env(*args, **kwargs):
        raise AssertionError("the env was built before the values were checked")

    monkeypatch.setattr(factory, "make_env", no_env)
    run = tmp_path / "run"
    code = train_main(["--device", "cpu", "--num-envs", "4", "--terrain", "plane", "--log-dir", str(run), *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not run.exists()


def test_every_command_refuses_a_bad_value_the_same_way(tmp_path, capsys):
    from slr_warp.campaign.plans import smoke
    from slr_warp.campaign.state import CampaignState, RunDir
    from slr_warp.cli.campaign import main as campaign_main
    from slr_warp.cli.compare import main as compare_main

    told = "--seed (a 32-bit seed) must be in [0, 2147483647], got -1"
    assert compare_main(["--seeds", "-1", "--device", "cpu", "--out", str(tmp_path / "cmp")]) == 2
    assert told in capsys.readouterr().err
    plan = dataclasses.replace(smoke(), train_options={"overrides": ("algorithm.ppo.gamma=2",)})
    CampaignState.open(RunDir(tmp_path / "camp"), plan).save()
    assert campaign_main([str(tmp_path / "camp"), "--budget-s", "60", "--device", "cpu"]) == 2
    err = capsys.readouterr().err
    assert "the plan's training run cannot run: algorithm.ppo.gamma (the discount) must be in (0, 1], got 2.0" in err
    assert not (tmp_path / "camp" / "train").exists()


def test_the_campaign_and_the_command_line_build_the_same_config():
    from slr_warp.campaign.plans import PLANS
    from slr_warp.cli.train import build_parser, config_from_args

    for make in PLANS.values():
        plan = make()
        command = config_from_args(build_parser().parse_args(plan.train_command("cpu")))  # what the summary shows
        assert to_dict(plan.train_config()) == to_dict(command), plan.name


def test_build_config_applies_presets_then_gains_then_set_items():
    cfg = build_config("slr", num_envs=8, seed=3, control="released", kd=0.8, randomization="released",
                       overrides=["env.randomization.external_force=true"], non_colliding=["hips"], save_interval=5)
    assert (cfg.env.kp, cfg.env.kd, cfg.env.hip_action_scale) == (40.0, 0.8, 0.5)
    assert cfg.env.randomization.external_force and cfg.env.randomization.friction_range == (0.2, 1.25)
    assert cfg.env.non_colliding_geoms == ("FL_hip_cyl", "FR_hip_cyl", "RL_hip_cyl", "RR_hip_cyl")  # saved by name
    assert cfg.seed == cfg.env.seed == 3 and cfg.env.num_envs == 8 and cfg.runner.save_interval == 5
    plain = to_dict(train_config("slr", num_envs=8, seed=3))
    assert to_dict(build_config("slr", num_envs=8, seed=3)) == plain  # no argument: the paper's defaults
    with pytest.raises(ConfigError, match="unknown --control 'mild': use one of paper, released"):
        build_config("slr", control="mild")
