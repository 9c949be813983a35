"""No host reads of device data inside the rollout or a minibatch step.

On a GPU each such read (``.item()``, ``float(t)``, ``.numpy()``, ``.cpu()``, ``if t:``) waits for
the GPU to finish everything queued. Here every such Tensor / Warp array method records its caller
while the runner collects a rollout and while PPO takes minibatch steps. CPU Adam's own step
counter reads (``torch/optim``, absent from the fused CUDA optimiser) are not ours and are
ignored.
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
