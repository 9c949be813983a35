"""Which part of the rollout's policy step cannot be captured as a CUDA graph.

``python -m slr_warp.tools.capture_probe --device cuda --num-envs 1024 --json probe.json``

Capturing the whole policy step can fail with ``cudaErrorStreamCaptureInvalidated``, a message
that names no op. This command captures the step's parts one at a time on the env's (Warp's)
stream, from the least to the most involved: a plain torch op on an env view, the policy's input
assembly, the actor, the critic, Gaussian sampling, ``policy.act`` with gradients off and under
inference mode, the runner's whole policy step, that step once more in the relaxed capture mode
(which allows the CUDA calls the default mode forbids during a capture, so a pass there and a
failure before points at such a call rather than at an op), and once more recorded on torch's
own capture stream instead of the env's (a pass there points at the env's stream). With
``--cuda-stream non_blocking`` the env and torch share a non-blocking stream instead of Warp's
blocking one (``env.cuda_stream``): a pass there and a failure on the default stream points at
work on the legacy default stream during the capture. Each part is
run eagerly three times first (lazy initialisation), then captured and replayed once. The parts
that draw random numbers come after the others: a failed capture can leave torch's CUDA
generator unusable.

Prints one line per part and writes {"device", "torch", "warp", "parts": {name: "ok" | error}}.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

from slr_warp.checks import number_problems, output_file_problems
from slr_warp.envs.config import CUDA_STREAMS, EnvConfig
from slr_warp.runners.config import ALGORITHMS, train_config
from slr_warp.terrains.config import spec_problem

if TYPE_CHECKING:  # torch loads only once the command line is known to be good
    import torch

NEEDS_CUDA = "the capture probe needs a CUDA device (--device cuda): CUDA graphs are not captured on CPU"

Part = tuple[str, Callable[[], object], Callable[[], contextlib.AbstractContextManager], str, bool]
"""(name, function, context it runs in, capture error mode, record on torch's side stream)."""


def probe_parts(runner) -> list[Part]:
    """The policy step's parts, in probing order (``runner``: an :class:`OnPolicyRunner`)."""
    import torch

    env, policy = runner.env, runner.alg.policy
    history = env.history_t if runner.uses_history else None
    n, a = env.num_envs, env.num_actions
    dev = env.obs_t.device

    def inputs():
        return policy._inputs(env.obs_t, history, runner.spec.read_extras(env))

    def normal_sample():
        mean = torch.zeros(n, a, device=dev)
        return torch.distributions.Normal(mean, torch.ones_like(mean), validate_args=False).sample()

    def act():
        return policy.act(env.obs_t, history, runner.spec.read_extras(env))

    no_grad, inference = torch.no_grad, torch.inference_mode
    return [
        ("torch_op_on_env_view", lambda: env.obs_t * 2.0, no_grad, "thread_local", False),
        ("policy_inputs", inputs, no_grad, "thread_local", False),
        ("actor", lambda: policy.actor(inputs()[0]), no_grad, "thread_local", False),
        ("critic", lambda: policy.critic(inputs()[1]), no_grad, "thread_local", False),
        ("randn", lambda: torch.randn(n, a, device=dev), no_grad, "thread_local", False),
        ("normal_sample", normal_sample, no_grad, "thread_local", False),
        ("act_no_grad", act, no_grad, "thread_local", False),
        ("act_inference_mode", act, inference, "thread_local", False),
        ("policy_step", runner.policy_step, inference, "thread_local", False),
        ("policy_step_relaxed", runner.policy_step, inference, "relaxed", False),
        ("policy_step_side_stream", runner.policy_step, inference, "thread_local", True),
    ]


def capture_part(part: Part, device: torch.device, warm_up: int = 3) -> str:
    """Warm ``part`` up eagerly, capture it the way the runner captures its graphs
    (:func:`slr_warp.cuda_graph.capture`) and replay it: "ok" or the error."""
    import torch

    from slr_warp.cuda_graph import capture

    name, fn, context, mode, side_stream = part
    try:
        with context():
            for _ in range(warm_up):
                fn()
            graph, _ = capture(fn, device, name, "runner.capture_policy", mode=mode, side_stream=side_stream)
        graph.replay()
        torch.cuda.synchronize(device)
        return "ok"
    except Exception as exc:  # reported, so that the other parts are still probed
        return f"{type(exc).__name__}: {exc}"[:1000]


def main(argv: list[str] | None = None) -> int:
    from slr_warp.signals import run_command

    return run_command(lambda stop: _main(argv), "capture_probe")


WRITER = "python -m slr_warp.tools.capture_probe"


def _main(argv: list[str] | None) -> int:
    p = argparse.ArgumentParser(prog="python -m slr_warp.tools.capture_probe", description=__doc__, allow_abbrev=False,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cuda")
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--terrain", default="plane")
    p.add_argument("--algo", default="slr", choices=sorted(ALGORITHMS))
    p.add_argument("--cuda-stream", default=EnvConfig.cuda_stream, choices=CUDA_STREAMS,
                   help="the stream Warp and torch share (env.cuda_stream)")
    p.add_argument("--json", default=None, help="write the results here")
    args = p.parse_args(argv)
    problems = number_problems({"--num-envs": (args.num_envs, ">=1")})
    if args.device == "cpu":
        problems.append(NEEDS_CUDA)
    if terrain_problem := spec_problem(args.terrain):
        problems.append(terrain_problem)
    problems += output_file_problems({"--json": args.json})
    if args.json and not problems:
        from slr_warp.outputs import overwrite_problems

        problems += overwrite_problems({args.json: WRITER})
    if problems:
        p.error("; ".join(problems))
    # torch, Warp and the simulator load only once the command line is known to be good
    import torch
    import warp as wp

    from slr_warp.envs.device import DeviceError, resolve_device
    from slr_warp.envs.factory import make_env
    from slr_warp.envs.terrain import TerrainSpecError
    from slr_warp.runners.on_policy_runner import OnPolicyRunner

    try:
        device = resolve_device(args.device)
    except DeviceError as exc:
        p.error(str(exc))
    if not device.startswith("cuda"):
        p.error(NEEDS_CUDA)
    cfg = train_config(args.algo, num_envs=args.num_envs, terrain=args.terrain)
    cfg.env.cuda_stream = args.cuda_stream
    from slr_warp.runners.memory import memory_problem

    if problem := memory_problem(cfg, device):
        p.error(problem)
    try:
        env = make_env(cfg, device)
    except TerrainSpecError as exc:
        p.error(str(exc))
    runner = OnPolicyRunner(env, cfg, log_dir="/tmp/slr_capture_probe")
    torch_device = env.obs_t.device
    out = {"device": torch.cuda.get_device_name(torch_device), "torch": torch.__version__, "warp": wp.__version__,
           "cuda_stream": args.cuda_stream, "parts": {}}
    for part in probe_parts(runner):
        out["parts"][part[0]] = result = capture_part(part, torch_device)
        print(f"{part[0]:24s} {result}", flush=True)
    if args.json:
        from slr_warp.outputs import write_text_atomic

        write_text_atomic(args.json, json.dumps(out, indent=1), WRITER)
    return 0


if __name__ == "__main__":
    sys.exit(main())
