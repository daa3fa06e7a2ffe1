"""Storage box organization (paper V-A, long-horizon): put 4, 7 or 10 cluttered objects into a box."""

from __future__ import annotations

import torch
from mani_skill.utils.registration import register_env

from atg_maniskill.envs.objects import meta
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.envs.table_top import TableTopEnv, grasped

BOX = "storage_box"


class StorageBoxEnv(TableTopEnv):
    """**Task Description:** put the 4, 7 or 10 household objects on the table into the open storage box
    (50 x 30 cm inside, 8 cm walls), one grasp-place pair per object in the spec's order.

    **Randomizations:** the objects over a 42 x 34 cm cluttered region with yaw +-90 deg, placed one
    after another so that none overlap but neighbours can stand 1 cm apart; the box within 6 x 4 cm
    with yaw +-5 deg (``tasks/storage_box_t*.yaml``); friction and mass of every object when
    ``randomize_dynamics=True``.

    **Success Conditions:** every object lies inside the box's walls, below their top, is no longer
    held between the pads, and has settled (< 5 cm/s, < 0.5 rad/s).
    """

    def _load_objects(self, options: dict):
        self.objects = {
            name: self.build_object(name, name) for name in self.task_spec.objects
        }
        self.items = [name for name in self.task_spec.objects if name != BOX]

    def _evaluate(self) -> dict[str, torch.Tensor]:
        box, m = self.objects[BOX], meta(BOX)
        info, all_placed = {}, torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        k = 0
        for name in self.items:
            item = self.objects[name]
            local = (box.pose.inv() * item.pose).p
            inside = ((local[:, 0].abs() <= m["inner"][0] / 2) & (local[:, 1].abs() <= m["inner"][1] / 2)
                      & (local[:, 2] <= m["wall_height"]) & (local[:, 2] >= m["floor"] - 0.01))
            held = grasped(self, item)
            # let go = no longer held between the pads (a finger may still graze it among its neighbours)
            settled = (torch.linalg.norm(item.linear_velocity, dim=1) < 0.05) & (
                torch.linalg.norm(item.angular_velocity, dim=1) < 0.5)
            placed = inside & ~held & settled
            info[f"subtask_{k}_grasp_{name}"] = held & (item.pose.p[:, 2] > 0.01)
            info[f"subtask_{k + 1}_place_{name}"] = placed
            all_placed &= placed
            k += 2
        return dict(success=all_placed, **info)


@register_env("ATG-StorageBoxT0-v1", max_episode_steps=load_spec("storage_box_t0").max_episode_steps)
class StorageBoxT0Env(StorageBoxEnv):
    __doc__ = StorageBoxEnv.__doc__.replace("4, 7 or 10", "4")
    TASK = "storage_box_t0"


@register_env("ATG-StorageBoxT1-v1", max_episode_steps=load_spec("storage_box_t1").max_episode_steps)
class StorageBoxT1Env(StorageBoxEnv):
    __doc__ = StorageBoxEnv.__doc__.replace("4, 7 or 10", "7")
    TASK = "storage_box_t1"


@register_env("ATG-StorageBoxT2-v1", max_episode_steps=load_spec("storage_box_t2").max_episode_steps)
class StorageBoxT2Env(StorageBoxEnv):
    __doc__ = StorageBoxEnv.__doc__.replace("4, 7 or 10", "10")
    TASK = "storage_box_t2"
