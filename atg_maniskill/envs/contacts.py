"""Contact forces for the table-top envs: on the GPU, PhysX's pairwise query; on the CPU, one index of
a step's contacts by body pair, built when first asked and dropped after every step."""

from __future__ import annotations

import numpy as np
import torch


class ContactIndex:
    """Mixin of ``TableTopEnv`` (needs ManiSkill's ``scene``, ``gpu_sim_enabled`` and ``device``)."""

    _contact_table: dict | None = None

    def contact_force(self, a, b) -> torch.Tensor:
        """Net contact force on ``a`` from ``b`` (N): (B, 3). On the CPU a step's contacts are indexed
        once by body pair and a pair's force is summed only when asked: tea's particles alone make
        hundreds of contacts a step, and ``evaluate`` asks about a few pairs."""
        if self.gpu_sim_enabled:
            return self.scene.get_pairwise_contact_forces(a, b)
        impulses = [
            sign * np.sum([p.impulse for p in points], axis=0)
            for contact, sign in self._contacts().get((a._bodies[0], b._bodies[0]), ())
            if (points := contact.points)
        ]
        if not impulses:
            return torch.zeros(1, 3, device=self.device)
        return torch.as_tensor(sum(impulses) / self.scene.px.timestep, dtype=torch.float32, device=self.device)[None]

    def may_touch(self, a, b) -> bool:
        """False only when ``a`` and ``b`` are surely apart in every sub-scene (on the CPU: no contact
        between them this step), so that callers can skip the force maths."""
        return self.gpu_sim_enabled or (a._bodies[0], b._bodies[0]) in self._contacts()

    def _contacts(self) -> dict[tuple, list]:
        """CPU: this step's contacts by (body, body) pair, with the sign of the impulse on the first.
        The contacts live in the simulator until its next step, so the index is dropped after every
        step and at every evaluation (which a reset runs after rebuilding the scene)."""
        if self._contact_table is None:
            table: dict[tuple, list] = {}
            for contact in self.scene.px.get_contacts():
                b0, b1 = contact.bodies
                table.setdefault((b0, b1), []).append((contact, 1.0))
                table.setdefault((b1, b0), []).append((contact, -1.0))
            self._contact_table = table
        return self._contact_table

    def _after_simulation_step(self):
        self._contact_table = None

    def evaluate(self) -> dict[str, torch.Tensor]:
        self._contact_table = None
        return self._evaluate()
