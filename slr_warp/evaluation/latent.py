"""Latent analysis on the analysis course (the paper's t-SNE figure).

Robots walk the ``analysis_course()`` (start, up-slope, descending stairs, flat, ascending
stairs, end) along +x at ``speed`` with heading 0. Every policy step, before acting, each robot
still on the course records z_t = phi(o^H_t) with its base x [m], the step index and the course
piece under it. A robot stops recording when it falls, leaves the course sideways or passes its
end. The latents are projected to 2-D with t-SNE (scikit-learn) and plotted twice: coloured by
time and by course piece.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from slr_warp.evaluation.loading import EvaluationError, LoadedActor, load_actor, require_latent
from slr_warp.evaluation.plotting import new_figure, save_figure
from slr_warp.evaluation.progress import progress
from slr_warp.evaluation.rollout import duration_steps, evaluation_config, straight_walk_config

__all__ = ["LatentProtocol", "analyse_latent", "plot_latent", "record_course", "segment_index", "tsne_embed"]


@dataclass(frozen=True)
class LatentProtocol:
    """Settings of the latent analysis.

    Attributes:
        num_envs: robots walking the course.
        speed: commanded forward speed [m/s].
        time_limit_s: rollout length [s]; None: course length / speed + 10 s.
        spawn_offset: uniform spawn offset in x and y [m] (trials differ).
        max_points: at most this many latents go into t-SNE (a uniform random subset).
        perplexity: t-SNE perplexity (lowered for small sets: at most (points - 1) / 3).
        seed: env, subset and t-SNE seed.
        image_size: PNG size (width, height) [px].
    """

    num_envs: int = 4
    speed: float = 0.5
    time_limit_s: float | None = None
    spawn_offset: float = 0.2
    max_points: int = 5000
    perplexity: float = 30.0
    seed: int = 1
    image_size: tuple[int, int] = (1400, 600)


def _latent_policy(actor: LoadedActor) -> torch.nn.Module:
    """The actor-critic with an encoder, or EvaluationError."""
    if actor.policy is None:
        raise EvaluationError(f"'{actor.source}' is an exported policy: latent analysis needs a training checkpoint")
    require_latent(actor.policy, actor.method)
    return actor.policy


def segment_index(x: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """(M,) int: index of the course piece (bounds (S, 2) [m], start and end x) under each x
    [m]; before the first piece -> 0, past the last -> S - 1."""
    starts = np.asarray(bounds, dtype=np.float64)[:, 0]
    return np.clip(np.searchsorted(starts, np.asarray(x, dtype=np.float64), side="right") - 1, 0, len(starts) - 1)


def record_course(actor: LoadedActor, protocol: LatentProtocol, device: str = "cpu") -> dict[str, Any]:
    """Walk the analysis course and record the latents.

    Returns ``{"z": (M, Z) float32, "step": (M,) int, "env": (M,) int, "x": (M,) float32 [m],
    "segment": (M,) int, "labels": tuple of piece names, "bounds": (S, 2) [m]}``.
    """
    from slr_warp.envs.go2_env import Go2Env
    from slr_warp.envs.terrain import terrain_from_spec

    policy = _latent_policy(actor)
    terrain = terrain_from_spec("analysis", seed=protocol.seed)
    course = terrain.terrain
    bounds = course.segment_bounds
    end_x = float(bounds[-1, 1])
    limit = protocol.time_limit_s or (end_x - float(course.cell_origins[0, 0, 0])) / protocol.speed + 10.0
    cfg = evaluation_config(actor.env_cfg, protocol.num_envs, seed=protocol.seed, duration_s=limit,
                            xy_offset=protocol.spawn_offset)
    env = Go2Env(straight_walk_config(cfg, protocol.speed), device=device, terrain=terrain)
    import warp as wp

    base_pos = wp.to_torch(env.base_pos)
    half_width = 0.5 * float(course.cell_size[1])
    env.reset()
    active = torch.ones(env.num_envs, dtype=torch.bool, device=env.obs_t.device)
    z_parts, step_parts, env_parts, x_parts = [], [], [], []
    env_ids = torch.arange(env.num_envs, device=active.device)
    total = duration_steps(limit, cfg.policy_dt)
    with torch.inference_mode(), progress("analysis course", total) as advance:
        for step in range(total):
            advance(1)
            active &= (base_pos[:, 0] <= end_x) & (base_pos[:, 1].abs() <= half_width)
            if not bool(active.any()):
                break
            z = policy.encode(env.history_t)
            z_parts.append(z[active].float().cpu())
            x_parts.append(base_pos[active, 0].float().cpu())
            env_parts.append(env_ids[active].cpu())
            step_parts.append(torch.full((int(active.sum()),), step, dtype=torch.int64))
            _, _, done, _ = env.step(actor.act(env.obs_t, env.history_t))
            active &= ~done.bool()
    if not z_parts:
        raise ValueError("no latent was recorded: every robot left the course at once")
    x = torch.cat(x_parts).numpy()
    return {
        "z": torch.cat(z_parts).numpy(), "step": torch.cat(step_parts).numpy(), "env": torch.cat(env_parts).numpy(),
        "x": x, "segment": segment_index(x, bounds), "labels": tuple(course.segment_labels), "bounds": bounds,
        "policy_dt": cfg.policy_dt,
    }


def tsne_embed(z: np.ndarray, perplexity: float = 30.0, seed: int = 1) -> np.ndarray:
    """(M, 2) t-SNE embedding of latents z (M, Z); needs M >= 4.

    Exact gradients up to 300 points (Barnes-Hut is slow on small sets of near-duplicates, such
    as a robot standing still), Barnes-Hut above.
    """
    from sklearn.manifold import TSNE

    count = z.shape[0]
    if count < 4:
        raise ValueError(f"t-SNE needs at least 4 latents, got {count}")
    perplexity = float(min(perplexity, (count - 1) / 3.0))
    method = "exact" if count <= 300 else "barnes_hut"
    tsne = TSNE(n_components=2, perplexity=perplexity, init="pca", learning_rate="auto", random_state=seed,
                method=method)
    return tsne.fit_transform(np.asarray(z, dtype=np.float64)).astype(np.float32)


def plot_latent(embedding: np.ndarray, time_s: np.ndarray, segment: np.ndarray, labels: tuple[str, ...],
                path: str | Path, title: str, size_px: tuple[int, int] = (1400, 600)) -> Path:
    """Two scatter plots of the 2-D embedding (M, 2): coloured by time [s] and by course piece."""
    figure = new_figure(*size_px)
    by_time, by_segment = figure.subplots(1, 2)
    points = by_time.scatter(embedding[:, 0], embedding[:, 1], c=time_s, s=4, cmap="viridis")
    figure.colorbar(points, ax=by_time, label="time [s]")
    by_time.set_title("coloured by time")
    colours = [f"C{k % 10}" for k in range(len(labels))]
    for k, name in enumerate(labels):
        chosen = segment == k
        if chosen.any():
            by_segment.scatter(embedding[chosen, 0], embedding[chosen, 1], s=4, c=colours[k], label=name)
    by_segment.legend(markerscale=3, fontsize="small", loc="best")
    by_segment.set_title("coloured by course piece")
    for axes in (by_time, by_segment):
        axes.set_xticks([])
        axes.set_yticks([])
    figure.suptitle(title)
    return save_figure(figure, path)


def analyse_latent(path: str | Path, protocol: LatentProtocol, out_dir: str | Path, device: str = "cpu",
                   label: str | None = None, name: str = "latent_tsne") -> dict[str, Any]:
    """Record, embed and plot; writes ``<name>.png`` and ``<name>.npz`` (z, step, env, x,
    segment, embedding) into ``out_dir`` and returns a JSON-ready summary."""
    actor = load_actor(path, device)
    _latent_policy(actor)
    record = record_course(actor, protocol, device)
    count = record["z"].shape[0]
    chosen = np.arange(count)
    if count > protocol.max_points:
        rng = np.random.default_rng(protocol.seed)
        chosen = np.sort(rng.choice(count, size=protocol.max_points, replace=False))
    embedding = tsne_embed(record["z"][chosen], protocol.perplexity, protocol.seed)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    label = label or actor.method
    time_s = record["step"][chosen] * record["policy_dt"]
    png = plot_latent(embedding, time_s, record["segment"][chosen], record["labels"], out_dir / f"{name}.png",
                      f"{label}: t-SNE of the latent z on the analysis course ({chosen.size} points)",
                      protocol.image_size)
    npz = out_dir / f"{name}.npz"
    np.savez_compressed(npz, z=record["z"][chosen], step=record["step"][chosen], env=record["env"][chosen],
                        x=record["x"][chosen], segment=record["segment"][chosen], embedding=embedding,
                        labels=np.array(record["labels"]))
    counts = np.bincount(record["segment"], minlength=len(record["labels"]))
    return {
        "label": label, "method": actor.method, "checkpoint": str(path), "protocol": asdict(protocol),
        "recorded_points": int(count), "embedded_points": int(chosen.size), "latent_dim": int(record["z"].shape[1]),
        "points_per_segment": {name: int(c) for name, c in zip(record["labels"], counts)},
        "farthest_x_m": float(record["x"].max()), "course_end_x_m": float(record["bounds"][-1, 1]),
        "png": str(png), "npz": str(npz),
    }
