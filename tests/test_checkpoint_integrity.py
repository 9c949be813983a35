"""A damaged checkpoint is refused everywhere it is read; a kill during a save leaves nothing behind for long."""

import zipfile

import pytest

from slr_warp.cli.evaluate import main as eval_main
from slr_warp.cli.train import main as train_main
from slr_warp.runners import checkpoint as ckpt
from test_runner import one_iteration_checkpoint


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return one_iteration_checkpoint(tmp_path_factory.mktemp("run"), "ppo")


def _flip_inside_a_tensor(source, target):
    """``target``: ``source`` with 100 bytes inverted in the middle of its largest tensor record."""
    with zipfile.ZipFile(source) as archive:
        info = max((i for i in archive.infolist() if "/data/" in i.filename), key=lambda i: i.file_size)
    data = bytearray(source.read_bytes())
    start = info.header_offset + 30 + len(info.filename) + len(info.extra) + info.file_size // 2
    for i in range(start, start + 100):
        data[i] ^= 0xFF
    target.write_bytes(bytes(data))
    return target


def test_flipped_bytes_are_refused_on_read_resume_and_export(checkpoint, tmp_path, capsys):
    bad = _flip_inside_a_tensor(checkpoint, tmp_path / "model_1.pt")
    ckpt.read(checkpoint)  # the intact file reads
    with pytest.raises(ckpt.CheckpointError, match="is damaged: .*data/.* does not match its stored checksum"):
        ckpt.read(bad)
    code = train_main(["--device", "cpu", "--num-envs", "4", "--terrain", "plane", "--algo", "ppo", "--seed", "7",
                       "--set", "algorithm.ppo.num_steps_per_env=8", "--save-interval", "1", "--resume", str(bad)])
    err = capsys.readouterr().err
    assert code == 2 and "is damaged" in err and len(err.strip().splitlines()) == 1
    assert eval_main(["export", str(bad), "--out-dir", str(tmp_path / "exported")]) == 2
    assert "is damaged" in capsys.readouterr().err
    assert not (tmp_path / "exported").exists() or not list((tmp_path / "exported").iterdir())


def test_a_truncated_file_is_refused(checkpoint, tmp_path):
    cut = tmp_path / "model_1.pt"
    cut.write_bytes(checkpoint.read_bytes()[: checkpoint.stat().st_size // 2])
    with pytest.raises(ckpt.CheckpointError):
        ckpt.read(cut)


def test_temporaries_of_a_killed_save_are_removed_when_training_starts(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    stale = run / "model_3.pt.abc123.tmp"  # what replace_atomically leaves when killed mid-write
    stale.write_bytes(b"partial")
    keep = run / "notes.txt"
    keep.write_text("mine")
    one_iteration_checkpoint(run, "ppo")
    assert not stale.exists() and keep.read_text() == "mine"
    assert not list(run.glob("*.tmp"))


def test_checkpoints_get_the_mode_a_plain_file_gets(checkpoint, tmp_path):
    import os
    import stat

    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    mode = stat.S_IMODE(os.stat(plain).st_mode)  # 0o644 under the usual umask 022
    assert stat.S_IMODE(os.stat(checkpoint).st_mode) == mode
    ckpt.write_text_atomic(tmp_path / "config.json", "{}")
    assert stat.S_IMODE(os.stat(tmp_path / "config.json").st_mode) == mode
