"""slr-eval video: a playable clip rendered headless with MuJoCo, of the policy's rollout.

The pictures are checked on their pixels: the robot is drawn orange (red well above green and
blue), the ground in warm greys (red >= blue) and the sky and fog in blues (blue above red). A
robot in the picture has orange pixels around the middle of its tile; a ground that fills the
lower part of the picture has no sky-blue pixel there (a near clip plane in front of the robot,
or a camera inside a terrain, shows sky or nothing below the robot).
"""

import numpy as np
import pytest

from slr_warp.cli.evaluate import main as eval_main
from test_runner import one_iteration_checkpoint


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return one_iteration_checkpoint(tmp_path_factory.mktemp("run"), "slr")


def robot_pixels(tile: np.ndarray) -> np.ndarray:
    """(H, W) bool: orange pixels, lit or in shadow."""
    r, g, b = (tile[..., k].astype(np.int16) for k in range(3))
    return (r - b > 60) & (r - g > 30)


def sky_pixels(tile: np.ndarray) -> np.ndarray:
    """(H, W) bool: the sky's and the fog's blues."""
    return tile[..., 2].astype(np.int16) - tile[..., 0].astype(np.int16) > 8


def assert_robot_on_ground(tile: np.ndarray, what: str, ground_from: float = 2 / 3) -> None:
    """The robot's pixels are near the tile's middle and make a body, not a few fringes; the
    tile below ``ground_from`` of its height (the lower third) is ground (no sky)."""
    height, width = tile.shape[:2]
    robot = robot_pixels(tile)
    assert robot.sum() > 0.008 * height * width, f"{what}: {robot.sum()} robot pixels"
    ys, xs = np.nonzero(robot)
    assert abs(ys.mean() / height - 0.55) < 0.15 and abs(xs.mean() / width - 0.5) < 0.15, \
        f"{what}: robot centred at ({xs.mean() / width:.2f}, {ys.mean() / height:.2f}) of the tile"
    lower = sky_pixels(tile[int(ground_from * height):])
    assert lower.mean() < 0.002, f"{what}: {lower.mean():.1%} of the tile below {ground_from:.2f} is sky"


def test_video_of_two_robots_side_by_side(checkpoint, tmp_path, capsys):
    import imageio.v3 as iio

    out = tmp_path / "walk.mp4"
    code = eval_main(["video", str(checkpoint), "--out", str(out), "--robots", "2", "--width", "160",
                      "--height", "120", "--fps", "10", "--command", "0.5,0,0:0.4", "--command", "0,0,1:0.2"])
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert "wrote 7 frames at 10 fps (320 x 120 px)" in printed.out  # 0.6 s at 10 fps, plus the first frame
    frames = np.stack(list(iio.imiter(out)))
    assert frames.shape == (7, 120, 320, 3)
    # the robots move: consecutive frames differ below the caption, and the clip is not one colour
    body = frames[:, 30:, :, :].astype(np.int16)
    assert np.abs(np.diff(body, axis=0)).mean() > 0.05 and body.std() > 5.0
    for f in (0, 6):
        for r in range(2):
            assert_robot_on_ground(frames[f, :, r * 160:(r + 1) * 160], f"frame {f}, robot {r}")


def test_video_of_terrain_test_tracks_one_robot_each(checkpoint, tmp_path, capsys):
    import imageio.v3 as iio

    out = tmp_path / "tracks.gif"
    code = eval_main(["video", str(checkpoint), "--out", str(out), "--track", "stairs_up", "--track",
                      "step:height=0.1", "--width", "160", "--height", "120", "--fps", "10",
                      "--command", "0.5,0,0:0.1"])
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert "wrote 2 frames at 10 fps (320 x 120 px)" in printed.out
    frames = np.stack(list(iio.imiter(out)))[..., :3]
    for r in range(2):  # seen from behind, each in its own track
        assert_robot_on_ground(frames[-1, :, r * 160:(r + 1) * 160], f"track {r}")
    for argv, message in ((["--track", "stairs_up", "--terrain", "rough"], "leave out --terrain rough"),
                          (["--track", "stairs"], "unknown track kind"),
                          (["--track", "flat", "--track", "step", "--robots", "3"], "give a multiple of their number")):
        assert eval_main(["video", str(checkpoint), "--out", str(tmp_path / "x.mp4"), *argv]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, err


def standing_record(poses, ground=None, z: float = 0.42) -> dict:
    """A rollout record of robots in the MJCF's standing pose: ``poses[f][r]`` = (x, y, yaw) of
    robot r in frame f [m, rad], the base ``z`` above the ground."""
    import mujoco

    from slr_warp.paths import GO2_MJCF

    poses = np.asarray(poses, dtype=np.float64)
    frames, robots = poses.shape[:2]
    qpos = np.tile(mujoco.MjModel.from_xml_path(str(GO2_MJCF)).qpos0, (frames, robots, 1))
    for f in range(frames):
        for r, (x, y, yaw) in enumerate(poses[f]):
            qpos[f, r, :3] = (x, y, z if ground is None else z + ground_height(ground.terrain, x, y))
            qpos[f, r, 3:7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    return {"qpos": qpos, "commands": np.zeros((frames, 3)), "measured": np.zeros((frames, robots, 3)),
            "times": np.arange(frames) / 25.0, "falls": np.zeros(robots, np.int64), "ground": ground,
            "tracks": False, "fps": 25.0}


def ground_height(terrain, x: float, y: float) -> float:
    ix = int(round((x - terrain.origin_xy[0]) / terrain.horizontal_scale))
    iy = int(round((y - terrain.origin_xy[1]) / terrain.horizontal_scale))
    return float(terrain.heights[iy, ix])


def test_video_on_rough_terrain_shows_the_robot_on_the_ground():
    """The rough preset's whole grid (~200 m across) in the scene: the clip planes, in metres, keep
    the robot and the ground near it in the picture. (A rollout would build the env on that grid
    first, which takes a CPU longer than the picture: the rollout's own tests cover it.)"""
    from slr_warp.envs.terrain import terrain_from_spec
    from slr_warp.evaluation.video import VideoProtocol, render_frames

    ground = terrain_from_spec("rough", seed=1)
    origins = ground.terrain.cell_origins[5]  # level 5: a rough slope, and stairs up from a pit
    assert ground.terrain.cell_type_names()[5, 3:5].tolist() == ["rough_slope", "stairs_up"]
    poses = [[(origins[3, 0], origins[3, 1], 0.0), (origins[4, 0] + 2.0, origins[4, 1], 0.0)]]
    frames = render_frames(standing_record(poses, ground), VideoProtocol(robots=2, width=160, height=120))
    assert frames.shape == (1, 120, 320, 3)
    for r, what in enumerate(("rough slope", "stairs")):
        assert_robot_on_ground(frames[0, :, r * 160:(r + 1) * 160], what)


def test_the_camera_follows_the_robot_however_far_it_walks():
    from slr_warp.evaluation.video import VideoProtocol, render_frames

    # frames far apart: the camera's target is averaged over 0.4 s, i.e. over these frames alone
    record = standing_record([[(0.0, 0.0, 0.0)], [(40.0, -30.0, 2.0)]])
    record["fps"] = 1.0
    frames = render_frames(record, VideoProtocol(width=160, height=120))
    assert frames.shape == (2, 120, 160, 3)
    for f in range(2):
        assert_robot_on_ground(frames[f], f"frame {f}")


def test_the_camera_target_is_the_base_averaged_over_0_4_s_and_cuts_at_a_reset():
    from slr_warp.evaluation.video_scene import follow_camera

    x = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 5.0, 5.1, 5.2])  # a fall's reset between frames 4 and 5
    base = np.stack([x, np.zeros(8), np.full(8, 0.3)], axis=-1)
    lookat, elevation = follow_camera(base, 10.0, 2.2, -20.0, 135.0, None)  # 10 fps: +-2 frames
    # by hand: frame 2 averages frames 0-4; frame 4 only 2-4 (5 and 6 follow the reset); frame 5 only 5-7
    np.testing.assert_allclose(lookat[[0, 2, 4, 5, 7], 0], [0.1, 0.2, 0.3, 5.1, 5.1])
    np.testing.assert_allclose(lookat[:, 2], 0.3)
    assert elevation.tolist() == [-20.0] * 8  # a plane hides nothing


def camera_position(lookat: np.ndarray, distance: float, elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Where MuJoCo's free camera sits [m]: ``distance`` back from ``lookat`` along its line of sight."""
    e, a = np.radians(elevation_deg), np.radians(azimuth_deg)
    return lookat - distance * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def test_the_camera_rises_over_a_terrain_that_would_hide_the_robot():
    from slr_warp.envs.terrain import HeightfieldTerrain
    from slr_warp.evaluation.terrain_suite import TrackSpec, build_test_terrain
    from slr_warp.evaluation.video import VideoProtocol, render_frames
    from slr_warp.evaluation.video_scene import CAMERA_CLEARANCE_M, lift_camera

    # past the foot of 10 stairs down, beside the top of 10 stairs up (1.6 m): the camera's
    # default place, 2.2 m away to the robot's right and 0.75 m above its base, is inside that top
    test = build_test_terrain([TrackSpec("stairs_up", height=0.16), TrackSpec("stairs_down", height=0.16)])
    ground = HeightfieldTerrain(test.terrain, curriculum=False)
    robot = np.array([5.6, test.tracks[1].y_center])
    base = np.array([*robot, ground_height(test.terrain, *robot) + 0.42])
    protocol = VideoProtocol(width=160, height=120, azimuth_deg=135.0)
    default = camera_position(base, protocol.distance, protocol.elevation_deg, 135.0)
    assert default[2] < ground_height(test.terrain, default[0], default[1])
    elevation = lift_camera(base, protocol.distance, protocol.elevation_deg, 135.0, test.terrain)
    lifted = camera_position(base, protocol.distance, elevation, 135.0)
    assert elevation < protocol.elevation_deg
    for k in np.linspace(0.0, 0.8, 9):  # the camera and its line of sight clear the terrain
        point = lifted + k * (base - lifted)
        assert point[2] >= ground_height(test.terrain, point[0], point[1]) + CAMERA_CLEARANCE_M - 1e-9
    frames = render_frames(standing_record([[(*robot, 0.0)]], ground), protocol)
    robot_px = robot_pixels(frames[0])
    ys, xs = np.nonzero(robot_px)
    assert robot_px.sum() > 0.008 * robot_px.size
    assert abs(xs.mean() / 160 - 0.5) < 0.15 and abs(ys.mean() / 120 - 0.5) < 0.2


def test_the_ground_goes_on_where_the_test_tracks_end():
    from slr_warp.envs.terrain import HeightfieldTerrain
    from slr_warp.evaluation.terrain_suite import TrackSpec, build_test_terrain
    from slr_warp.evaluation.video import VideoProtocol, render_frames

    # the last of three tracks, seen from behind: its outer border, 1 m to the robot's left, is
    # where the heightfield ends; a plane under it carries the ground on to the horizon
    test = build_test_terrain([TrackSpec("stairs_up"), TrackSpec("stairs_down"), TrackSpec("step", height=0.2)])
    record = standing_record([[(2.3, test.tracks[2].y_center, 0.0)]], HeightfieldTerrain(test.terrain))
    record["tracks"] = True
    tile = render_frames(record, VideoProtocol(width=160, height=120))[0]
    assert_robot_on_ground(tile, "end of the tracks", ground_from=0.4)



def test_box_tracks_are_drawn_as_the_boxes_the_robots_collide_with():
    import mujoco

    from slr_warp.evaluation.terrain_suite import TrackSpec, build_test_terrain
    from slr_warp.evaluation.track_ground import TrackGround
    from slr_warp.evaluation.video_scene import build_scene

    # a 20 cm box step beside a 20 cm heightfield step: the box's riser is vertical at the edge, the
    # heightfield's a slope over one 5 cm sample
    test = build_test_terrain([TrackSpec("box_step", height=0.2), TrackSpec("step", height=0.2)])
    model = build_scene(TrackGround(test), np.array([[3.0, 0.0]]), (64, 48))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)

    def ground_height(x, y):  # a ray straight down; the robot stands at the origin, metres away
        hit = np.zeros(1, np.int32)
        return 2.0 - mujoco.mj_ray(model, data, np.array([x, y, 2.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, hit)

    for track, vertical in zip(test.tracks, (True, False)):
        edge = float(track.edges[0])
        before, after = ground_height(edge - 0.01, track.y_center), ground_height(edge + 0.01, track.y_center)
        if vertical:
            assert abs(before) < 1e-6 and abs(after - 0.2) < 1e-6, (before, after)
        else:  # 1 cm either side of the middle of a 20 cm rise over one 5 cm sample
            assert 0.05 < before < 0.1 < after < 0.15, (before, after)
        assert abs(ground_height(edge + 0.5, track.y_center) - 0.2) < 1e-6

def test_the_caption_gives_the_command_and_the_measured_velocity():
    from slr_warp.evaluation.video_scene import caption_lines

    lines = caption_lines(2.4, np.array([0.8, 0.0, -0.5]), np.array([0.764, -0.021, -0.448]))
    assert lines == ["t 2.4 s    vx m/s  vy m/s  yaw rad/s",
                     "command     +0.80   +0.00      -0.50",
                     "measured    +0.76   -0.02      -0.45"]


def test_gif_and_bad_output_name(checkpoint, tmp_path, capsys):
    from PIL import Image

    gif = tmp_path / "walk.gif"
    assert eval_main(["video", str(checkpoint), "--out", str(gif), "--width", "64", "--height", "48",
                      "--fps", "10", "--command", "0.5,0,0:0.3"]) == 0
    image = Image.open(gif)
    assert image.size == (64, 48) and image.n_frames == 4  # 0.3 s at 10 fps, plus the first frame
    capsys.readouterr()
    assert eval_main(["video", str(checkpoint), "--out", str(tmp_path / "walk.avi")]) == 2
    assert "written as .mp4 or .gif" in capsys.readouterr().err
