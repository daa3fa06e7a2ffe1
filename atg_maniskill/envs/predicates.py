"""The physics predicates the tasks' ``evaluate()`` is made of: batched over envs, from simulator state only."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch
from mani_skill.utils.geometry.rotation_conversions import quaternion_apply

if TYPE_CHECKING:
    from atg_maniskill.envs.table_top import TableTopEnv


def upright(actor, max_tilt_deg: float) -> torch.Tensor:
    """The actor's z axis is within ``max_tilt_deg`` of the world's: (B,) bool."""
    z_axis = actor.pose.to_transformation_matrix()[:, :3, 2]
    return z_axis[:, 2] >= np.cos(np.deg2rad(max_tilt_deg))


def positions_in_frame(frame, points: torch.Tensor) -> torch.Tensor:
    """World points (B, N, 3) in the frame of the batched pose ``frame``, all in one product.
    Per-actor ``Pose`` products cost about 0.5 ms each on the CPU, and ``evaluate`` runs every step."""
    inv = frame.inv()
    return inv.p[:, None] + quaternion_apply(inv.q[:, None], points)


def finger_contact(env: TableTopEnv, body, min_force: float = 1e-3) -> torch.Tensor:
    """A finger touches ``body`` (an actor or an articulation's link): (B,) bool."""
    agent = env.agent
    touch = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
    for finger in (agent.finger1_link, agent.finger2_link):
        touch |= torch.linalg.norm(env.contact_force(finger, body), dim=1) > min_force
    return touch


def released(env: TableTopEnv, actor) -> torch.Tensor:
    """Neither finger touches the actor: (B,) bool."""
    return ~finger_contact(env, actor)


def grasped(env: TableTopEnv, actor) -> torch.Tensor:
    """The gripper holds the actor between both pads: (B,) bool."""
    agent = env.agent
    if not all(env.may_touch(finger, actor) for finger in (agent.finger1_link, agent.finger2_link)):
        return torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)  # the common case, cheap
    return agent.is_grasping(actor, contact_force=env.contact_force)
