"""slr-eval video: a playable clip rendered headless with MuJoCo, of the policy's rollout."""

import numpy as np
import pytest

from slr_warp.cli.evaluate import main as eval_main
from test_runner import one_iteration_checkpoint


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return one_iteration_checkpoint(tmp_path_factory.mktemp("run"), "slr")


def test_video_of_two_robots_side_by_side(checkpoint, tmp_path, capsys):
    import imageio.v3 as iio

    out = tmp_path / "walk.mp4"
    code = eval_main(["video", str(checkpoint), "--out", str(out), "--robots", "2", "--width", "160",
                      "--height", "120", "--fps", "25", "--command", "0.5,0,0:0.4", "--command", "0,0,1:0.2"])
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert "wrote 16 frames at 25 fps (320 x 120 px)" in printed.out  # 0.6 s at 25 fps, plus the first frame
    frames = np.stack(list(iio.imiter(out)))
    assert frames.shape == (16, 120, 320, 3)
    # the robots move: consecutive frames differ below the caption, and the clip is not one colour
    body = frames[:, 30:, :, :].astype(np.int16)
    assert np.abs(np.diff(body, axis=0)).mean() > 0.05 and body.std() > 5.0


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
