"""Triangle mesh, mesh files and a PNG preview of a terrain's height grid."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .generator import Terrain

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb")
PREVIEW_SUFFIXES = (".png",)


def grid_vertices(heights: np.ndarray, origin_xy: tuple[float, float], horizontal_scale: float) -> np.ndarray:
    """(ny * nx, 3) float32 vertex positions [m], vertex iy * nx + ix at sample heights[iy, ix]."""
    ny, nx = heights.shape
    xs = origin_xy[0] + horizontal_scale * np.arange(nx, dtype=np.float64)
    ys = origin_xy[1] + horizontal_scale * np.arange(ny, dtype=np.float64)
    vertices = np.empty((ny, nx, 3), np.float32)
    vertices[..., 0] = xs[None, :]
    vertices[..., 1] = ys[:, None]
    vertices[..., 2] = heights
    return vertices.reshape(-1, 3)


def grid_faces(ny: int, nx: int) -> np.ndarray:
    """(2 (ny - 1)(nx - 1), 3) int32 triangles, counter-clockwise seen from +z (normals up)."""
    corner = (np.arange(ny - 1)[:, None] * nx + np.arange(nx - 1)[None, :]).reshape(-1).astype(np.int32)
    faces = np.empty((corner.size, 2, 3), np.int32)
    faces[:, 0] = np.stack([corner, corner + 1, corner + nx + 1], axis=1)
    faces[:, 1] = np.stack([corner, corner + nx + 1, corner + nx], axis=1)
    return faces.reshape(-1, 3)


def terrain_mesh(terrain: Terrain):
    """The height grid as a ``trimesh.Trimesh`` (two triangles per grid square, no merging)."""
    import trimesh

    vertices = grid_vertices(terrain.heights, terrain.origin_xy, terrain.horizontal_scale)
    faces = grid_faces(*terrain.heights.shape)
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False, validate=False)


def export_mesh(terrain: Terrain, path: str | Path) -> Path:
    """Write the terrain mesh to ``path``; the format follows the suffix (.obj, .ply, .stl, .glb)."""
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"mesh file {path} must end in one of {', '.join(MESH_SUFFIXES)}")
    terrain_mesh(terrain).export(str(path))
    return path


def save_preview(terrain: Terrain, path: str | Path, *, title: str | None = None) -> Path:
    """Write a top-down PNG of the height map with the cell grid and spawn points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    if path.suffix.lower() not in PREVIEW_SUFFIXES:
        raise ValueError(f"preview file {path} must end in .png")
    x0, y0, x1, y1 = terrain.extent
    aspect = (y1 - y0) / max(x1 - x0, 1e-9)
    fig, ax = plt.subplots(figsize=(9.0, float(np.clip(7.0 * aspect, 3.0, 16.0)) + 1.0))
    image = ax.imshow(terrain.heights, origin="lower", extent=(x0, x1, y0, y1), cmap="terrain")
    fig.colorbar(image, ax=ax, label="height [m]", fraction=0.04, pad=0.03)
    origins = terrain.cell_origins.reshape(-1, 3)
    ax.scatter(origins[:, 0], origins[:, 1], s=4, c="red", label="spawn")
    ax.set_xlabel("x [m] (level)")
    ax.set_ylabel("y [m] (column)")
    ax.set_title(title or f"terrain: {terrain.level_count} x {terrain.column_count} cells (levels x columns)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
