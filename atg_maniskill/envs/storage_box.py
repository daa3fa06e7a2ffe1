"""Storage box organization (paper V-A, long-horizon): put 4, 7 or 10 cluttered objects into a box."""

from __future__ import annotations

import torch

from atg_maniskill.envs.objects import meta
from atg_maniskill.envs.predicates import grasped, positions_in_frame
from atg_maniskill.envs.registration import register_env
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.envs.table_top import TableTopEnv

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
        self.objects = {name: self.build_object(name, name) for name in self.task_spec.objects}
        self.items = [name for name in self.task_spec.objects if name != BOX]

    def _evaluate(self) -> dict[str, torch.Tensor]:
        box, m = self.objects[BOX], meta(BOX)
        items = [self.objects[name] for name in self.items]
        p = torch.stack([item.pose.p for item in items], dim=1)  # (B, N, 3)
        local = positions_in_frame(box.pose, p)
        inside = (
            (local[..., 0].abs() <= m["inner"][0] / 2)
            & (local[..., 1].abs() <= m["inner"][1] / 2)
            & (local[..., 2] <= m["wall_height"])
            & (local[..., 2] >= m["floor"] - 0.01)
        )
        # let go = no longer held between the pads (a finger may still graze it among its neighbours)
        held = torch.stack([grasped(self, item) for item in items], dim=1)
        speed = torch.linalg.norm(torch.stack([item.linear_velocity for item in items], dim=1), dim=-1)
        spin = torch.linalg.norm(torch.stack([item.angular_velocity for item in items], dim=1), dim=-1)
        placed = inside & ~held & (speed < 0.05) & (spin < 0.5)
        info = {}
        for i, name in enumerate(self.items):
            info[f"subtask_{2 * i}_grasp_{name}"] = held[:, i] & (p[:, i, 2] > 0.01)
            info[f"subtask_{2 * i + 1}_place_{name}"] = placed[:, i]
        return dict(success=placed.all(dim=1), **info)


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
