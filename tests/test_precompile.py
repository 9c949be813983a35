"""Ahead-of-time compilation for a GPU on a machine without one: which modules, which files."""

import re

import pytest
import warp as wp

from slr_warp.tools import precompile
from slr_warp.kernels import pd_control

EM_CUDA = 190  # ELF machine number of NVIDIA CUDA binaries

pytestmark = pytest.mark.skipif(not precompile.supported_archs(), reason="this Warp build has no NVRTC")


@wp.kernel(module="unique")
def launched_kernel(a: wp.array[float]):
    a[wp.tid()] = 1.0


@wp.kernel(module="unique")
def never_launched_kernel(a: wp.array[float]):
    a[wp.tid()] = 2.0


def test_only_modules_that_ran_are_listed():
    wp.launch(launched_kernel, dim=2, inputs=[wp.zeros(2, dtype=float, device="cpu")], device="cpu")
    names = {m.name for m in precompile.loaded_modules()}
    assert launched_kernel.module.name in names
    assert never_launched_kernel.module.name not in names


def test_writes_an_sm90_cubin_and_ptx_holding_every_kernel_of_the_module(tmp_path):
    wp.load_module(pd_control, device="cpu")
    paths = precompile.precompile(90, ["slr_warp.kernels.pd_control"], "both", cache_dir=tmp_path)
    cubins = [p for p in paths if p.name.endswith(".sm90.cubin")]
    ptxs = [p for p in paths if p.name.endswith(".sm90.ptx")]
    assert len(cubins) == 1 and len(ptxs) == 1
    head = cubins[0].read_bytes()[:20]
    assert head[:4] == b"\x7fELF" and int.from_bytes(head[18:20], "little") == EM_CUDA
    ptx = ptxs[0].read_text()
    assert re.search(r"^\.target sm_90\b", ptx, re.M)
    entries = set(re.findall(r"\.entry (\w+)_[0-9a-f]{8}_cuda_kernel_forward\(", ptx))
    assert entries == {"actions_to_targets_kernel", "pd_torque_kernel", "randomize_actuation_kernel",
                       "shift_actions_kernel"}
    # laid out as Warp's kernel cache: <module id>/<module id>.{meta,sm90.cubin}
    assert cubins[0].parent.parent == tmp_path
    assert cubins[0].with_name(cubins[0].parent.name + ".meta").exists()


def test_no_matching_module_is_an_error():
    with pytest.raises(RuntimeError, match="no loaded Warp module matches no_such_module"):
        precompile.precompile(90, ["no_such_module"])


def test_cli_rejects_bad_values_as_usage_errors(capsys):
    for argv, message in ((["--arch", "91"], r"--arch 91: this Warp build compiles for .*90"),
                          (["--arch", "90", "--num-envs", "0"], "--num-envs must be >= 1"),
                          (["--arch", "90", "--terrain", "moon"], "unknown terrain 'moon'"),
                          (["--arch", "90", "--algo", "dreamer"], "invalid choice: 'dreamer'"),
                          (["--arch", "90", "--only", "nomatch"], "--only nomatch: no package 'nomatch' is installed"),
                          (["--arch", "90", "--cache-dir", __file__], "is a file, not a folder")):
        with pytest.raises(SystemExit) as exit_info:
            precompile.main(argv)
        assert exit_info.value.code == 2
        assert re.search(message, capsys.readouterr().err)


def test_cli_warms_up_a_trainer_and_compiles(tmp_path, capsys):
    assert precompile.main(["--arch", "90", "--terrain", "plane", "--num-envs", "2", "--format", "cubin",
                            "--only", "slr_warp.kernels.pd_control", "--cache-dir", str(tmp_path)]) == 0
    assert len(list(tmp_path.glob("*/*.sm90.cubin"))) == 1
    assert not list(tmp_path.glob("*/*.ptx"))
    assert "precompiled 1 Warp modules for sm_90" in capsys.readouterr().out
