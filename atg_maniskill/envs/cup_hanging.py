"""Cup hanging (paper V-A): hang a mug by its handle on one of a holder's three hooks."""

from __future__ import annotations

import torch

from atg_maniskill.envs.predicates import grasped, released
from atg_maniskill.envs.registration import register_env
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.envs.table_top import TableTopEnv


@register_env("ATG-CupHanging-v1", max_episode_steps=load_spec("cup_hanging").max_episode_steps)
class CupHangingEnv(TableTopEnv):
    """**Task Description:** pick up the mug by its rim and hang it by the handle on any of the
    holder's three hooks (pegs 10 mm thick; the handle's hole is 22 x 42 mm).

    **Randomizations:** the mug within a 16 x 16 cm region with yaw +-60 deg; the holder within
    8 x 8 cm with yaw +-15 deg (``tasks/cup_hanging.yaml``); friction and mass of the mug when
    ``randomize_dynamics=True``.

    **Success Conditions:** the mug touches the holder and nothing else (not the table, not the
    fingers), hangs at least 5 cm above the table, and is still (< 3 cm/s, < 0.3 rad/s: not swinging).
    """

    TASK = "cup_hanging"

    def _load_objects(self, options: dict):
        self.cup = self.build_object("cup", "cup")
        self.holder = self.build_object("holder", "holder")
        self.objects = {"cup": self.cup, "holder": self.holder}

    def _evaluate(self) -> dict[str, torch.Tensor]:
        holding = grasped(self, self.cup)
        height = self.cup.pose.p[:, 2]

        def force(other):
            return torch.linalg.norm(self.contact_force(self.cup, other), dim=1)

        on_holder = force(self.holder) > 1e-3
        off_table = force(self.table) <= 1e-3
        still = (torch.linalg.norm(self.cup.linear_velocity, dim=1) < 0.03) & (
            torch.linalg.norm(self.cup.angular_velocity, dim=1) < 0.3
        )
        hanging = on_holder & off_table & (height > 0.05) & released(self, self.cup) & still
        return dict(
            success=hanging, subtask_0_grasp=holding & (height > 0.01), subtask_1_hang=hanging, cup_on_holder=on_holder
        )
