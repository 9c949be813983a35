"""Evaluation logic on constructed data: trial outcomes, stairs counting, step heights, command
draws, the velocity protocol's masking, test-terrain geometry, course pieces and curve bands."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from slr_warp.envs.config import ObservationConfig
from slr_warp.evaluation.curves import RunCurves, group_mean_std, parse_run_argument, smooth
from slr_warp.evaluation.latent import segment_index
from slr_warp.evaluation.loading import LoadedActor
from slr_warp.evaluation.metrics import TrackingErrorAccumulator
from slr_warp.evaluation.play import parse_segment
from slr_warp.evaluation.terrain_metrics import TrialTracker, edges_passed, highest_step, summarize_trials
from slr_warp.evaluation.terrain_suite import TrackSpec, build_test_terrain, parse_track
from slr_warp.evaluation.velocity import sample_commands, track_velocity


# ----------------------------------------------------------------------------- terrain trials
def test_trial_tracker_success_fall_off_track_and_timeout():
    # 4 envs on tracks centred at y = 0, 2, 4, 6 (half width 1); spawn x 1, goal x 5.
    n = 4
    tracker = TrialTracker(torch.ones(n), torch.full((n,), 5.0), torch.tensor([0.0, 2.0, 4.0, 6.0]), 1.0)
    y = torch.tensor([0.0, 2.0, 4.0, 6.0])
    no = torch.zeros(n, dtype=torch.int32)
    for step in range(1, 11):  # x = 1 + 0.5 step: reaches 5 at step 8
        x = 1.0 + 0.5 * step * torch.ones(n)
        x[3] = 1.0 + 0.1 * step  # slow: times out at x = 2
        yy = y.clone()
        if step >= 4:
            yy[2] = 4.0 + 1.5  # env 2 leaves its track at step 4 (x would be 3.0)
        done = no.clone()
        if step == 6:
            done[1] = 1  # env 1 falls at step 6: its position then is the respawn, ignored
            x[1] = 1.0
        tracker.update(torch.stack((x, yy, torch.zeros(n)), -1), done, step * 0.02)
    out = tracker.outcomes()
    assert out["success"].tolist() == [True, False, False, False]
    assert out["fell"].tolist() == [False, True, False, False]
    assert out["off_track"].tolist() == [False, False, True, False]
    assert out["timed_out"].tolist() == [False, False, False, True]
    np.testing.assert_allclose(out["x_max"], [5.0, 3.5, 2.5, 2.0])
    np.testing.assert_allclose(out["progress"], [1.0, 2.5 / 4, 1.5 / 4, 1.0 / 4])
    assert out["time_to_target"][0] == pytest.approx(8 * 0.02)
    assert np.isnan(out["time_to_target"][1:]).all()


def test_edges_passed_counts_stairs_in_order_with_margin():
    edges = 2.465 + 0.29 * np.arange(10)  # risers of the 16 x 29 cm test stairs
    x_max = np.array([1.0, 2.465 + 0.19, 2.465 + 0.2, 2.465 + 0.29 * 3 + 0.25, 100.0])
    assert edges_passed(x_max, edges).tolist() == [0, 0, 1, 4, 10]
    assert edges_passed(x_max, edges, margin=0.0).tolist() == [0, 1, 1, 4, 10]
    assert edges_passed(x_max, edges[::-1]).tolist() == [0, 0, 1, 4, 10]  # order of the input does not matter


def test_summarize_trials_rates_and_stairs():
    outcomes = {
        "success": np.array([True, False, False, True]), "fell": np.array([False, True, False, False]),
        "off_track": np.array([False, False, True, False]), "timed_out": np.array([False, False, False, False]),
        "progress": np.array([1.0, 0.5, 0.25, 1.0]), "x_max": np.array([6.5, 2.9, 2.0, 6.5]),
        "time_to_target": np.array([10.0, np.nan, np.nan, 12.0]),
    }
    s = summarize_trials(outcomes, np.array([2.5, 2.8]))
    assert s["success_rate"] == 0.5 and s["fall_rate"] == 0.25 and s["off_track_rate"] == 0.25
    assert s["progress_mean"] == pytest.approx(0.6875)
    assert s["progress_std"] == pytest.approx(np.std([1.0, 0.5, 0.25, 1.0]))
    assert s["time_to_target_mean"] == pytest.approx(11.0)
    assert s["edge_count"] == 2 and s["edges_climbed_min"] == 0 and s["edges_climbed_max"] == 2
    assert s["edges_climbed_mean"] == pytest.approx((2 + 1 + 0 + 2) / 4)
    assert "edge_count" not in summarize_trials(outcomes, None)


def test_highest_step():
    heights = [0.05, 0.10, 0.15, 0.20, 0.25]
    assert highest_step(heights, [1.0, 1.0, 0.25, 0.5, 0.0]) == 0.20  # a failing 15 cm does not cap 20 cm
    assert highest_step(heights, [1.0, 1.0, 0.25, 0.5, 0.0], threshold=0.75) == 0.10
    assert highest_step(heights, [0.0] * 5) is None
    assert highest_step([], []) is None


# ----------------------------------------------------------------------------- test terrain
def test_test_terrain_geometry():
    h = 0.058
    suite = build_test_terrain(
        [TrackSpec("stairs_up", height=0.16, tread=0.29), TrackSpec("step", height=0.2),
         TrackSpec("slope_up", slope_deg=20.0, length=3.0), TrackSpec("curb", height=0.15, length=1.0)],
        horizontal_scale=h, track_width=2.0)
    t = suite.terrain
    x0, y0 = t.origin_xy
    assert t.cell_origins.shape == (1, 4, 3) and t.heights.dtype == np.float32

    def row(k):
        return t.heights[int(round((suite.tracks[k].y_center - y0) / h))]

    def at(k, x):
        return float(row(k)[int(round((x - x0) / h))])

    stairs, step, slope, curb = suite.tracks
    assert stairs.label == "stairs_up_16x29cm" and stairs.edges.size == 10
    np.testing.assert_allclose(np.diff(stairs.edges), 0.29, atol=1e-9)  # 5 samples per tread
    for k, edge in enumerate(stairs.edges):  # (k + 1) risers of 16 cm just past edge k
        assert at(0, edge + 0.5 * h) == pytest.approx(0.16 * (k + 1), abs=1e-6)
        assert at(0, edge - 0.5 * h) == pytest.approx(0.16 * k, abs=1e-6)
    assert at(0, stairs.x_target) == pytest.approx(1.6, abs=1e-6)
    assert stairs.x_target == pytest.approx(stairs.edges[-1] + 0.5 * h + 0.29 + 1.0)
    assert at(1, step.edges[0] + 0.5 * h) == pytest.approx(0.2) and at(1, step.edges[0] - 0.5 * h) == 0.0
    i1, i2 = (int(round((x - x0) / h)) for x in (3.0, 4.0))
    grade = (row(2)[i2] - row(2)[i1]) / ((i2 - i1) * h)
    assert grade == pytest.approx(math.tan(math.radians(20.0)), rel=1e-3)
    assert at(3, curb.edges[0] + 0.5 * h) == pytest.approx(0.15) and at(3, curb.edges[1] + 0.5 * h) == 0.0
    assert curb.edges[1] - curb.edges[0] == pytest.approx(round(1.0 / h) * h)
    for k, track in enumerate(suite.tracks):
        assert t.cell_origins[0, k, 0] == pytest.approx(track.spawn_x)
        assert t.cell_origins[0, k, 2] == pytest.approx(at(k, track.spawn_x))


def test_box_stairs_are_boxes_with_vertical_risers_where_the_spec_says():
    h, w = 0.058, 2.0
    specs = [TrackSpec("box_stairs_up", height=0.16, tread=0.29), TrackSpec("stairs_up", height=0.16, tread=0.29),
             TrackSpec("box_stairs_down", height=0.16, tread=0.29), TrackSpec("box_step", height=0.2)]
    suite = build_test_terrain(specs, horizontal_scale=h, track_width=w)
    up, hf, down, step = suite.tracks
    assert [t.label for t in suite.tracks] == ["box_stairs_up_16x29cm", "stairs_up_16x29cm", "box_stairs_down_16x29cm",
                                               "box_step_20cm"]
    width = round(w / h) * h  # 34 samples: 1.972 m
    first = 2.465  # the run-up ends at sample round(2.5 / h) = 43; the riser lies half a sample before it
    np.testing.assert_allclose(up.edges, first + 0.29 * np.arange(10), atol=1e-9)
    np.testing.assert_allclose(down.edges, up.edges)
    np.testing.assert_allclose(hf.edges, up.edges)
    boxes = suite.boxes
    assert boxes.shape == (10 + 10 + 1, 6)
    x0, x1 = boxes[:, 0] - boxes[:, 3], boxes[:, 0] + boxes[:, 3]
    bottom, top = boxes[:, 2] - boxes[:, 5], boxes[:, 2] + boxes[:, 5]
    np.testing.assert_allclose(bottom, 0.0, atol=1e-6)  # every box stands on the flat heightfield
    np.testing.assert_allclose(boxes[:, 4], 0.5 * width, atol=1e-6)
    np.testing.assert_allclose(boxes[:, 1], np.repeat([0.5 * width, 2.5 * width, 3.5 * width], [10, 10, 1]), atol=1e-6)
    # stairs up: tread k spans riser k to riser k + 1 at 16 (k + 1) cm; the top tread runs to the track's end
    row_end = (suite.terrain.heights.shape[1] - 1 - 2 * round(1.0 / h)) * h
    np.testing.assert_allclose(x0[:10], up.edges, atol=1e-5)
    np.testing.assert_allclose(x1[:10], [*up.edges[1:], row_end], atol=1e-5)
    np.testing.assert_allclose(top[:10], 0.16 * np.arange(1, 11), atol=1e-6)
    assert x1[9] > up.x_target
    # stairs down: the spawn platform (1.6 m, from the track's start) and 9 treads, each 16 cm lower
    np.testing.assert_allclose(x0[10:20], [0.0, *down.edges[:-1]], atol=1e-5)
    np.testing.assert_allclose(x1[10:20], down.edges, atol=1e-5)
    np.testing.assert_allclose(top[10:20], 0.16 * np.arange(10, 0, -1), atol=1e-6)
    assert x0[10] < down.spawn_x < x1[10]
    # the step: one 20 cm box from its riser to the track's end
    np.testing.assert_allclose([x0[20], x1[20], top[20]], [step.edges[0], row_end, 0.2], atol=1e-5)
    # the walking surface (height lookups, spawn heights) is the heightfield track's profile ...
    t = suite.terrain
    rows = [int(round((track.y_center - t.origin_xy[1]) / h)) for track in suite.tracks]
    np.testing.assert_array_equal(t.heights[rows[0]], t.heights[rows[1]])
    assert t.cell_origins[0, 2, 2] == pytest.approx(1.6)
    # ... but the colliding heightfield is flat under the box tracks and unchanged under the others
    for k in (0, 2, 3):
        assert np.abs(suite.collision_heights[rows[k]]).max() == 0.0
    np.testing.assert_array_equal(suite.collision_heights[rows[1]], t.heights[rows[1]])
    assert not build_test_terrain([TrackSpec("stairs_up", height=0.16)]).boxes.size


def test_parse_track_and_segment():
    spec = parse_track("stairs_up:height=0.18,tread=0.3,step_count=6")
    assert (spec.kind, spec.height, spec.tread, spec.step_count) == ("stairs_up", 0.18, 0.3, 6)
    assert parse_track("flat").kind == "flat"
    assert parse_track("curb").label == "curb_15cm" and parse_track("slope_down").label == "slope_down_15deg"
    assert parse_track("box_stairs_up").label == "box_stairs_up_16x29cm" and parse_track("box_step").label == "box_step_15cm"
    for bad in ("stairs:height=1", "step:heigth=0.1", "slope_up:slope_deg=80", "step:height"):
        with pytest.raises(ValueError):
            parse_track(bad)
    seg = parse_segment("0.5,-0.2,1:3")
    assert (seg.vx, seg.vy, seg.yaw_rate, seg.duration_s) == (0.5, -0.2, 1.0, 3.0)
    for bad in ("0.5,0:3", "0.5,0,0", "a,b,c:1", "0,0,0:0"):
        with pytest.raises(ValueError):
            parse_segment(bad)


def test_segment_index():
    bounds = np.array([[0.0, 2.0], [2.0, 10.0], [10.0, 13.6]])
    assert segment_index(np.array([-1.0, 0.0, 1.99, 2.0, 9.0, 10.0, 20.0]), bounds).tolist() == [0, 0, 0, 1, 1, 2, 2]


# ----------------------------------------------------------------------------- velocity protocol
def test_sample_commands_uniform_and_reproducible():
    a = sample_commands(500, 4, 2.0, seed=1)
    assert a.shape == (4, 500, 3) and a.abs().max() <= 2.0
    assert torch.equal(a, sample_commands(500, 4, 2.0, seed=1))
    assert not torch.equal(a, sample_commands(500, 4, 2.0, seed=2))
    assert a.mean().abs() < 0.1 and a.std() == pytest.approx(4.0 / math.sqrt(12.0), rel=0.05)


class _FakeEnv:
    """Moves at exactly the commanded velocity plus ``bias``; terminates on a schedule."""

    def __init__(self, n, falls, bias=(0.0, 0.0, 0.0)):
        self.num_envs = n
        self.cfg = SimpleNamespace(observations=ObservationConfig())
        self.obs_t = torch.zeros(n, 45)
        self.history_t = torch.zeros(n, 10, 45)
        self.commands_t = torch.zeros(n, 3)
        self.base_lin_vel_t = torch.zeros(n, 3)
        self.base_ang_vel_t = torch.zeros(n, 3)
        self.falls = falls  # {global step: [envs]}
        self.bias = torch.tensor(bias)
        self.t = 0
        self.seen = []

    def reset(self):
        self.t = 0

    def set_commands(self, commands, mask=None):
        """Like Go2Env.set_commands: the command and its scaled copy in o_t change at once."""
        mask = torch.ones(self.num_envs, dtype=torch.bool) if mask is None else mask.bool()
        o = self.cfg.observations
        scale = torch.tensor([o.lin_vel_cmd_scale, o.lin_vel_cmd_scale, o.yaw_cmd_scale])
        self.commands_t[mask] = commands[mask]
        self.obs_t[mask, 6:9] = commands[mask] * scale

    def step(self, actions):
        self.seen.append(self.obs_t[:, 6:9].clone())  # the command the policy saw
        v = self.commands_t + self.bias
        self.base_lin_vel_t[:, :2] = v[:, :2]
        self.base_ang_vel_t[:, 2] = v[:, 2]
        done = torch.zeros(self.num_envs, dtype=torch.int32)
        for env in self.falls.get(self.t, []):
            done[env] = 1
            self.commands_t[env] = torch.tensor([9.0, 9.0, 9.0])  # the env redraws a command on reset
        self.t += 1
        return self.obs_t, None, done, {"terminated": done.clone()}


def _actor():
    return LoadedActor(act=lambda obs, hist: torch.zeros(obs.shape[0], 12), method="ppo", env_cfg=None, source=None)


def test_track_velocity_masks_settle_time_and_falls():
    commands = sample_commands(3, 2, 1.0, seed=3)  # 2 windows x 3 envs
    hold, settle = 10, 4
    env = _FakeEnv(3, falls={6: [1]})  # env 1 falls in window 0 at step 6
    result, falls = track_velocity(env, _actor(), commands, hold, settle)
    assert result.lvte_norm == pytest.approx(0.0) and result.avte == pytest.approx(0.0)
    # valid: steps settle..hold-1 of each window; env 1 loses steps 6..9 of window 0
    assert result.valid_count_per_env.tolist() == [12, 12 - 4, 12]
    assert falls.tolist() == [0, 1, 0]
    # the policy saw each window's (scaled) command from the window's first step on, and the
    # fallen env got its command back right after the reset
    scale = torch.tensor([2.0, 2.0, 0.25])
    for step, seen in enumerate(env.seen):
        np.testing.assert_allclose(seen, commands[step // hold] * scale, atol=1e-6)


def test_track_velocity_error_of_a_constant_bias():
    commands = sample_commands(2, 1, 1.0, seed=1)
    env = _FakeEnv(2, falls={}, bias=(0.1, -0.2, 0.3))
    result, _ = track_velocity(env, _actor(), commands, 5, 0)
    assert result.lvte_norm == pytest.approx(0.1 ** 2 + 0.2 ** 2) and result.avte == pytest.approx(0.09)



def test_standing_still_reference_is_the_command_energy_over_the_same_valid_samples():
    commands = sample_commands(3, 2, 1.0, seed=5)  # 2 windows x 3 envs
    hold, settle = 10, 4
    env = _FakeEnv(3, falls={3: [0], 16: [2]})  # env 0 falls in window 0's settle time, env 2 in window 1
    standing = TrackingErrorAccumulator(3)
    track_velocity(env, _actor(), commands, hold, settle, standing)
    still = standing.result()
    # by hand: valid steps per (window, env) are settle..hold-1 except after a fall in that window
    counts = np.array([[6, 6, 6], [6, 6, 6 - 4]], dtype=np.float64)  # env 2 falls at step 6 of window 1
    counts[0, 0] = 0  # env 0 fell before window 0's measured steps began
    c = commands.double().numpy()
    lin = (c[..., 0] ** 2 + c[..., 1] ** 2) * counts
    ang = c[..., 2] ** 2 * counts
    assert still.lvte_norm == pytest.approx(lin.sum() / counts.sum())
    assert still.avte == pytest.approx(ang.sum() / counts.sum())
    # the policy tracked exactly, so it beats standing still by the whole reference
    assert still.lvte_norm > 0.05

# ----------------------------------------------------------------------------- curves
def test_group_mean_std_interpolates_within_each_run():
    a = RunCurves("slr", None, {"r": (np.array([0, 10, 20]), np.array([0.0, 1.0, 2.0]))})
    b = RunCurves("slr", None, {"r": (np.array([0, 20]), np.array([2.0, 4.0]))})
    c = RunCurves("slr", None, {"r": (np.array([0, 10]), np.array([1.0, 1.0]))})
    steps, mean, std, count = group_mean_std([a, b, c], "r")
    assert steps.tolist() == [0, 10, 20]
    # at 10: a = 1, b = 3 (interpolated), c = 1; at 20: a = 2, b = 4 (c ended at 10)
    np.testing.assert_allclose(mean, [1.0, 5.0 / 3.0, 3.0])
    np.testing.assert_allclose(std, [np.std([0, 2, 1]), np.std([1, 3, 1]), 1.0])
    assert count.tolist() == [3, 3, 2]
    assert group_mean_std([a], "missing")[0].size == 0


def test_a_single_point_is_drawn_and_no_panel_overlaps_its_neighbour():
    from slr_warp.evaluation.curves import curves_figure

    steps = np.arange(1, 401)
    long = RunCurves("released", None, {"episode/reward": (steps, 0.03 * steps),
                                        "terrain/mean_level": (steps, 2.5 - 0.005 * steps),
                                        "episode/length": (steps, 2.5 * steps)})
    long.series["eval/quick_lvte_norm"] = (np.array([250]), np.array([0.545]))
    tags = ("episode/reward", "terrain/mean_level", "episode/length", "eval/quick_lvte_norm")  # the campaign's
    figure, summary = curves_figure([long], tags)
    assert summary["released"]["eval/quick_lvte_norm"]["final_mean"] == pytest.approx(0.545)
    axes = figure.axes[:4]
    marked = [line for line in axes[3].get_lines() if line.get_marker() == "o"]
    assert [(float(x), float(y)) for line in marked for x, y in line.get_xydata()] == [(250.0, 0.545)]
    lo, hi = axes[3].get_ylim()
    assert lo < 0.545 < hi and axes[3].get_xlim() == axes[0].get_xlim()  # one iteration axis for all
    assert "LVTE norm" in axes[3].get_ylabel()
    _assert_no_overlap(figure, axes)
    six = ("episode/reward", "episode/length", "terrain/mean_level", "train/learning_rate", "loss/kl",
           "eval/quick_lvte_norm")  # two rows of three
    long.series.update({"train/learning_rate": (steps, 1e-5 + 0 * steps), "loss/kl": (steps, 0.01 + 0 * steps)})
    figure, _ = curves_figure([long, RunCurves("from scratch", None, dict(long.series))], six)
    shown = [ax for ax in figure.axes if ax.get_visible() and ax.get_title()]
    assert [ax.get_title() for ax in shown] == list(six)
    assert [t.get_text() for t in figure.legends[0].get_texts()] == ["released (n=1)", "from scratch (n=1)"]
    assert not any(ax.get_legend() for ax in shown)  # one legend for the figure, over no curve
    from matplotlib.text import Text

    title = [t for t in figure.findobj(Text) if t.get_text() == figure.get_suptitle()]
    _assert_no_overlap(figure, shown + [figure.legends[0], *title])


def _assert_no_overlap(figure, parts):
    """No two of ``parts`` (panels with their tick and axis labels, legends) share a pixel."""
    figure.draw_without_rendering()  # lays the figure out
    renderer = figure.canvas.get_renderer()
    boxes = [part.get_tightbbox(renderer) if hasattr(part, "get_tightbbox") else part.get_window_extent(renderer)
             for part in parts]
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            apart = a.x1 <= b.x0 or b.x1 <= a.x0 or a.y1 <= b.y0 or b.y1 <= a.y0
            assert apart, "a panel's labels run into another panel or the legend"


def test_smooth_and_run_argument():
    np.testing.assert_allclose(smooth(np.array([1.0, 3.0, np.nan, 5.0]), 2), [1.0, 2.0, 3.0, 5.0])
    assert parse_run_argument("slr=runs/a") == ("slr", __import__("pathlib").Path("runs/a"))
    assert parse_run_argument("runs/a")[0] is None


def test_velocity_report_gives_both_lvte_conventions():
    from slr_warp.evaluation.metrics import TrackingErrors
    from slr_warp.evaluation.velocity import VelocityProtocol, _summary, velocity_table

    one = TrackingErrors.from_sums(torch.tensor([0.6, 0.2]), torch.tensor([0.1, 0.1]), torch.tensor([2, 2]))
    two = TrackingErrors.from_sums(torch.tensor([0.2, 0.2]), torch.tensor([0.1, 0.1]), torch.tensor([2, 2]))
    runs = [{"falls": 0, "valid_samples": 4, "standing_lvte_norm": 0.6, "standing_avte": 0.3}] * 2
    out = _summary([one, two], runs, VelocityProtocol(num_envs=2, commands_per_env=1))
    # by hand: LVTE norm per run 0.8 / 4 = 0.2 and 0.4 / 4 = 0.1; per component half of each
    assert out["lvte_norm_mean"] == pytest.approx(0.15) and out["lvte_per_component_mean"] == pytest.approx(0.075)
    assert out["lvte_per_component_std"] == pytest.approx(0.025)
    table = velocity_table({"label": "slr", "results": {"[-1, 1]": out}})
    header, _, row = table.splitlines()
    assert header.split(" | ")[2:4] == ["LVTE norm", "LVTE per component"]
    assert row.split(" | ")[2:4] == ["0.150 ± 0.050", "0.075 ± 0.025"]
    assert "LVTE norm standing still" in header
