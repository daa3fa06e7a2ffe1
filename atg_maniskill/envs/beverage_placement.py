"""Beverage placement (paper V-A): put a can upright into one slot of a carrying rack."""

from __future__ import annotations

import torch
from mani_skill.utils.structs.pose import Pose

from atg_maniskill.envs.objects import meta
from atg_maniskill.envs.predicates import grasped, released, upright
from atg_maniskill.envs.registration import register_env
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.envs.table_top import TableTopEnv


@register_env("ATG-BeveragePlacement-v1", max_episode_steps=load_spec("beverage_placement").max_episode_steps)
class BeveragePlacementEnv(TableTopEnv):
    """**Task Description:** pick up the beverage can and stand it in any slot of the carrying rack;
    the slots leave 3 mm of clearance around the can.

    **Randomizations:** the can within a 20 x 20 cm region (yaw +-180 deg); the rack within
    10 x 8 cm with yaw +-20 deg (``tasks/beverage_placement.yaml``); friction and mass of the can
    when ``randomize_dynamics=True``.

    **Success Conditions:** the can stands inside a slot (its axis within the slot's free play), on
    the rack's floor (within 1 cm), upright within 10 deg, still, and neither finger touches it.
    """

    TASK = "beverage_placement"

    def _load_objects(self, options: dict):
        self.can = self.build_object("can", "can")
        self.rack = self.build_object("rack", "rack")
        self.objects = {"can": self.can, "rack": self.rack}
        rack = meta("rack")
        self._slots = torch.tensor(rack["slots"], dtype=torch.float32, device=self.device)

    def stage_goal(self, k: int) -> torch.Tensor:
        """The place goes to the rack's slot nearest the can, on the rack's floor."""
        rack = meta("rack")
        slots = torch.cat([self._slots, torch.full((len(self._slots), 1), rack["base_height"], device=self.device)], 1)
        local = (self.rack.pose.inv() * self.can.pose).p
        nearest = slots[torch.linalg.norm(local[:, None] - slots[None], dim=2).argmin(dim=1)]
        return (self.rack.pose * Pose.create_from_pq(p=nearest)).p

    def _evaluate(self) -> dict[str, torch.Tensor]:
        rack, can = meta("rack"), meta("can")
        holding = grasped(self, self.can)
        lifted = self.can.pose.p[:, 2] > 0.01
        local = (self.rack.pose.inv() * self.can.pose).p  # (B, 3) can origin in the rack frame
        play = rack["slot_inner"] / 2 - can["radius"] + 0.002
        offset = (local[:, None, :2] - self._slots[None]).abs()  # (B, slots, 2)
        in_slot = (offset <= play).all(dim=2).any(dim=1)
        on_floor = (local[:, 2] - rack["base_height"]).abs() <= 0.01
        still = torch.linalg.norm(self.can.linear_velocity, dim=1) < 0.02
        placed = in_slot & on_floor & upright(self.can, 10.0) & still & released(self, self.can)
        return dict(success=placed, subtask_0_grasp=holding & lifted, subtask_1_place=placed, can_in_slot=in_slot)
