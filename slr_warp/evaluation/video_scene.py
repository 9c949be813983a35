"""The scene of ``slr-eval video``: the Go2 in colour, its lights, the ground, the following camera
and the caption, drawn with MuJoCo's offscreen renderer.

Lengths are metres throughout: MuJoCo takes its clip planes, fog and shadow sizes as fractions of
the model's extent, which a terrain makes ~200 m, so they are set from the constants below once
the model is compiled. The ground reaches ``VIEW_M`` beyond the path of the robot a scene is
drawn for, past the fog's end: a terrain's heightfield is cut to it, which keeps a software
renderer's work per frame small, and a plane of that size lies under it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["FOLLOW_S", "GROUND_RGB", "LEG_RGBA", "ROBOT_RGBA", "SKY_RGB", "build_scene", "caption_lines",
           "draw_caption", "follow_camera", "lift_camera", "make_renderer"]

ROBOT_RGBA = (0.95, 0.45, 0.08, 1.0)
"""Trunk, head, hips and thighs: orange, apart from the ground's greys and the sky's blues."""
LEG_RGBA = (0.12, 0.12, 0.14, 1.0)
"""Calves and feet: near black against the light ground."""
GROUND_RGB = ((0.82, 0.79, 0.72), (0.62, 0.6, 0.54))
"""The ground's checker, plane and terrain alike: two warm greys in 0.5 m squares, so that the
squares bend over slopes and break at steps."""
SKY_RGB = ((0.45, 0.62, 0.88), (0.9, 0.93, 0.97))
"""Skybox gradient, zenith to horizon; the fog takes the horizon's colour."""
NEAR_M, FAR_M = 0.03, 30.0
"""Clip planes [m]: nothing is closer to the camera than its distance to the robot (2.2 m) less
the robot's size, nothing beyond the fog's end is visible."""
FOG_START_M, FOG_END_M = 10.0, 25.0
VIEW_M = 28.0
"""How far beyond the robots' paths the ground reaches [m] (past the fog's end)."""
LAMP_OFFSET_M = (-2.0, -1.2, 5.0)
"""Where the shadow-casting spotlight sits relative to the trunk [m]. It follows the robot, so
that its shadow map (SHADOW_PX square over the cone) stays sharp around it, and shines
obliquely, so that stair risers and slopes are shaded apart from the treads. Its light falls off
as cos^LAMP_EXPONENT of the angle off its axis and ends at the cone, with the shadow map: unlike
a directional light's, the map's edge, where MuJoCo's shadow test speckles, never shows."""
LAMP_CUTOFF_DEG, LAMP_EXPONENT, SHADOW_PX = 30.0, 20.0, 2048
SUN_DIR = (0.45, 0.25, -0.86)
"""A directional light without shadows [unit vector], for the shading of everything farther."""
FOLLOW_S = 0.4
"""The camera looks at the base position averaged over this window [s], centred, so that the
gait's bobbing does not shake the picture."""
RESET_JUMP_M = 1.0
"""A base that moves farther between two frames [m] was reset (a fall): the camera cuts to it."""
CAMERA_CLEARANCE_M = 0.3
"""Least height of the camera and its line of sight above a terrain [m]."""


def build_scene(ground, around_xy: np.ndarray | None = None, size_px: tuple[int, int] = (640, 480)):
    """An ``mjModel`` of the Go2 with lights and the ground: a plane (``ground`` None) or the
    heightfield of ``ground`` (a ``HeightfieldTerrain``; a ``TrackGround``'s boxes too), either
    reaching VIEW_M beyond ``around_xy`` (P, 2), the world xy [m] the camera will look at (the
    origin, or the whole terrain, without); its offscreen buffer is ``size_px`` (width, height)."""
    import mujoco

    from slr_warp.paths import GO2_MJCF

    spec = mujoco.MjSpec.from_file(str(GO2_MJCF))
    for geom in spec.geoms:
        geom.rgba = LEG_RGBA if ("calf" in geom.name or "foot" in geom.name) else ROBOT_RGBA
    visual = spec.visual
    visual.headlight.ambient, visual.headlight.diffuse, visual.headlight.specular = [0.3] * 3, [0.45] * 3, [0.05] * 3
    visual.quality.shadowsize = SHADOW_PX
    visual.global_.offwidth, visual.global_.offheight = size_px
    visual.rgba.fog = [*SKY_RGB[1], 1.0]
    lamp = np.asarray(LAMP_OFFSET_M)
    spec.body("base").add_light(mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACK, type=mujoco.mjtLightType.mjLIGHT_SPOT,
                                pos=lamp.tolist(), dir=(-lamp / np.linalg.norm(lamp)).tolist(), castshadow=True,
                                cutoff=LAMP_CUTOFF_DEG, exponent=LAMP_EXPONENT, diffuse=[0.3] * 3, specular=[0.15] * 3)
    world = spec.worldbody
    world.add_light(type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, dir=list(SUN_DIR), pos=[0.0, 0.0, 10.0],
                    castshadow=False, diffuse=[0.25] * 3, specular=[0.0] * 3)
    checker = spec.add_texture(name="ground_checker", type=mujoco.mjtTexture.mjTEXTURE_2D,
                               builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=64, height=64,
                               rgb1=list(GROUND_RGB[0]), rgb2=list(GROUND_RGB[1]))
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     width=256, height=256, rgb1=list(SKY_RGB[0]), rgb2=list(SKY_RGB[1]))
    material = spec.add_material(name="ground_material", texrepeat=[1.0, 1.0], texuniform=True, reflectance=0.0)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = checker.name
    # the ground's geom is white: the MJCF's default grey would tint the texture
    ground_geom = {"material": "ground_material", "rgba": [1.0] * 4, "contype": 0, "conaffinity": 0}
    # MuJoCo draws an "infinite" plane only as a square of the far distance around its origin: the
    # plane is sized to the paths instead; under a terrain, 1 cm below its lowest point drawn, it
    # carries the ground on to the horizon where the terrain ends (the test tracks are an island)
    xy = np.zeros((1, 2)) if around_xy is None or len(around_xy) == 0 else np.asarray(around_xy)
    low, high = xy.min(axis=0), xy.max(axis=0)
    centre = np.round(0.5 * (low + high))  # whole metres: the checker stays on the world's metres
    half = np.ceil(np.maximum(np.abs(high - centre), np.abs(low - centre))) + VIEW_M
    if ground is None:
        world.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[*centre, 0.0], size=[*half, 0.25], **ground_geom)
        return _metric_sizes(spec.compile())
    solid, boxes = _solid_ground(ground)
    heights, origin, scale = _visible_heights(solid, around_xy)
    ny, nx = heights.shape
    low = float(heights.min())
    world.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[*centre, low - 0.01], size=[*half, 0.25], **ground_geom)
    span = max(float(heights.max()) - low, 1e-3)
    half_x, half_y = 0.5 * (nx - 1) * scale, 0.5 * (ny - 1) * scale
    spec.add_hfield(name="terrain", nrow=ny, ncol=nx, size=[half_x, half_y, span, 0.05],
                    userdata=((heights - low) / span).ravel().tolist())
    world.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain",
                   pos=[origin[0] + half_x, origin[1] + half_y, low], **ground_geom)
    for k, (x, y, z, hx, hy, hz) in enumerate(boxes.tolist()):
        world.add_geom(name=f"track_box_{k}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[x, y, z], size=[hx, hy, hz],
                       **ground_geom)
    return _metric_sizes(spec.compile())


def _solid_ground(ground) -> tuple[object, np.ndarray]:
    """The heightfield's ``Terrain`` and the (B, 6) boxes [m] of ``ground``: a ``TrackGround``'s box
    tracks are boxes on a flat heightfield, as the robots collide with them."""
    from slr_warp.evaluation.track_ground import TrackGround

    return ground.solid() if isinstance(ground, TrackGround) else (ground.terrain, np.zeros((0, 6)))


def _visible_heights(terrain, around_xy: np.ndarray | None) -> tuple[np.ndarray, tuple[float, float], float]:
    """(heights (ny, nx) [m], world xy of sample [0, 0] [m], spacing [m]) of the part of
    ``terrain`` within VIEW_M of ``around_xy``'s bounding box (all of it without)."""
    heights = np.asarray(terrain.heights, dtype=np.float64)
    scale, (x0, y0) = float(terrain.horizontal_scale), terrain.origin_xy
    if around_xy is None or len(around_xy) == 0:
        return heights, (float(x0), float(y0)), scale
    ny, nx = heights.shape
    low = np.floor((np.min(around_xy, axis=0) - VIEW_M - (x0, y0)) / scale).astype(int)
    high = np.ceil((np.max(around_xy, axis=0) + VIEW_M - (x0, y0)) / scale).astype(int)
    ix0, iy0 = np.clip(low, 0, [nx - 2, ny - 2])
    ix1, iy1 = np.clip(high, [ix0 + 1, iy0 + 1], [nx - 1, ny - 1])
    return heights[iy0:iy1 + 1, ix0:ix1 + 1], (float(x0 + ix0 * scale), float(y0 + iy0 * scale)), scale


def _metric_sizes(model):
    """Clip planes and fog in metres; the spotlight's shadow map spans its whole cone."""
    extent = float(model.stat.extent)
    model.vis.map.znear, model.vis.map.zfar = NEAR_M / extent, FAR_M / extent
    model.vis.map.fogstart, model.vis.map.fogend = FOG_START_M / extent, FOG_END_M / extent
    model.vis.map.shadowscale = 1.0
    return model


def make_renderer(model, height: int, width: int):
    """``mujoco.Renderer`` with fog, on the OpenGL backend that ``MUJOCO_GL`` names (default ``egl``).

    MuJoCo reads ``MUJOCO_GL`` once, when it is first imported; Newton imports it before any
    video is asked for, so the backend is chosen here for this renderer (MuJoCo's
    ``gl_context.GLContext``, which the renderer instantiates, is set while it is built).
    """
    import os

    import mujoco
    from mujoco.rendering.classic import gl_context

    backend = os.environ.get("MUJOCO_GL", "egl").strip().lower() or "egl"
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    previous = getattr(gl_context, "GLContext", None)
    gl_context.GLContext = GLContext
    try:
        renderer = mujoco.Renderer(model, height, width)
    finally:
        gl_context.GLContext = previous
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_FOG] = True
    return renderer


def follow_camera(base_xyz: np.ndarray, fps: float, distance: float, elevation_deg: float, azimuth_deg: float,
                  terrain) -> tuple[np.ndarray, np.ndarray]:
    """The camera's targets (F, 3) [m] and elevations (F,) [deg] for a robot's base positions
    ``base_xyz`` (F, 3) [m] at ``fps``: the targets are the positions averaged over FOLLOW_S
    (centred; shorter windows at the clip's ends and at a reset, where the base jumps by more
    than RESET_JUMP_M between frames); the elevations, raised where ``terrain`` would hide the
    robot (:func:`lift_camera`), rise before they must and settle after, over the same window, so
    that the camera never jumps but with the robot."""
    half = int(round(0.5 * FOLLOW_S * fps))
    jumps = np.linalg.norm(np.diff(base_xyz[:, :2], axis=0), axis=-1) > RESET_JUMP_M
    piece = np.concatenate([[0], np.cumsum(jumps)])  # frames between resets

    def window(values, reduce):
        out = []
        for f in range(len(values)):
            near = np.arange(max(0, f - half), min(len(values), f + half + 1))
            out.append(reduce(values[near[piece[near] == piece[f]]], axis=0))
        return np.stack(out)

    lookat = window(base_xyz, np.mean)
    raised = np.array([lift_camera(target, distance, elevation_deg, azimuth_deg, terrain) for target in lookat])
    return lookat, window(window(raised, np.min), np.mean)


def lift_camera(lookat: np.ndarray, distance: float, elevation_deg: float, azimuth_deg: float, terrain) -> float:
    """The camera's elevation [deg] (<= ``elevation_deg``, negative = looking down) raised until
    the camera and its line of sight to ``lookat`` stay CAMERA_CLEARANCE_M above ``terrain``
    (a generator ``Terrain``; None: a plane, nothing to raise)."""
    if terrain is None:
        return elevation_deg
    heights = np.asarray(terrain.heights)
    scale, (x0, y0) = float(terrain.horizontal_scale), terrain.origin_xy
    ny, nx = heights.shape
    along = np.linspace(0.0, 0.8, 9)[:, None]  # from the camera (0) towards the target (1)
    azimuth = np.radians(azimuth_deg)
    for elevation in np.arange(elevation_deg, -85.0, -5.0):
        e = np.radians(elevation)
        forward = np.array([np.cos(e) * np.cos(azimuth), np.cos(e) * np.sin(azimuth), np.sin(e)])
        points = (lookat - distance * forward) + along * distance * forward
        ix = np.clip(np.round((points[:, 0] - x0) / scale).astype(int), 0, nx - 1)
        iy = np.clip(np.round((points[:, 1] - y0) / scale).astype(int), 0, ny - 1)
        if np.all(points[:, 2] >= heights[iy, ix] + CAMERA_CLEARANCE_M):
            return float(elevation)
    return -85.0


def caption_lines(time_s: float, command: np.ndarray, measured: np.ndarray) -> list[str]:
    """The caption: time and units, the command (vx, vy, yaw rate) and the measured base velocity
    (base frame, averaged as the record says), in columns of a monospaced font."""
    def row(label, v):
        return f"{label:<9}{v[0]:>+8.2f}{v[1]:>+8.2f}{v[2]:>+11.2f}"

    return [f"{f't {time_s:.1f} s':<9}{'vx m/s':>8}{'vy m/s':>8}{'yaw rad/s':>11}", row("command", command),
            row("measured", measured)]


def _font(size: int):
    """DejaVu Sans Mono, which matplotlib ships, at ``size`` px; PIL's own font without it."""
    from PIL import ImageFont

    try:
        import matplotlib

        return ImageFont.truetype(str(Path(matplotlib.get_data_path()) / "fonts/ttf/DejaVuSansMono.ttf"), size)
    except OSError:
        return ImageFont.load_default()


def draw_caption(image, lines: list[str], origin_x: int, width: int) -> None:
    """Write ``lines`` on a dark box in the top left corner of the tile that starts at
    ``origin_x`` and is ``width`` px wide (a PIL image, in place), in a font sized to the tile."""
    from PIL import ImageDraw

    size = int(np.clip(width / 36, 6, 18))
    font = _font(size)
    draw = ImageDraw.Draw(image, "RGBA")
    step = int(round(size * 1.25))
    right = max(draw.textbbox((0, 0), text, font=font)[2] for text in lines)
    draw.rectangle([origin_x + 3, 3, origin_x + right + 10, step * len(lines) + 8], fill=(0, 0, 0, 150))
    for k, text in enumerate(lines):
        draw.text((origin_x + 7, 5 + k * step), text, fill=(255, 255, 255), font=font)
