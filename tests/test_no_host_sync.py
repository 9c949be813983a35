"""No host reads of device data inside the rollout or a minibatch step, and no Warp memory
allocated or freed while the rollout runs.

On a GPU each such read (``.item()``, ``float(t)``, ``.numpy()``, ``.cpu()``, ``if t:``) waits for
the GPU to finish everything queued. Here every such Tensor / Warp array method records its caller
while the runner collects a rollout and while PPO takes minibatch steps. CPU Adam's own step
counter reads (``torch/optim``, absent from the fused CUDA optimiser) are not ours and are
ignored.

On CUDA Warp frees an array's memory on the legacy default stream, which invalidates a torch
CUDA-graph capture running on Warp's (blocking) stream; the rollout, the policy step that
``runner.capture_policy`` captures included, must therefore neither free nor allocate Warp arrays.
"""

import traceback

import pytest
import torch
import warp as wp

from test_runner import make_runner, small_config

READS = ("item", "__float__", "__int__", "__bool__", "__index__", "tolist", "numpy", "cpu")


@pytest.fixture
def host_reads(monkeypatch):
    calls = []

    def recording(name, original):
        def method(self, *args, **kwargs):
            stack = traceback.extract_stack()[:-1]
            if not any("torch/optim" in frame.filename for frame in stack):
                calls.append(f"{name} from {stack[-1].filename}:{stack[-1].lineno}")
            return original(self, *args, **kwargs)
        return method

    for name in READS:
        monkeypatch.setattr(torch.Tensor, name, recording(name, getattr(torch.Tensor, name)))
    monkeypatch.setattr(wp.array, "numpy", recording("wp.array.numpy", wp.array.numpy))
    return calls


@pytest.fixture(scope="module")
def runner(tmp_path_factory):
    runner = make_runner(small_config("slr"), tmp_path_factory.mktemp("run"))
    runner.collect()  # first use: graph capture, lazy set-up
    runner.update()
    return runner


def test_collecting_a_rollout_reads_nothing_back(runner, host_reads):
    runner.collect()
    assert host_reads == []


def test_minibatch_steps_read_nothing_back(runner, host_reads):
    storage, ppo = runner.storage, runner.alg
    mean, std = ppo.advantage_statistics(storage)
    for index in storage.minibatch_indices(ppo.cfg.num_mini_batches, 1):
        ppo.minibatch_step(storage.gather(index), mean, std)
    assert host_reads == []
    storage.clear()


def test_the_recorder_sees_a_host_read(host_reads):
    float(torch.ones(()))  # the KL read that the adaptive learning rate used to make
    assert host_reads and host_reads[0].startswith("__float__")


@pytest.fixture
def warp_memory_calls(monkeypatch, runner):
    calls = []
    allocator = type(wp.get_device(runner.env.device).get_allocator())
    for name in ("allocate", "deallocate"):
        original = getattr(allocator, name)

        def method(self, *args, _name=name, _original=original):
            calls.append(_name)
            return _original(self, *args)
        monkeypatch.setattr(allocator, name, method)
    return calls


def test_a_rollout_allocates_and_frees_no_warp_memory(runner, warp_memory_calls):
    with torch.inference_mode():
        runner.policy_step()
    runner.collect()
    assert warp_memory_calls == []
    wp.zeros(4, device=runner.env.device)  # the counter sees an allocation and its free
    assert warp_memory_calls == ["allocate", "deallocate"]
