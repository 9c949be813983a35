"""Reward kernel against NumPy on hand-made states (CPU)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import warp as wp

from slr_warp.envs.config import RewardConfig, paper_rewards, released_code_rewards
from slr_warp.envs.rewards import RewardComputer
from slr_warp.kernels.reward_terms import PARAMS, REWARD_TERMS, RewardParam, TermState
from slr_warp.kernels import rewards as rk

DEVICE = "cpu"
N, J, F = 5, 12, 4
DT = 0.02
ACC_DT = 0.005


def random_state(seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    gravity = rng.normal(size=(N, 3)) * [0.2, 0.2, 1.0] + [0.0, 0.0, -1.0]
    return {
        "base_lin_vel_b": rng.uniform(-1.0, 1.0, (N, 3)),
        "base_ang_vel_b": rng.uniform(-1.5, 1.5, (N, 3)),
        "projected_gravity": gravity / np.linalg.norm(gravity, axis=1, keepdims=True),
        "commands": rng.uniform(-1.0, 1.0, (N, 3)),
        "base_height": rng.uniform(0.2, 0.4, N),
        "joint_vel": rng.uniform(-5.0, 5.0, (N, J)),
        "joint_vel_prev": rng.uniform(-5.0, 5.0, (N, J)),
        "joint_torque": rng.uniform(-20.0, 20.0, (N, J)),
        "actions": rng.uniform(-1.0, 1.0, (N, J)),
        "actions_prev": rng.uniform(-1.0, 1.0, (N, J)),
        "actions_prev2": rng.uniform(-1.0, 1.0, (N, J)),
        "foot_pos_b": rng.uniform(-0.35, 0.0, (N, F, 3)),
        "foot_vel_b": rng.uniform(-1.0, 1.0, (N, F, 3)),
        "foot_contact": rng.integers(0, 2, (N, F)).astype(np.int32),
    }


def neutral_state() -> dict[str, np.ndarray]:
    """Standing still on target: every raw term is 0, except the tracking terms which are 1."""
    feet = np.zeros((N, F, 3))
    feet[:, :, 2] = -0.22
    gravity = np.zeros((N, 3))
    gravity[:, 2] = -1.0
    z3, zj = np.zeros((N, 3)), np.zeros((N, J))
    return {
        "base_lin_vel_b": z3.copy(), "base_ang_vel_b": z3.copy(), "projected_gravity": gravity,
        "commands": z3.copy(), "base_height": np.full(N, 0.32), "joint_vel": zj.copy(),
        "joint_vel_prev": zj.copy(), "joint_torque": zj.copy(), "actions": zj.copy(),
        "actions_prev": zj.copy(), "actions_prev2": zj.copy(), "foot_pos_b": feet,
        "foot_vel_b": np.zeros((N, F, 3)), "foot_contact": np.ones((N, F), np.int32),
    }  # fmt: skip


def numpy_raw_terms(s: dict[str, np.ndarray], cfg: RewardConfig, acc_dt: float) -> np.ndarray:
    """Independent NumPy version of Table A1, columns in REWARD_TERMS order, shape (N, K), for a
    reward computer's first step (feet air time: no foot has air time yet, so 0)."""
    v, w, cmd = s["base_lin_vel_b"], s["base_ang_vel_b"], s["commands"]
    sig = cfg.tracking_sigma
    qdd = (s["joint_vel"] - s["joint_vel_prev"]) / acc_dt
    a, a1, a2 = s["actions"], s["actions_prev"], s["actions_prev2"]
    foot_speed = np.linalg.norm(s["foot_vel_b"][:, :, :2], axis=2)
    cols = {
        "power": np.sum(np.abs(s["joint_torque"]) * np.abs(s["joint_vel"]), axis=1),
        "tracking_lin_vel": np.exp(-np.sum((cmd[:, :2] - v[:, :2]) ** 2, axis=1) / sig),
        "tracking_ang_vel": np.exp(-((cmd[:, 2] - w[:, 2]) ** 2) / sig),
        "lin_vel_z": v[:, 2] ** 2,
        "ang_vel_xy": np.sum(w[:, :2] ** 2, axis=1),
        "joint_acc": np.sum(qdd**2, axis=1),
        "base_height": (cfg.base_height_target - s["base_height"]) ** 2,
        "joint_torques": np.sum(s["joint_torque"] ** 2, axis=1),
        "action_rate": np.sum((a - a1) ** 2, axis=1),
        "action_smoothness": np.sum((a - 2.0 * a1 + a2) ** 2, axis=1),
        "foot_clearance": np.sum((cfg.foot_clearance_target - s["foot_pos_b"][:, :, 2]) ** 2 * foot_speed, axis=1),
        "orientation": np.sum(s["projected_gravity"][:, :2] ** 2, axis=1),
        "feet_air_time": np.zeros(len(v)),
    }
    return np.stack([cols[name] for name in REWARD_TERMS], axis=1)


def to_warp(s: dict[str, np.ndarray]) -> dict[str, wp.array]:
    out = {}
    for name, x in s.items():
        if x.dtype == np.int32:
            out[name] = wp.array(x, dtype=wp.int32, device=DEVICE)
            continue
        x = np.ascontiguousarray(x, dtype=np.float32)
        dtype = wp.vec3 if x.ndim >= 2 and x.shape[-1] == 3 else wp.float32
        out[name] = wp.array(x, dtype=dtype, device=DEVICE)
    return out


def only(name: str, weight: float = -1.5, **kw) -> RewardConfig:
    """Config with every weight 0 except `name`."""
    zeros = {term: 0.0 for term in REWARD_TERMS}
    zeros[name] = weight
    return dataclasses.replace(paper_rewards(), **zeros, **kw)


def make_computer(cfg: RewardConfig, s: dict[str, np.ndarray], acc_dt: float | None = ACC_DT) -> RewardComputer:
    return RewardComputer(cfg, N, to_warp(s), dt_policy=DT, joint_acc_dt=acc_dt, device=DEVICE)


def run(cfg: RewardConfig, s: dict[str, np.ndarray], computer=None):
    """Rewards of state ``s``; a given ``computer`` gets ``s`` copied into its input arrays."""
    if computer is None:
        computer = make_computer(cfg, s)
    else:
        for name, arr in to_warp(s).items():
            wp.copy(getattr(computer.inputs, name), arr)
    computer.compute()
    return computer, computer.reward.numpy().copy(), computer.term_values.numpy().copy()  # CPU views alias


# ----------------------------------------------------------------------------- config


def test_paper_defaults():
    cfg = paper_rewards()
    expected = {
        "power": -2e-5, "tracking_lin_vel": 1.0, "tracking_ang_vel": 0.5, "lin_vel_z": -2.0,
        "ang_vel_xy": -0.05, "joint_acc": -2.5e-7, "base_height": -10.0, "joint_torques": 0.0,
        "action_rate": -0.01, "action_smoothness": -0.01, "foot_clearance": -0.01, "orientation": -0.2,
        "feet_air_time": 0.0,  # legged_gym's, not in Table A1: off
    }  # fmt: skip
    assert set(expected) == set(REWARD_TERMS) and len(REWARD_TERMS) == 13
    w = cfg.weights()
    assert w.dtype == np.float32 and w.shape == (13,)
    np.testing.assert_allclose(w, np.array([expected[n] for n in REWARD_TERMS], np.float32))
    assert cfg.tracking_sigma == 0.25 and cfg.base_height_target == 0.32
    assert cfg.foot_clearance_target == -0.22 and cfg.only_positive_rewards is True
    assert cfg.air_time_target == 0.5 and cfg.air_time_min_command == 0.1
    assert "joint_torques" not in cfg.enabled_terms()
    assert released_code_rewards().foot_clearance == -0.5
    assert rk.TERM_COUNT == len(REWARD_TERMS)


# ----------------------------------------------------------------------------- each term


@pytest.mark.parametrize("name", REWARD_TERMS)
def test_single_term_matches_numpy(name):
    """Only `name` has a weight: its column is w * dt * raw, all others 0, total = that column."""
    cfg = only(name, only_positive_rewards=False)
    s = random_state(seed=REWARD_TERMS.index(name))
    _, reward, terms = run(cfg, s)
    k = REWARD_TERMS.index(name)
    expected = -1.5 * DT * numpy_raw_terms(s, cfg, ACC_DT)[:, k]
    np.testing.assert_allclose(terms[:, k], expected, rtol=2e-5, atol=1e-9)
    assert np.all(np.delete(terms, k, axis=1) == 0.0)
    np.testing.assert_allclose(reward, expected, rtol=2e-5, atol=1e-9)


# Hand-worked cases: (term, changes to env 0 of the neutral state, raw value of env 0).
HAND_CASES = [
    ("power", {"joint_torque": [2.0, -3.0], "joint_vel": [-1.5, 0.5]}, 2.0 * 1.5 + 3.0 * 0.5),
    ("tracking_lin_vel", {"commands": [1.0, 0.5, 0.3], "base_lin_vel_b": [0.5, 0.0, 0.9]}, np.exp(-0.5 / 0.25)),
    ("tracking_ang_vel", {"commands": [0.4, 0.0, 1.0], "base_ang_vel_b": [0.7, 0.2, 0.5]}, np.exp(-0.25 / 0.25)),
    ("lin_vel_z", {"base_lin_vel_b": [0.3, -0.2, -0.5]}, 0.25),
    ("ang_vel_xy", {"base_ang_vel_b": [0.3, -0.4, 2.0]}, 0.25),
    ("joint_acc", {"joint_vel": [0.1, 0.0], "joint_vel_prev": [0.0, 0.02]}, (0.1 / ACC_DT) ** 2 + (0.02 / ACC_DT) ** 2),
    ("base_height", {"base_height": 0.22}, 0.01),
    ("joint_torques", {"joint_torque": [3.0, -4.0]}, 25.0),
    ("action_rate", {"actions": [0.5, 0.1], "actions_prev": [0.2, 0.3]}, 0.09 + 0.04),
    ("action_smoothness", {"actions": [1.0, 0.0], "actions_prev": [0.5, 0.5], "actions_prev2": [0.5, 0.0]}, 0.25 + 1.0),
    ("foot_clearance", {"foot_pos_b": [[0.2, 0.1, -0.12]], "foot_vel_b": [[3.0, 4.0, 9.0]]}, 0.01 * 5.0),
    ("orientation", {"projected_gravity": [0.6, 0.0, -0.8]}, 0.36),
]  # fmt: skip


@pytest.mark.parametrize("name,changes,raw0", HAND_CASES, ids=[c[0] for c in HAND_CASES])
def test_single_term_hand_worked(name, changes, raw0):
    """Neutral state with one term excited in env 0; the other envs give the term's rest value."""
    s = neutral_state()
    for key, value in changes.items():
        value = np.asarray(value, dtype=np.float64)
        if s[key].ndim == 1:
            s[key][0] = value
        else:
            s[key][(0,) + tuple(slice(0, n) for n in value.shape)] = value
    weight = 0.7
    cfg = only(name, weight, only_positive_rewards=False)
    _, reward, terms = run(cfg, s)
    k = REWARD_TERMS.index(name)
    rest = 1.0 if name.startswith("tracking_") else 0.0
    expected = weight * DT * np.array([raw0] + [rest] * (N - 1))
    np.testing.assert_allclose(terms[:, k], expected, rtol=1e-5, atol=1e-10)
    np.testing.assert_allclose(reward, expected, rtol=1e-5, atol=1e-10)
    np.testing.assert_allclose(numpy_raw_terms(s, cfg, ACC_DT)[:, k], expected / (weight * DT), rtol=1e-12)


def test_neutral_state_only_tracking_rewards():
    """A robot standing still on target with a zero command earns exactly the tracking weights."""
    cfg = dataclasses.replace(paper_rewards(), joint_torques=1.0, only_positive_rewards=False)
    _, reward, terms = run(cfg, neutral_state())
    np.testing.assert_allclose(reward, (1.0 + 0.5) * DT, rtol=1e-6)
    np.testing.assert_allclose(terms.sum(axis=1), reward, rtol=1e-6)


# ----------------------------------------------------------------------------- a term with state


def numpy_feet_air_time(contacts, commands, resets, dt, target=0.5, min_command=0.1):
    """legged_gym's _reward_feet_air_time step by step (float32, as on the device): raw values (T, N)
    and the final air times (N, F) and last contacts. ``resets[t]`` (N,) marks the envs whose
    episode starts after step t (air time and last contact cleared)."""
    air = np.zeros(contacts.shape[1:], np.float32)
    last = np.zeros(contacts.shape[1:], bool)
    moving = np.linalg.norm(commands[:, :2], axis=1) > min_command
    raw = []
    for contact, reset in zip(contacts.astype(bool), resets):
        filtered = contact | last
        last = contact
        first = (air > 0.0) & filtered
        air = air + np.float32(dt)
        raw.append(np.sum((air - np.float32(target)) * first, axis=1) * moving)
        air = air * ~filtered
        air[reset], last[reset] = 0.0, False
    return np.array(raw), air, last.astype(np.int32)


def test_feet_air_time_matches_legged_gym_over_steps_and_restarts_with_the_episode():
    steps, weight = 32, 2.0
    rng = np.random.default_rng(21)
    contacts = (rng.random((steps, N, F)) < 0.45).astype(np.int32)
    contacts[:, 4] = [[0, 0, 1, 1]] * 5 + [[1, 0, 0, 1]] + [[0, 0, 0, 0]] + [[1, 1, 1, 1]] * 25  # lost for one step
    contacts[:, 2, 0] = np.arange(steps) >= 28  # a long step: 0.58 s in the air, more than 0.5 s
    resets = np.zeros((steps, N), bool)
    resets[6, [1, 3]] = True
    s = random_state(seed=5)
    s["commands"][0, :2] = [0.05, 0.06]  # slower than 0.1 m/s: pays nothing
    s["commands"][[2, 4], :2] = [0.5, 0.0]
    s["foot_contact"] = contacts[0]
    cfg = only("feet_air_time", weight, only_positive_rewards=False)
    computer = make_computer(cfg, s)
    assert set(computer.carried_arrays()) == {"episode_sums", "air_time", "last_foot_contact"}
    k = REWARD_TERMS.index("feet_air_time")
    got = []
    for t in range(steps):
        wp.copy(computer.inputs.foot_contact, wp.array(contacts[t], dtype=wp.int32, device=DEVICE))
        computer.compute()
        got.append(computer.term_values.numpy()[:, k].copy())
        computer.start_episodes(wp.array(resets[t].astype(np.int32), dtype=wp.int32, device=DEVICE))
    raw, air, last = numpy_feet_air_time(contacts, s["commands"], resets, DT)
    assert np.count_nonzero(raw) > 5 and np.any(raw < 0) and np.any(raw > 0), "the data must exercise the term"
    np.testing.assert_allclose(np.array(got), weight * DT * raw, rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(computer.term_state["air_time"].numpy(), air)
    np.testing.assert_array_equal(computer.term_state["last_foot_contact"].numpy(), last)
    # hand-worked env 4: foot 0 lands at step 5 after 5 steps in the air (t_air 0.12 s with the
    # landing step); its contact lost at step 6 is kept by the filter. Foot 1 lands at step 7
    # (0.16 s), foot 2 too (0.04 s: its lost contact at step 5 was filtered, step 6 was in the air).
    np.testing.assert_allclose(raw[:12, 4], [0, 0, 0, 0, 0, 0.12 - 0.5, 0, (0.16 - 0.5) + (0.04 - 0.5), 0, 0, 0, 0],
                               rtol=1e-5, atol=1e-7)
    computer.restart()
    assert not computer.term_state["air_time"].numpy().any() and not computer.term_state["last_foot_contact"].numpy().any()


def test_a_term_that_is_off_keeps_no_state():
    computer = make_computer(paper_rewards(), random_state())
    assert computer.term_state == {} and set(computer.carried_arrays()) == {"episode_sums"}


# ----------------------------------------------------------------------------- fused total


def test_fused_total_is_weighted_dt_scaled_sum():
    cfg = dataclasses.replace(paper_rewards(), joint_torques=-1e-4, only_positive_rewards=False)
    s = random_state(seed=42)
    _, reward, terms = run(cfg, s)
    expected_terms = numpy_raw_terms(s, cfg, ACC_DT) * cfg.weights().astype(np.float64) * DT
    np.testing.assert_allclose(terms, expected_terms, rtol=2e-5, atol=1e-9)
    np.testing.assert_allclose(reward, expected_terms.sum(axis=1), rtol=2e-5, atol=1e-7)
    np.testing.assert_allclose(reward, terms.sum(axis=1), rtol=1e-5, atol=1e-8)


def test_joint_acc_dt_defaults_to_policy_dt():
    cfg = only("joint_acc", only_positive_rewards=False)
    s = random_state(seed=3)
    computer = make_computer(cfg, s, acc_dt=None)
    computer.compute()
    k = REWARD_TERMS.index("joint_acc")
    expected = -1.5 * DT * numpy_raw_terms(s, cfg, DT)[:, k]
    np.testing.assert_allclose(computer.term_values.numpy()[:, k], expected, rtol=2e-5)


def test_clip_at_zero():
    s = neutral_state()
    s["base_lin_vel_b"][:2, 2] = -1.0  # envs 0 and 1 fall: -2 * 1^2 outweighs tracking (+1.5)
    clipped_cfg = paper_rewards()
    _, reward, terms = run(clipped_cfg, s)
    _, reward_raw, terms_raw = run(dataclasses.replace(clipped_cfg, only_positive_rewards=False), s)
    total = terms_raw.sum(axis=1)
    assert np.all(total[:2] < 0.0) and np.all(total[2:] > 0.0)
    np.testing.assert_allclose(reward, np.maximum(total, 0.0), rtol=1e-6)
    np.testing.assert_allclose(reward_raw, total, rtol=1e-6)
    np.testing.assert_array_equal(terms, terms_raw)  # clipping touches only the total


def test_zero_weight_terms_write_zero_and_are_skipped():
    cfg = dataclasses.replace(paper_rewards(), power=0.0, joint_torques=0.0, foot_clearance=0.0,
                              only_positive_rewards=False)  # fmt: skip
    s = random_state(seed=7)
    s["joint_torque"][:] = np.nan  # only read by the two disabled torque terms
    s["foot_vel_b"][:] = np.inf  # only read by the disabled foot clearance term
    computer = make_computer(cfg, s)
    computer.term_values.fill_(7.0)  # stale values must be overwritten
    _, reward, terms = run(cfg, s, computer)
    off = [REWARD_TERMS.index(n) for n in ("power", "joint_torques", "foot_clearance")]
    assert np.all(terms[:, off] == 0.0)
    assert np.all(np.isfinite(reward)) and np.all(np.isfinite(terms))
    on = [k for k in range(len(REWARD_TERMS)) if k not in off]
    expected = numpy_raw_terms(s, cfg, ACC_DT)[:, on] * cfg.weights()[on] * DT
    np.testing.assert_allclose(terms[:, on], expected, rtol=2e-5, atol=1e-9)


def test_bad_inputs_are_rejected():
    def build(arrays):
        return RewardComputer(paper_rewards(), N, arrays, dt_policy=DT, device=DEVICE)

    arrays = to_warp(random_state())
    arrays["actions_prev"] = wp.zeros((N, J - 1), dtype=float, device=DEVICE)
    with pytest.raises(ValueError, match="actions_prev"):
        build(arrays)
    arrays = to_warp(random_state())
    arrays["commands"] = wp.zeros((N, 3), dtype=float, device=DEVICE)
    with pytest.raises(TypeError, match="commands"):
        build(arrays)
    arrays = to_warp(random_state())
    arrays["base_height"] = wp.zeros(N + 1, dtype=float, device=DEVICE)
    with pytest.raises(ValueError, match="base_height"):
        build(arrays)
    arrays = to_warp(random_state())
    del arrays["foot_vel_b"]
    with pytest.raises(ValueError, match="missing.*foot_vel_b"):
        build(arrays)


# ----------------------------------------------------------------------------- episode sums


@pytest.mark.parametrize("mask_dtype", [wp.bool, wp.int32, wp.uint8])
def test_episode_sums_accumulate_and_reset_masked(mask_dtype):
    cfg = dataclasses.replace(paper_rewards(), only_positive_rewards=False)
    computer, _, terms_a = run(cfg, random_state(seed=1))
    _, _, terms_b = run(cfg, random_state(seed=2), computer)
    sums = computer.episode_sums.numpy().copy()
    np.testing.assert_allclose(sums, terms_a + terms_b, rtol=1e-6, atol=1e-12)

    mask = np.array([1, 0, 1, 0, 0])
    episode_length_s = 20.0
    means = computer.reset_episode_sums(wp.array(mask, dtype=mask_dtype, device=DEVICE), episode_length_s)
    assert means is computer.episode_term_means and means.shape == (len(REWARD_TERMS),)
    expected_means = sums[mask == 1].mean(axis=0) / episode_length_s
    np.testing.assert_allclose(means.numpy(), expected_means, rtol=1e-5, atol=1e-12)
    assert computer.reset_count.numpy()[0] == 2
    after = computer.episode_sums.numpy()
    assert np.all(after[mask == 1] == 0.0)
    np.testing.assert_array_equal(after[mask == 0], sums[mask == 0])

    # next step: reset envs start again from zero, the others keep accumulating
    _, _, terms_c = run(cfg, random_state(seed=3), computer)
    expected = np.where(mask[:, None] == 1, terms_c, sums + terms_c)
    np.testing.assert_allclose(computer.episode_sums.numpy(), expected, rtol=1e-6, atol=1e-12)


def test_reset_with_empty_mask_gives_zero_means():
    computer, _, _ = run(paper_rewards(), random_state())
    sums = computer.episode_sums.numpy().copy()
    computer.episode_term_means.fill_(3.0)
    computer.reset_episode_sums(wp.zeros(N, dtype=wp.bool, device=DEVICE), 20.0)
    assert np.all(computer.episode_term_means.numpy() == 0.0)
    assert computer.reset_count.numpy()[0] == 0
    np.testing.assert_array_equal(computer.episode_sums.numpy(), sums)


def test_diverged_worlds_lose_their_reward_terms_and_sums_and_no_other_world_does():
    rng = np.random.default_rng(3)
    reward0 = rng.normal(size=4).astype(np.float32)
    terms0, sums0 = rng.normal(size=(4, 5)).astype(np.float32), rng.normal(size=(4, 5)).astype(np.float32)
    terms0[2] = 1e30  # finite but exploded
    diverged = np.array([0, 1, 1, 0], np.int32)
    reward, terms, sums = wp.array(reward0), wp.array(terms0), wp.array(sums0)
    wp.launch(rk.drop_diverged_rewards_kernel, dim=4, inputs=[wp.array(diverged, dtype=wp.int32)],
              outputs=[reward, terms, sums], device="cpu")
    keep = diverged == 0
    np.testing.assert_array_equal(reward.numpy(), np.where(keep, reward0, 0.0))
    np.testing.assert_array_equal(terms.numpy(), np.where(keep[:, None], terms0, 0.0))
    np.testing.assert_array_equal(sums.numpy(), np.where(keep[:, None], sums0, 0.0))


# ----------------------------------------------------------------------------- the table


def test_the_config_has_one_weight_per_table_row_with_its_default():
    names = [f.name for f in dataclasses.fields(RewardConfig)]
    assert names[: len(rk.TERMS)] == list(REWARD_TERMS) == [t.name for t in rk.TERMS]
    assert all(getattr(RewardConfig(), t.name) == t.weight for t in rk.TERMS)
    assert names[len(rk.TERMS):] == ["tracking_sigma", "base_height_target", "foot_clearance_target",
                                     "air_time_target", "air_time_min_command", "only_positive_rewards"]
    params = {p.name: p for t in rk.TERMS for p in t.params}
    assert list(params) == [p.name for p in PARAMS]  # each once, in table order
    for p in PARAMS:  # a default inside its declared range, in the notation of the config checks
        assert getattr(RewardConfig(), p.name) == p.default
        assert {"any": True, "> 0": p.default > 0, ">= 0": p.default >= 0}[p.valid], p


@wp.func
def reward_planar_speed(s: rk.RewardInputs, env: int) -> float:
    v = s.base_lin_vel_b[env]
    return wp.sqrt(v[0] * v[0] + v[1] * v[1])


def test_a_term_added_to_the_table_is_evaluated_beside_the_others():
    """The README's "extending" example: one function, one table row."""
    terms = rk.TERMS + (rk.RewardTerm("planar_speed", 0.3, ("base_lin_vel_b",)),)
    kernel = rk.reward_kernel(terms, functions={"planar_speed": reward_planar_speed}, module="unique")
    cfg = dataclasses.replace(paper_rewards(), only_positive_rewards=False)
    s = random_state(seed=11)
    computer, reward, terms_before = run(cfg, s)
    k = len(terms)
    weights = wp.array(np.append(cfg.weights(), 0.3).astype(np.float32), device=DEVICE)
    out = [wp.zeros(N, dtype=float, device=DEVICE), wp.zeros((N, k), dtype=float, device=DEVICE),
           wp.zeros((N, k), dtype=float, device=DEVICE)]
    wp.launch(kernel, dim=N, inputs=[computer.inputs, weights, DT, 0], outputs=out, device=DEVICE)
    values = out[1].numpy()
    speed = np.linalg.norm(s["base_lin_vel_b"][:, :2], axis=1)
    np.testing.assert_allclose(values[:, -1], 0.3 * DT * speed, rtol=1e-5)
    np.testing.assert_array_equal(values[:, :-1], terms_before)  # the others are untouched
    np.testing.assert_allclose(out[0].numpy(), reward + 0.3 * DT * speed, rtol=1e-5, atol=1e-8)


def test_a_row_reading_an_unknown_input_is_refused():
    with pytest.raises(TypeError, match="lacks"):
        rk.check_table(rk.TERMS + (rk.RewardTerm("orientation_x", 1.0, ("base_speed",)),),
                       {"orientation_x": reward_planar_speed})
    with pytest.raises(TypeError, match="no function reward_base_speed"):
        rk.check_table(rk.TERMS + (rk.RewardTerm("base_speed", 1.0, ("base_lin_vel_b",)),))


def test_a_row_declaring_a_parameter_or_state_outside_the_table_or_otherwise_is_refused():
    with pytest.raises(TypeError, match="no parameter or state field"):
        rk.check_table(rk.TERMS + (rk.RewardTerm("planar_speed", 1.0, ("base_lin_vel_b",),
                                                 (RewardParam("speed_scale", 1.0, "> 0", "m/s"),)),),
                       {"planar_speed": reward_planar_speed})
    with pytest.raises(TypeError, match="no parameter or state field"):
        rk.check_table(rk.TERMS + (rk.RewardTerm("planar_speed", 1.0, ("base_lin_vel_b",), (),
                                                 (TermState("commands", "float32", "foot_contact"),)),),
                       {"planar_speed": reward_planar_speed})
    sigma = RewardParam("tracking_sigma", 0.5, "> 0", "another default")
    with pytest.raises(TypeError, match="declared twice"):
        rk.check_table(rk.TERMS + (rk.RewardTerm("planar_speed", 1.0, ("base_lin_vel_b",), (sigma,)),),
                       {"planar_speed": reward_planar_speed})
