"""Privileged observations e_t of Go2Env (for the baselines and critics that may read them):
allocates once, launches the kernel of ``kernels/privileged`` and the height scan."""

from __future__ import annotations

import torch
import warp as wp

from slr_warp.envs.feature import Feature
from slr_warp.envs.randomization import DomainRandomizer
from slr_warp.envs.scene import RobotLayout
from slr_warp.envs.terrain import HeightGrid, HeightScan
from slr_warp.kernels import privileged as priv_k
from slr_warp.robots import go2

PRIVILEGED_DIM = priv_k.PRIVILEGED_DIM


class PrivilegedObservations(Feature):
    """e_t (layout: ``kernels/privileged.py``) and, with ``height_scan``, the terrain around each base.

    Arrays (N envs): ``privileged`` (N, 10) float32 (``privileged_t``: torch view), ``foot_height``
    (N, 4) float32 [m, sole above the terrain]; ``height_scan`` (a :class:`HeightScan`, or None)
    and its torch view ``height_scan_t`` (N, points). Friction and restitution come from
    ``randomizer``; the foot contacts (N, 4) are passed in (``ContactFlags.foot_contact``).
    """

    def __init__(self, num_envs: int, height_grid: HeightGrid, randomizer: DomainRandomizer, layout: RobotLayout,
                 height_scan: bool, device: str):
        self.num_envs = num_envs
        self.height_grid = height_grid
        self.randomizer = randomizer
        self.device = device
        self.foot_height = wp.zeros((num_envs, go2.FOOT_COUNT), dtype=float, device=device)
        self.privileged = wp.zeros((num_envs, PRIVILEGED_DIM), dtype=float, device=device)
        self.height_scan = None
        if height_scan:
            self.height_scan = HeightScan(height_grid, num_envs, body_offset=layout.base_body,
                                          body_stride=layout.body_stride)
        self.privileged_t: torch.Tensor = wp.to_torch(self.privileged)
        self.height_scan_t = wp.to_torch(self.height_scan.heights) if self.height_scan is not None else None

    def update(self, foot_pos_w: wp.array, foot_contact: wp.array, done: wp.array, body_q: wp.array,
               only_reset: bool = False) -> None:
        """e_t from the feet (world positions [m], contacts) and the randomised materials, then the
        height scan around the bases in ``body_q``. With ``only_reset`` e_t of just the worlds in
        ``done`` is refreshed (after their reset)."""
        r = self.randomizer
        wp.launch(
            priv_k.privileged_kernel,
            dim=self.num_envs,
            inputs=[
                *self.height_grid.kernel_args(), foot_pos_w, go2.FOOT_RADIUS, foot_contact,
                r.friction, go2.FOOT_FRICTION, r.restitution, done, int(only_reset),
            ],
            outputs=[self.foot_height, self.privileged],
            device=self.device,
        )
        if self.height_scan is not None:
            self.height_scan.update(body_q)

    def carried_arrays(self) -> dict[str, wp.array]:
        # derived from the state, kept so that a restored env reads exactly as it did
        arrays = {"foot_height": self.foot_height, "privileged": self.privileged}
        if self.height_scan is not None:
            arrays["height_scan"] = self.height_scan.heights
        return arrays
