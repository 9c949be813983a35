"""Trunk and foot contact flags of Go2Env: allocates once, launches the kernel of ``kernels/contacts``."""

from __future__ import annotations

import warp as wp

from slr_warp.envs.feature import Feature
from slr_warp.envs.scene import RobotLayout, geom_classes
from slr_warp.kernels import contacts as contact_k
from slr_warp.robots import go2


class ContactFlags(Feature):
    """Which worlds touch something with the trunk or a foot, from the solver's contacts.

    Arrays: ``geom_class`` (ngeom,) int32 (see ``kernels/contacts.py``), ``trunk_contact`` (N,) int32,
    ``foot_contact`` (N, 4) int32 (FL FR RL RR), 1 for touching (distance <= 0), else 0.
    """

    def __init__(self, num_envs: int, solver, layout: RobotLayout, device: str):
        self.solver = solver
        self.device = device
        self.trunk_contact = wp.zeros(num_envs, dtype=wp.int32, device=device)
        self.foot_contact = wp.zeros((num_envs, go2.FOOT_COUNT), dtype=wp.int32, device=device)
        self.geom_class = geom_classes(solver, layout, device)

    def update(self) -> None:
        """Flags of the step just simulated, in one pass over MuJoCo-Warp's contacts."""
        data = self.solver.mjw_data
        self.trunk_contact.zero_()
        self.foot_contact.zero_()
        wp.launch(
            contact_k.contact_flags_kernel,
            dim=data.naconmax,
            inputs=[data.nacon, data.contact.geom, data.contact.worldid, data.contact.dist, self.geom_class],
            outputs=[self.trunk_contact, self.foot_contact],
            device=self.device,
        )

    def forget(self, done: wp.array) -> None:
        """No contact for the worlds in ``done`` ((N,) int32), just reset, until the solver steps them."""
        wp.launch(contact_k.forget_contacts_kernel, dim=self.trunk_contact.shape[0], inputs=[done],
                  outputs=[self.trunk_contact, self.foot_contact], device=self.device)

    def carried_arrays(self) -> dict[str, wp.array]:
        # derived from the solver's contacts, kept so that a restored env reads exactly as it did
        return {"foot_contact": self.foot_contact}
