"""CapturedAct on CPU: no capture, no warm-up calls, a fresh eager call every time."""

import torch

from slr_warp.runners.captured_act import CapturedAct


def test_cpu_runs_the_function_eagerly_each_call():
    calls = []

    def fn():
        calls.append(1)
        return (torch.full((2,), float(len(calls))),)

    act = CapturedAct(fn, torch.device("cpu"), enabled=True)
    assert not act.captured and calls == []  # no warm-up calls on CPU
    assert act()[0].tolist() == [1.0, 1.0]
    assert act()[0].tolist() == [2.0, 2.0]  # a fresh call, not a replay of the first output
