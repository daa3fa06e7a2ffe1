"""Mouse placement (paper V-A): grasp a computer mouse and place it on a mousepad."""

from __future__ import annotations

import torch

from atg_maniskill.envs.objects import meta
from atg_maniskill.envs.predicates import grasped, released, upright
from atg_maniskill.envs.registration import register_env
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.envs.table_top import TableTopEnv


@register_env("ATG-MousePlacement-v1", max_episode_steps=load_spec("mouse_placement").max_episode_steps)
class MousePlacementEnv(TableTopEnv):
    """**Task Description:** pick up the mouse and put it down on the mousepad.

    **Randomizations:** the mouse within a 20 x 20 cm region with yaw over +-180 deg; the mousepad
    within 10 x 8 cm with yaw +-20 deg (``tasks/mouse_placement.yaml``); friction and mass of the
    mouse when ``randomize_dynamics=True``.

    **Success Conditions:** the mouse's centre is over the pad, it rests on the pad's top (within
    1 cm), upright within 15 deg, still (< 2 cm/s), and neither finger touches it.
    """

    TASK = "mouse_placement"

    def _load_objects(self, options: dict):
        self.mouse = self.build_object("mouse", "mouse")
        self.mousepad = self.build_object("mousepad", "mousepad", kind="kinematic")
        self.objects = {"mouse": self.mouse, "mousepad": self.mousepad}

    def _evaluate(self) -> dict[str, torch.Tensor]:
        pad = meta("mousepad")
        holding = grasped(self, self.mouse)
        lifted = self.mouse.pose.p[:, 2] > 0.01
        local = (self.mousepad.pose.inv() * self.mouse.pose).p
        over_pad = (local[:, 0].abs() <= pad["half_size"][0]) & (local[:, 1].abs() <= pad["half_size"][1])
        on_pad = over_pad & ((local[:, 2] - pad["thickness"]).abs() <= 0.01) & upright(self.mouse, 15.0)
        still = torch.linalg.norm(self.mouse.linear_velocity, dim=1) < 0.02
        placed = on_pad & still & released(self, self.mouse)
        return dict(success=placed, subtask_0_grasp=holding & lifted, subtask_1_place=placed, mouse_over_pad=over_pad)
