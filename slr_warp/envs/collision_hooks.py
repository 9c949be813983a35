"""Run this project's kernels inside MuJoCo-Warp's step, between collision and the constraints.

MuJoCo-Warp has no such hook, so one is made by wrapping its collision function
(``mujoco_warp._src.collision_driver.collision``, which ``forward.fwd_position`` calls through the
module) once per process. The wrapper runs the hooks registered for the MuJoCo-Warp model being
stepped, in ``order`` (lowest first), and only for models registered here (one per env), so other
models in the same process (an unlimited env, a sim-to-sim check) are untouched. Hooks launch
kernels only, so they are captured with the env's graph.
"""

from __future__ import annotations

import weakref
from typing import Callable

from mujoco_warp._src import collision_driver

_hooks: dict[int, list[tuple[int, Callable]]] = {}
_original_collision = None


def _collision_with_hooks(m, d, *args, **kwargs):
    _original_collision(m, d, *args, **kwargs)
    for _, hook in _hooks.get(id(m), ()):
        hook(m, d)


def _install() -> None:
    global _original_collision
    if _original_collision is None:
        _original_collision = collision_driver.collision
        collision_driver.collision = _collision_with_hooks


def add_collision_hook(mjw_model, hook: Callable, order: int) -> None:
    """Call ``hook(m, d)`` after every collision pass of ``mjw_model`` (``m``; MuJoCo-Warp data ``d``).

    The hook must not hold a reference to the model: the entry is dropped when the model is."""
    _install()
    key = id(mjw_model)
    if key not in _hooks:
        _hooks[key] = []
        # the entry leaves with its model, before the model's id can be reused
        weakref.finalize(mjw_model, _hooks.pop, key, None)
    _hooks[key].append((order, hook))
    _hooks[key].sort(key=lambda item: item[0])
