"""A lower bound of the memory a command needs, checked before it builds anything.

Counted: the networks (their parameters; in training also the gradients and Adam's two moments),
in training the rollout storage (o_t, o^H and the next step's o^H, actions, the Gaussian's mean
and std, log-probability, value, return, advantage, reward, done, time-out and the method's
extras, float32, for ``num_steps_per_env`` steps of every env) and one minibatch's gathered
histories, and for every world the env's observation history plus about 32 KB of simulation state.
"""

from __future__ import annotations

import os

from slr_warp.runners.config import TrainConfig, env_shapes

__all__ = ["available_bytes", "memory_estimate", "memory_problem"]

WORLD_BYTES = 32 * 1024
"""Simulation state of one world beside its history (Newton model and state, MuJoCo-Warp's
contact and constraint buffers, the env's own arrays), a lower bound."""
GIB = 1024 ** 3


def _parameter_count(cfg: TrainConfig) -> tuple[int, bool, int]:
    """(parameters of the method's networks, whether it reads o^H, floats of its extras per
    sample), from networks built on torch's meta device (nothing is allocated, no random draw)."""
    import torch

    from slr_warp.algorithms.methods.spec import build_method

    with torch.random.fork_rng(devices=[]), torch.device("meta"):
        method = build_method(cfg.algorithm, env_shapes(cfg.env))
    modules = [method.policy, *(e for e in method.extensions.values() if isinstance(e, torch.nn.Module))]
    seen, count = set(), 0
    for module in modules:
        for p in module.parameters():
            if id(p) not in seen:
                seen.add(id(p))
                count += p.numel()
    extras = sum(int(torch.Size(shape).numel()) for shape in method.spec.extra_fields.values())
    return count, method.spec.uses_history, extras


def memory_estimate(cfg: TrainConfig, num_envs: int | None = None, training: bool = True) -> dict[str, int]:
    """Bytes by part (``networks``, ``rollout storage``, ``simulation``) for ``num_envs`` worlds
    (default ``cfg.env.num_envs``) of ``cfg``; ``training`` adds the optimiser and the storage."""
    n = cfg.env.num_envs if num_envs is None else int(num_envs)
    shapes = env_shapes(cfg.env)
    history = shapes.history_length * shapes.obs_dim
    params, uses_history, extras = _parameter_count(cfg)
    parts = {"networks": 4 * params * (4 if training else 1), "rollout storage": 0,
             "simulation": n * (WORLD_BYTES + 4 * history)}
    if training:
        ppo = cfg.algorithm.ppo
        kept = 2 * history if uses_history else 0  # o^H and the next step's o^H
        per_sample = shapes.obs_dim + kept + 3 * shapes.action_dim + 7 + extras
        samples = ppo.num_steps_per_env * n
        parts["rollout storage"] = 4 * samples * per_sample + 4 * (samples // ppo.num_mini_batches) * kept
    return parts


def available_bytes(device: str) -> tuple[int, str]:
    """(bytes free for this process on ``device``, how to name them in a message)."""
    if device.startswith("cuda"):
        import torch

        return torch.cuda.mem_get_info(device)[0], f"the GPU's ({device}) free"
    try:
        with open("/proc/meminfo") as info:
            for line in info:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024, "this machine's available"
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"), "this machine's"


def memory_problem(cfg: TrainConfig, device: str, num_envs: int | None = None, training: bool = True,
                   flag: str = "--num-envs") -> str | None:
    """Why ``num_envs`` worlds of ``cfg`` (default ``cfg.env.num_envs``, set by ``flag``) cannot
    fit ``device``'s memory, or None."""
    parts = memory_estimate(cfg, num_envs, training)
    need = sum(parts.values())
    have, where = available_bytes(device)
    if need <= have:
        return None
    n = cfg.env.num_envs if num_envs is None else num_envs
    history = cfg.env.observations.history_length
    told = ", ".join(f"{name} {size / GIB:.1f}" for name, size in parts.items() if size >= 0.05 * GIB)
    return (f"{n} envs ({flag}) with env.observations.history_length {history} need at least {need / GIB:.1f} GiB "
            f"({told}), more than {where} {have / GIB:.1f} GiB: lower {flag.split()[0]} (or the history length)")
