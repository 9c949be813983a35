"""``--set KEY=VALUE`` reads each value as its field's type, and refuses what no field can take."""

import json

import pytest

from slr_warp.runners.overrides import FLAG_KEYS, OverrideError, apply_overrides, leaf_keys
from slr_warp.cli.train import main as train_main
from slr_warp.runners.config import to_dict, train_config


def test_values_are_read_as_their_field_types():
    cfg = train_config("slr", num_envs=4)
    done = apply_overrides(cfg, [
        "env.randomization.restitution=false",
        "env.randomization.friction_range=0.2,1.25",
        "env.randomization.delay_steps=1,2",
        "env.observations.history_length=5",
        "algorithm.explicit.learning_rate=none",
        "algorithm.ppo.schedule=fixed",
        "algorithm.network.actor_hidden_dims=64,32",
        "algorithm.explicit.targets=base_lin_vel",
        "env.randomization.payload_mass=-1,2",
    ])
    r = cfg.env.randomization
    assert r.restitution is False and r.friction_range == (0.2, 1.25) and r.delay_steps == (1, 2)
    assert isinstance(r.delay_steps[0], int) and isinstance(r.friction_range[0], float)
    assert r.payload_mass == (-1.0, 2.0)
    assert cfg.env.observations.history_length == 5
    assert cfg.algorithm.explicit.learning_rate is None and cfg.algorithm.ppo.schedule == "fixed"
    assert cfg.algorithm.network.actor_hidden_dims == (64, 32)
    assert cfg.algorithm.explicit.targets == ("base_lin_vel",)
    assert done["env.randomization.friction_range"] == (0.2, 1.25) and len(done) == 9
    # Every other field keeps the paper's default.
    before, after = to_dict(train_config("slr", num_envs=4)), to_dict(cfg)
    after_r, before_r = after["env"]["randomization"], before["env"]["randomization"]
    changed = {k for k in before_r if before_r[k] != after_r[k]}
    assert changed == {"restitution", "friction_range", "delay_steps", "payload_mass"}
    assert after["env"]["kp"] == before["env"]["kp"] and after["algorithm"]["ppo"]["gamma"] == 0.99


def test_switch_words_and_float_forms():
    cfg = train_config("slr", num_envs=4)
    for word, expected in [("True", True), ("0", False), ("on", True), ("no", False)]:
        apply_overrides(cfg, [f"env.randomization.push={word}"])
        assert cfg.env.randomization.push is expected
    apply_overrides(cfg, ["env.randomization.push_interval_s=8"])
    assert cfg.env.randomization.push_interval_s == 8.0 and isinstance(cfg.env.randomization.push_interval_s, float)
    apply_overrides(cfg, ["algorithm.ppo.learning_rate=3e-4"])
    assert cfg.algorithm.ppo.learning_rate == pytest.approx(3e-4)


@pytest.mark.parametrize("item, message", [
    ("env.randomization.restitution", "write KEY=VALUE"),
    ("=3", "write KEY=VALUE"),
    ("env.randomization.frictoin_range=0.2,1.0", "did you mean env.randomization.friction_range"),
    ("env.randomisation.friction_range=0.2,1.0", "did you mean env.randomization.friction_range"),
    ("env.nothing_like_this_at_all=1", "no such config key"),
    ("env.randomization.friction_range.low=1", "no such config key"),
    ("env.randomization=released", "is a section"),
    ("env.randomization.restitution=maybe", "not a switch value"),
    ("env.randomization.friction_range=0.2", "needs 2 comma-separated values"),
    ("env.randomization.friction_range=0.2,1,3", "needs 2 comma-separated values"),
    ("env.randomization.friction_range=low,high", "'low' is not a number"),
    ("env.randomization.push_interval_s=nan", "must be finite"),
    ("env.observations.history_length=2.5", "not a whole number"),
    ("algorithm.ppo.schedule=cosine", "not one of adaptive, fixed"),
    ("algorithm.ppo.gamma=none", "'none' is not a number"),
    ("env.num_envs=8", "use --num-envs"),
    ("env.kp=40", "use --kp"),
    ("runner.max_iterations=3", "use --max-iterations"),
])
def test_bad_items_name_what_to_change(item, message):
    with pytest.raises(OverrideError) as info:
        apply_overrides(train_config("slr", num_envs=4), [item])
    assert message in str(info.value)


def test_the_types_are_read_here_and_the_ranges_checked_with_the_whole_config():
    from slr_warp.runners.config import ConfigError, build_config

    cfg = train_config("slr", num_envs=4)
    apply_overrides(cfg, ["algorithm.explicit.targets=base_lin_vel,wind", "algorithm.ppo.gamma=5"])
    assert cfg.algorithm.explicit.targets == ("base_lin_vel", "wind") and cfg.algorithm.ppo.gamma == 5.0
    with pytest.raises(ConfigError, match=r"algorithm.explicit.targets \(the estimated quantities\) must be made "
                                          r"of one of base_lin_vel, privileged, got \('base_lin_vel', 'wind'\)"):
        build_config("slr", num_envs=4, overrides=["algorithm.explicit.targets=base_lin_vel,wind"])
    with pytest.raises(ConfigError, match="needs at least one value"):
        build_config("slr", num_envs=4, overrides=["algorithm.explicit.targets="])


def test_a_key_given_twice_is_refused_and_flag_keys_exist():
    with pytest.raises(OverrideError, match="given twice"):
        apply_overrides(train_config("slr"), ["env.randomization.push=false", "env.randomization.push=true"])
    keys = set(leaf_keys(train_config("slr")))
    assert set(FLAG_KEYS) <= keys  # every refused key is a real field
    assert "env.randomization.friction_range" in keys and "env.randomization" not in keys


def test_cli_set_is_saved_validated_and_must_match_on_resume(tmp_path, capsys):
    run = tmp_path / "set"
    base = ["--device", "cpu", "--num-envs", "2", "--terrain", "plane"]
    items = ["--set", "env.randomization.restitution=false", "env.randomization.friction_range=0.2,1.25"]
    assert train_main(base + ["--max-iterations", "1", "--log-dir", str(run)] + items) == 0
    saved = json.loads((run / "config.json").read_text())["env"]["randomization"]
    assert saved["restitution"] is False and saved["friction_range"] == [0.2, 1.25]
    assert saved["external_force"] is True  # the preset's other fields stay
    resume = base + ["--max-iterations", "2", "--resume", str(run / "model_1.pt")]
    assert train_main(resume) == 2  # without the same --set it is another configuration
    assert "env.randomization.friction_range" in capsys.readouterr().err
    assert train_main(resume + items) == 0
    # After the preset: --randomization released, then one of its fields back to the paper's.
    other = tmp_path / "released"
    assert train_main(base + ["--max-iterations", "1", "--log-dir", str(other), "--randomization", "released",
                              "--set", "env.randomization.external_force=true"]) == 0
    saved = json.loads((other / "config.json").read_text())["env"]["randomization"]
    assert saved["external_force"] is True and saved["friction_range"] == [0.2, 1.25]
    # A value that parses but cannot run is the env's validation error.
    assert train_main(base + ["--set", "env.randomization.friction_range=1.25,0.2"]) == 2
    assert "friction_range range (1.25, 0.2) has min > max" in capsys.readouterr().err
    assert train_main(base + ["--set", "env.randomization.restitution=perhaps"]) == 2
    assert "not a switch value" in capsys.readouterr().err
