"""Run this project's kernels inside MuJoCo-Warp's step, between collision and the constraints.

MuJoCo-Warp calls a model's ``m.callback.contactfilter(m, d)`` at the end of its collision
detection (after the narrowphase, skipped when contacts are disabled) and before it builds the
constraints. :func:`add_collision_hook` chains this project's hooks into that slot of one
MuJoCo-Warp model (one per env), run in ``order`` (lowest first); other models in the same
process (an unlimited env, a sim-to-sim check) are untouched. Hooks launch kernels only, so they
are captured with the env's graph.
"""

from __future__ import annotations

from typing import Callable


class HookChain:
    """The hooks of one model as (order, hook) pairs, called as ``hook(m, d)`` in order."""

    def __init__(self):
        self.hooks: list[tuple[int, Callable]] = []

    def __call__(self, m, d) -> None:
        for _, hook in self.hooks:
            hook(m, d)


def add_collision_hook(mjw_model, hook: Callable, order: int) -> None:
    """Call ``hook(m, d)`` after every collision pass of ``mjw_model`` (``m``; MuJoCo-Warp data ``d``).

    Raises RuntimeError when the model's contact filter callback is already taken by something else.
    """
    chain = mjw_model.callback.contactfilter
    if chain is None:
        chain = HookChain()
        mjw_model.callback.contactfilter = chain
    elif not isinstance(chain, HookChain):
        raise RuntimeError(f"the MuJoCo-Warp model already has a contact filter callback ({chain!r}); "
                           "the env's collision hooks need that slot")
    chain.hooks.append((order, hook))
    chain.hooks.sort(key=lambda item: item[0])
