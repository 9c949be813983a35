"""Write a terrain to USD (Z-up, metres) and read it back into a :class:`Terrain`.

Layout of a file written here:

- ``/Terrain`` (default prim, Xform) carries the grid parameters and the height grid itself as
  ``slr:terrain:*`` attributes, so the exact float32 grid survives a round trip.
- ``/Terrain/Ground`` is the triangle mesh with ``UsdPhysics.CollisionAPI`` and
  ``MeshCollisionAPI`` (approximation ``none``).
- ``/Terrain/Spawns/cell_<level>_<column>`` is one Xform per cell, translated to its spawn point,
  with ``slr:terrain:level``, ``:column``, ``:type`` and ``:difficulty``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, Vt

from .config import TERRAIN_TYPES
from .generator import Terrain
from .mesh import grid_faces, grid_vertices

USD_SUFFIXES = (".usda", ".usdc", ".usd")
FORMAT_VERSION = 1
ROOT_PATH = "/Terrain"
NS = "slr:terrain:"


class TerrainFileError(ValueError):
    """A USD file that is missing, unreadable or not a terrain written by this package."""


def write_terrain_usd(terrain: Terrain, path: str | Path) -> Path:
    """Write ``terrain`` to ``path``; .usda is text, .usdc (and .usd) binary crate."""
    path = Path(path)
    if path.suffix.lower() not in USD_SUFFIXES:
        raise ValueError(f"USD file {path} must end in one of {', '.join(USD_SUFFIXES)}")
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, ROOT_PATH).GetPrim()
    stage.SetDefaultPrim(root)
    _write_grid_attributes(root, terrain)
    _write_mesh(stage, terrain)
    _write_spawns(stage, terrain)
    stage.GetRootLayer().Export(str(path))
    return path


def _write_grid_attributes(root, terrain: Terrain) -> None:
    types = Sdf.ValueTypeNames
    ny, nx = terrain.heights.shape

    def put(name, type_name, value):
        root.CreateAttribute(NS + name, type_name, custom=True).Set(value)

    put("formatVersion", types.Int, FORMAT_VERSION)
    put("horizontalScale", types.Double, float(terrain.horizontal_scale))
    put("origin", types.Double2, Gf.Vec2d(*map(float, terrain.origin_xy)))
    put("cellSize", types.Double2, Gf.Vec2d(*map(float, terrain.cell_size)))
    put("gridShape", types.Int2, Gf.Vec2i(ny, nx))
    put("levelCount", types.Int, terrain.level_count)
    put("columnCount", types.Int, terrain.column_count)
    put("heights", types.FloatArray, Vt.FloatArray.FromNumpy(np.ascontiguousarray(terrain.heights.ravel())))
    put("segmentLabels", types.TokenArray, list(terrain.segment_labels))
    put("segmentBounds", types.Float2Array, Vt.Vec2fArray.FromNumpy(
        np.ascontiguousarray(terrain.segment_bounds.reshape(-1, 2), np.float32)))


def _write_mesh(stage, terrain: Terrain) -> None:
    vertices = grid_vertices(terrain.heights, terrain.origin_xy, terrain.horizontal_scale)
    faces = grid_faces(*terrain.heights.shape)
    mesh = UsdGeom.Mesh.Define(stage, ROOT_PATH + "/Ground")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(vertices))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(faces.shape[0], 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.reshape(-1)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([vertices.min(axis=0), vertices.max(axis=0)])))
    UsdPhysics.CollisionAPI.Apply(mesh.GetPrim())
    UsdPhysics.MeshCollisionAPI.Apply(mesh.GetPrim()).CreateApproximationAttr(UsdPhysics.Tokens.none)


def _write_spawns(stage, terrain: Terrain) -> None:
    types = Sdf.ValueTypeNames
    UsdGeom.Scope.Define(stage, ROOT_PATH + "/Spawns")
    names = terrain.cell_type_names()
    difficulties = terrain.cell_difficulties
    for level in range(terrain.level_count):
        for column in range(terrain.column_count):
            xform = UsdGeom.Xform.Define(stage, f"{ROOT_PATH}/Spawns/cell_{level}_{column}")
            origin = terrain.cell_origins[level, column]
            xform.AddTranslateOp().Set(Gf.Vec3d(*map(float, origin)))
            prim = xform.GetPrim()
            prim.CreateAttribute(NS + "level", types.Int, custom=True).Set(int(terrain.cell_levels[level, column]))
            prim.CreateAttribute(NS + "column", types.Int, custom=True).Set(column)
            prim.CreateAttribute(NS + "type", types.Token, custom=True).Set(str(names[level, column]))
            prim.CreateAttribute(NS + "difficulty", types.Float, custom=True).Set(float(difficulties[level, column]))


def read_terrain_usd(path: str | Path) -> Terrain:
    """Load a file written by :func:`write_terrain_usd`; raises :class:`TerrainFileError`."""
    path = Path(path)
    hint = "write one with `slr-terrain` (python -m slr_warp.terrains.cli) or write_terrain_usd()"
    if not path.is_file():
        raise TerrainFileError(f"terrain file {path} does not exist; {hint}")
    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as error:
        raise TerrainFileError(f"cannot read {path} as USD ({str(error).strip()}); {hint}") from None
    if stage is None:
        raise TerrainFileError(f"cannot read {path} as USD; {hint}")
    root = stage.GetPrimAtPath(ROOT_PATH)
    if not root or not root.HasAttribute(NS + "formatVersion"):
        raise TerrainFileError(f"{path} is not a slr_warp terrain: no {ROOT_PATH} prim with "
                               f"'{NS}formatVersion'; {hint}")

    def get(name):
        attr = root.GetAttribute(NS + name)
        value = attr.Get() if attr else None
        if value is None:
            raise TerrainFileError(f"{path}: attribute '{NS}{name}' on {ROOT_PATH} is missing; {hint}")
        return value

    version = get("formatVersion")
    if version != FORMAT_VERSION:
        raise TerrainFileError(f"{path}: terrain format version {version}, this reader knows {FORMAT_VERSION}; "
                               "regenerate the file with this version of slr_warp")
    ny, nx = get("gridShape")
    heights = np.array(get("heights"), dtype=np.float32)
    if heights.size != ny * nx:
        raise TerrainFileError(f"{path}: {heights.size} heights stored for a {ny} x {nx} grid; {hint}")
    bad = int((~np.isfinite(heights)).sum())
    if bad:
        raise TerrainFileError(f"{path}: {bad} of {heights.size} heights are not finite (NaN or inf); {hint}")
    levels, columns = int(get("levelCount")), int(get("columnCount"))
    origins, cell_levels, cell_types = _read_spawns(stage, path, levels, columns, hint)
    labels = tuple(str(label) for label in get("segmentLabels"))
    bounds = np.array(get("segmentBounds"), dtype=np.float32).reshape(-1, 2)
    origin, cell_size = get("origin"), get("cellSize")
    return Terrain(heights=heights.reshape(ny, nx), horizontal_scale=float(get("horizontalScale")),
                   origin_xy=(float(origin[0]), float(origin[1])),
                   cell_size=(float(cell_size[0]), float(cell_size[1])), cell_origins=origins,
                   cell_levels=cell_levels, cell_types=cell_types, segment_labels=labels, segment_bounds=bounds)


def _read_spawns(stage, path: Path, levels: int, columns: int, hint: str):
    origins = np.zeros((levels, columns, 3), np.float32)
    cell_levels = np.zeros((levels, columns), np.int32)
    cell_types = np.zeros((levels, columns), np.int32)
    for level in range(levels):
        for column in range(columns):
            prim_path = f"{ROOT_PATH}/Spawns/cell_{level}_{column}"
            prim = stage.GetPrimAtPath(prim_path)
            if not prim:
                raise TerrainFileError(f"{path}: spawn prim {prim_path} is missing; {hint}")
            ops = UsdGeom.Xformable(prim).GetOrderedXformOps()
            if len(ops) != 1 or ops[0].GetOpType() != UsdGeom.XformOp.TypeTranslate:
                raise TerrainFileError(f"{path}: spawn prim {prim_path} must have exactly one translate op")
            origins[level, column] = np.array(ops[0].Get(), dtype=np.float64)
            level_attr, type_attr = prim.GetAttribute(NS + "level"), prim.GetAttribute(NS + "type")
            if not level_attr or not type_attr or level_attr.Get() is None or type_attr.Get() is None:
                raise TerrainFileError(f"{path}: spawn prim {prim_path} lacks '{NS}level' or '{NS}type'")
            type_name = str(type_attr.Get())
            if type_name not in TERRAIN_TYPES:
                raise TerrainFileError(f"{path}: spawn prim {prim_path} has unknown terrain type {type_name!r}")
            cell_levels[level, column] = int(level_attr.Get())
            cell_types[level, column] = TERRAIN_TYPES.index(type_name)
    return origins, cell_levels, cell_types
