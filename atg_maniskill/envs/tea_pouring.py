"""Tea pouring (paper V-A, long-horizon): grasp a teapot, pour its tea into a cup, put it on a coaster."""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.utils.structs.pose import Pose

from atg_maniskill.envs.objects import meta
from atg_maniskill.envs.predicates import grasped, positions_in_frame, released, upright
from atg_maniskill.envs.registration import register_env
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.envs.table_top import TableTopEnv

NUM_PARTICLES = 25
"""Rigid spheres standing in for tea; kept low for the CPU simulator (see `make bench`)."""
PARTICLE_RADIUS = 0.005


@register_env("ATG-TeaPouring-v1", max_episode_steps=load_spec("tea_pouring").max_episode_steps)
class TeaPouringEnv(TableTopEnv):
    """**Task Description:** grasp the teapot by its top handle, pour the tea (25 rigid 10 mm
    spheres) into the cup through the spout, and put the teapot back down on the coaster.

    **Randomizations:** teapot, cup and coaster positions within 16 x 16, 10 x 10 and 10 x 10 cm
    regions, yaw +-30 deg for the teapot (cup and coaster are round) (``tasks/tea_pouring.yaml``);
    friction and mass of the teapot
    when ``randomize_dynamics=True``.

    **Success Conditions:** at least 60 % of the particles are inside the cup; the teapot stands
    upright (10 deg) on the coaster, still, and neither finger touches it.
    """

    TASK = "tea_pouring"
    GRIP_STIFFNESS = 1e4
    """The pour's tilting torque needs a 5x firmer grip than the default (a higher 2F-85 force setting)."""

    def _load_agent(self, options: dict):
        super()._load_agent(options)
        for name in self.agent.gripper_joint_names:
            joint = self.agent.robot.joints_map[name]
            joint.set_drive_properties(self.GRIP_STIFFNESS, self.agent.gripper_damping, self.agent.gripper_force_limit)

    def _load_objects(self, options: dict):
        self.teapot = self.build_object("teapot", "teapot")
        self.tea_cup = self.build_object("tea_cup", "tea_cup")
        self.coaster = self.build_object("coaster", "coaster", kind="kinematic")
        self.objects = {"teapot": self.teapot, "tea_cup": self.tea_cup, "coaster": self.coaster}
        material = sapien.physx.PhysxMaterial(0.1, 0.1, 0.0)  # tea flows: low friction
        render = sapien.render.RenderMaterial(base_color=[0.6, 0.35, 0.1, 1])
        self.particles = []
        for i in range(NUM_PARTICLES):
            builder = self.scene.create_actor_builder()
            builder.add_sphere_collision(
                radius=PARTICLE_RADIUS, material=material, density=0.002 / (4 / 3 * np.pi * PARTICLE_RADIUS**3)
            )
            builder.add_sphere_visual(radius=PARTICLE_RADIUS, material=render)
            builder.initial_pose = sapien.Pose(p=[0.0, 0.0, 0.5 + 0.02 * i])
            self.particles.append(builder.build(name=f"particle_{i}"))
        # Particle slots inside the teapot, in its frame: a 5 x 5 grid, 12 mm apart, on the floor.
        g = (np.arange(5) - 2) * 0.012
        grid = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)[:NUM_PARTICLES]
        floor = meta("teapot")["inside"]["z"][0] + PARTICLE_RADIUS + 0.001
        self._particle_slots = torch.tensor(
            np.c_[grid, np.full(len(grid), floor)], dtype=torch.float32, device=self.device
        )

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        super()._initialize_episode(env_idx, options)
        with torch.device(self.device):
            pot = self.teapot.pose[env_idx]  # a partial reset places only the envs in env_idx
            for particle, slot in zip(self.particles, self._particle_slots):
                p = pot * Pose.create_from_pq(p=slot.repeat(len(env_idx), 1))
                particle.set_pose(Pose.create_from_pq(p=p.p))
                particle.set_linear_velocity(torch.zeros((len(env_idx), 3)))
                particle.set_angular_velocity(torch.zeros((len(env_idx), 3)))

    def particles_in_cup(self) -> torch.Tensor:
        """Fraction of the particles inside the cup: (B,)."""
        cup = meta("tea_cup")
        particles = torch.stack([particle.pose.p for particle in self.particles], dim=1)  # (B, N, 3)
        local = positions_in_frame(self.tea_cup.pose, particles)
        radial = torch.linalg.norm(local[..., :2], dim=-1)
        inside = (radial <= cup["radius"] - cup["wall"]) & (local[..., 2] >= 0) & (local[..., 2] <= cup["height"])
        return inside.float().mean(dim=1)

    def stage_progress(self, k: int, info: dict) -> torch.Tensor:
        """The pour: half for bringing the teapot to the cup, half for the fraction poured (of the
        threshold)."""
        progress = super().stage_progress(k, info)
        sub = self.task_spec.subtasks[k]
        if sub.kind != "pour":
            return progress
        return 0.5 * progress + 0.5 * (info["poured_fraction"] / sub.threshold).clamp(max=1.0)

    def _evaluate(self) -> dict[str, torch.Tensor]:
        coaster = meta("coaster")
        poured = self.particles_in_cup()
        local = (self.coaster.pose.inv() * self.teapot.pose).p
        on_coaster = (torch.linalg.norm(local[:, :2], dim=1) <= coaster["radius"] - 0.03) & (
            (local[:, 2] - coaster["height"]).abs() <= 0.01
        )
        still = torch.linalg.norm(self.teapot.linear_velocity, dim=1) < 0.03
        placed = on_coaster & upright(self.teapot, 10.0) & still & released(self, self.teapot)
        enough = poured >= self.task_spec.subtasks[1].threshold
        return dict(
            success=enough & placed,
            subtask_0_grasp=grasped(self, self.teapot) & (self.teapot.pose.p[:, 2] > 0.01),
            subtask_1_pour=enough,
            subtask_2_place=enough & placed,
            poured_fraction=poured,
        )
