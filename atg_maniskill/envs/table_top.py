"""The shared table-top scene: a bench table with the UR10 bolted to its back edge, a global camera,
and spec-driven object layout and dynamics randomization."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils.structs.articulation import Articulation
from mani_skill.utils.structs.pose import Pose
from mani_skill.utils.structs.types import SimConfig

from atg_maniskill.agents.ur10_robotiq import UR10Robotiq
from atg_maniskill.envs.cameras import check_camera, global_camera, render_camera
from atg_maniskill.envs.contacts import ContactIndex
from atg_maniskill.envs.dynamics import RandomizedDynamics
from atg_maniskill.envs.limits import CONTROL_FREQ, SIM_FREQ, TABLE_SIZE, check_reset_options
from atg_maniskill.envs.mesh_assets import add_mesh_body, load_mesh_asset
from atg_maniskill.envs.objects import build_actor
from atg_maniskill.envs.registration import EMPTY_TABLE, register_env
from atg_maniskill.envs.spec import ObjectSpec, TaskSpec, load_spec, load_spec_file

TABLE_HEIGHT = 0.75
ROBOT_MOUNT = sapien.Pose(p=[-0.75, 0.0, 0.0])
"""Robot base on the table top, 15 cm from its back edge, facing +x. Task objects sit around the world
origin (x in [-0.35, 0.15]), i.e. 0.4-0.9 m in front of the base: inside the UR10's 1.3 m reach, in
the part of the workspace where the tool can point down without nearing the elbow or wrist
singularities (the re-targeted expert tests exercise the whole randomization range)."""

LAYOUTS = ("default", "wide")
"""Named ranges of the objects' initial poses (``layout``)."""
MAX_LAYOUT_TRIES = 200
"""Redraws of one object, in the envs where it overlaps an object already placed."""
MAX_LAYOUT_RESTARTS = 20
"""Fresh layouts for the envs where the objects placed first left an object no room (about 1 in
1000 storage box T2 layouts)."""
REWARD_DISTANCE_SCALE = 5.0
"""1/m in the reward's tanh distance terms (ManiSkill's PickCube uses 5): half credit at 11 cm."""
STAGE_SHAPING_MAX = 0.9
"""The most a stage's shaped progress adds, so that finishing the stage is always worth more."""


def yaw_quat(yaw_rad: torch.Tensor) -> torch.Tensor:
    """wxyz quaternions of rotations about z: (B,) -> (B, 4)."""
    half = yaw_rad / 2
    zeros = torch.zeros_like(half)
    return torch.stack([torch.cos(half), zeros, zeros, torch.sin(half)], dim=-1)


class TableTopEnv(ContactIndex, RandomizedDynamics, BaseEnv):
    """Base of every task: the table, the mounted ``ur10_robotiq``, the cameras, and the objects of
    ``tasks/<TASK>.yaml`` placed and (optionally) given random dynamics at every reset.

    Subclasses set ``TASK``, build ``self.objects`` (spec object name -> actor or articulation) in
    ``_load_objects`` and implement ``evaluate``. Reset options: ``object_poses`` maps object names
    to ``[x, y, yaw_deg]`` (overrides sampling); ``dynamics`` maps object names to
    ``{"friction": f, "mass_scale": s}`` (overrides sampling).
    """

    SUPPORTED_ROBOTS = ["ur10_robotiq"]
    SUPPORTED_REWARD_MODES = ["normalized_dense", "dense", "sparse", "none"]
    TASK: ClassVar[str | None] = None
    agent: UR10Robotiq

    def __init__(
        self,
        *args,
        robot_uids: str = "ur10_robotiq",
        robot_init_qpos_noise: float = 0.0,
        randomize_dynamics: bool = False,
        task_spec: str | None = None,
        object_poses_in_obs: bool = False,
        camera: str = "maniskill",
        layout: str = "default",
        **kwargs,
    ):
        """``task_spec``: path of a spec file to use instead of ``tasks/<TASK>.yaml`` (same objects,
        e.g. with a scanned mesh swapped in). ``object_poses_in_obs``: put the objects' poses in the
        observation's ``extra`` in every obs mode (the paper feeds estimated poses to its policy);
        by default, as in ManiSkill's tasks, only in the state modes. ``camera``: the global camera,
        ``maniskill`` (128 x 128) or ``paper`` (the D435i's 640 x 480; ``CAMERAS``). Without CUDA the
        renderer defaults to the CPU one (ManiSkill would ask for sapien_cuda and warn on falling back).
        ``layout``: the objects' randomization ranges, ``default`` or ``wide`` (each object's
        ``wide_xy_half_range``, out towards the workspace's edges; issue 35)."""
        if layout not in LAYOUTS:
            raise ValueError(f"unknown layout {layout!r}; use one of {', '.join(LAYOUTS)}")
        self.layout = layout
        self.camera = check_camera(camera)
        self.robot_init_qpos_noise = robot_init_qpos_noise
        self.object_poses_in_obs = object_poses_in_obs
        if "render_backend" not in kwargs and not torch.cuda.is_available():
            kwargs["render_backend"] = "cpu"
        self.randomize_dynamics = randomize_dynamics
        self.task_spec: TaskSpec | None = (
            load_spec_file(Path(task_spec)) if task_spec else load_spec(self.TASK) if self.TASK else None
        )
        self.objects: dict[str, Any] = {}
        self.dynamics: dict[str, dict[str, float]] = {}
        self._nominal_mass: dict[str, tuple[float, np.ndarray]] = {}
        self._contact_table: dict | None = None
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    def reset(self, seed=None, options=None):
        """ManiSkill's reset, once the options are checked (``limits.check_reset_options``): a pose
        off the table, a negative friction or a typo in a key is an error here, before any step."""
        if self.task_spec is not None:
            movable = list(self._movable_objects()) if self.objects else list(self.task_spec.objects)
            check_reset_options(options, self.task_spec.objects, movable)
        return super().reset(seed=seed, options=options)

    def _movable_objects(self):
        """Names of the dynamic rigid objects, the ones whose friction and mass a reset may set, in
        the spec's order (the order of the dynamics draws)."""
        for name in self.task_spec.objects:
            obj = self.objects[name]
            if not isinstance(obj, Articulation) and obj.px_body_type == "dynamic":
                yield name

    @property
    def _default_sim_config(self) -> SimConfig:
        return SimConfig(sim_freq=SIM_FREQ, control_freq=CONTROL_FREQ)

    @property
    def _default_sensor_configs(self) -> list[CameraConfig]:
        return [global_camera(self.camera)]

    @property
    def _default_human_render_camera_configs(self) -> CameraConfig:
        return render_camera()

    def _load_agent(self, options: dict):
        super()._load_agent(options, ROBOT_MOUNT)

    def _load_scene(self, options: dict):
        builder = self.scene.create_actor_builder()
        half = np.array(TABLE_SIZE) / 2
        top = sapien.Pose(p=[0.0, 0.0, -half[2]])
        builder.add_box_collision(top, half)
        builder.add_box_visual(top, half, material=sapien.render.RenderMaterial(base_color=[0.72, 0.6, 0.45, 1]))
        for sx in (-1, 1):
            for sy in (-1, 1):
                leg = sapien.Pose(p=[sx * (half[0] - 0.05), sy * (half[1] - 0.05), -TABLE_HEIGHT / 2])
                builder.add_box_visual(leg, [0.03, 0.03, TABLE_HEIGHT / 2 - half[2]])
        builder.initial_pose = sapien.Pose()
        self.table = builder.build_kinematic(name="table")
        ground = self.scene.create_actor_builder()
        plane = sapien.Pose(p=[0, 0, -TABLE_HEIGHT], q=[0.7071068, 0, -0.7071068, 0])
        ground.add_plane_collision(plane)
        ground.add_plane_visual(
            plane, [10, 10, 10], material=sapien.render.RenderMaterial(base_color=[0.35, 0.35, 0.38, 1])
        )
        ground.initial_pose = sapien.Pose()
        self.ground = ground.build_static(name="ground")
        self._load_objects(options)
        if self.task_spec is not None and set(self.objects) != set(self.task_spec.objects):
            raise RuntimeError(
                f"{type(self).__name__} built {sorted(self.objects)}, spec has {sorted(self.task_spec.objects)}"
            )
        if self.randomize_dynamics and self.scene.gpu_sim_enabled:
            self._draw_dynamics_per_env()

    def _load_objects(self, options: dict) -> None:
        """Build the task's actors and articulations into ``self.objects`` (none on the empty table)."""

    def build_object(self, name: str, asset: str, kind: str = "dynamic"):
        """The actor for spec object ``name``: the built-in ``asset``, or the spec's mesh file."""
        o = self.task_spec.objects[name]
        if o.mesh is None:
            return build_actor(self.scene, asset, name, self.nominal_pose(name), kind)
        mesh = load_mesh_asset(o.mesh, self.task_spec.path.parent, f"{self.task_spec.path}: objects.{name}")
        builder = self.scene.create_actor_builder()
        add_mesh_body(builder, mesh)
        builder.initial_pose = self.nominal_pose(name)
        return getattr(builder, {"dynamic": "build", "kinematic": "build_kinematic"}[kind])(name=name)

    def nominal_pose(self, name: str) -> sapien.Pose:
        """The spec's nominal pose of object ``name`` (used as the build-time pose)."""
        o = self.task_spec.objects[name]
        half = np.deg2rad(o.yaw) / 2
        return sapien.Pose(p=[o.xy[0], o.xy[1], 0.0], q=[np.cos(half), 0, 0, np.sin(half)])

    @property
    def task_objects(self) -> dict[str, Any]:
        """Name -> actor or articulation whose pose is part of the observation."""
        return self.objects

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            b = len(env_idx)
            qpos = torch.tensor(self.agent.keyframes["rest"].qpos, dtype=torch.float32).repeat(b, 1)
            if self.robot_init_qpos_noise > 0:
                qpos[:, :6] += torch.randn((b, 6)) * self.robot_init_qpos_noise
            self.agent.reset(qpos)
            self.agent.robot.set_pose(Pose.create_from_pq(p=ROBOT_MOUNT.p, q=ROBOT_MOUNT.q))
            if self.task_spec is not None:
                self._place_objects(env_idx, options.get("object_poses") or {})
                self._set_dynamics(env_idx, options.get("dynamics"))
            if not hasattr(self, "_stages_reached") or len(self._stages_reached) != self.num_envs:
                self._stages_reached = torch.zeros(self.num_envs, dtype=torch.long)
            self._stages_reached[env_idx] = 0

    def _sample_layout(self, b: int, fixed: dict[str, list[float]]) -> dict[str, torch.Tensor]:
        """(x, y, yaw_rad) per object, (b, 3) each, uniform in the spec's ranges, no two footprints
        overlapping."""
        specs = self.task_spec.objects
        for name in fixed:
            if name not in specs:
                raise ValueError(f"object_poses names unknown object {name!r}; objects: {sorted(specs)}")

        def draw(o: ObjectSpec, n: int) -> torch.Tensor:
            if o.name in fixed:
                x, y, yaw = fixed[o.name]
                return torch.tensor([[x, y, np.deg2rad(yaw)]], dtype=torch.float32).repeat(n, 1)
            half = o.wide_xy_half_range if self.layout == "wide" and o.wide_xy_half_range else o.xy_half_range
            lo = torch.tensor([o.xy[0] - half[0], o.xy[1] - half[1], np.deg2rad(o.yaw + o.yaw_range[0])])
            hi = torch.tensor([o.xy[0] + half[0], o.xy[1] + half[1], np.deg2rad(o.yaw + o.yaw_range[1])])
            return lo + (hi - lo) * torch.rand((n, 3))

        # Objects are placed one after another; each is redrawn (in the envs where it clashes with
        # an object already placed) until it fits, so dense clutter stays cheap to sample. Where the
        # objects placed first leave a later one no room at all, that env's whole layout is redrawn.
        def draw_layout(n: int) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
            """A layout for n envs, and which of them found room for every object."""
            layout: dict[str, torch.Tensor] = {}
            boxed_in = torch.zeros(n, dtype=torch.bool)
            for name, o in specs.items():
                xyyaw = draw(o, n)
                for _ in range(MAX_LAYOUT_TRIES):
                    clash = torch.zeros(n, dtype=torch.bool)
                    for other, placed in layout.items():
                        gap = torch.linalg.norm(xyyaw[:, :2] - placed[:, :2], dim=1)
                        clash |= gap < o.footprint + specs[other].footprint
                    clash &= ~boxed_in
                    if not clash.any():
                        break
                    if name in fixed:
                        raise ValueError(f"object_poses puts {name!r} on top of another object")
                    xyyaw[clash] = draw(o, int(clash.sum()))
                else:
                    boxed_in |= clash
                layout[name] = xyyaw
            return layout, ~boxed_in

        layout, placed = draw_layout(b)
        for _ in range(MAX_LAYOUT_RESTARTS):
            if placed.all():
                break
            redo = (~placed).nonzero().squeeze(1)
            fresh, placed[redo] = draw_layout(len(redo))
            for name in layout:
                layout[name][redo] = fresh[name]
        if not placed.all():
            raise RuntimeError(
                f"{self.task_spec.name}: no room for every object after {MAX_LAYOUT_RESTARTS} "
                "fresh layouts; widen the randomization ranges or shrink footprints"
            )
        return layout

    def _place_objects(self, env_idx: torch.Tensor, fixed: dict[str, list[float]]) -> None:
        layout = self._sample_layout(len(env_idx), fixed)
        for name, xyyaw in layout.items():
            p = torch.cat([xyyaw[:, :2], torch.zeros((len(env_idx), 1))], dim=1)
            pose = Pose.create_from_pq(p=p, q=yaw_quat(xyyaw[:, 2]))
            obj = self.objects[name]
            if isinstance(obj, Articulation):
                obj.set_root_pose(pose)
                obj.set_qpos(torch.zeros((len(env_idx), obj.max_dof)))
                obj.set_qvel(torch.zeros((len(env_idx), obj.max_dof)))
            else:
                obj.set_pose(pose)
                if obj.px_body_type == "dynamic":
                    obj.set_linear_velocity(torch.zeros((len(env_idx), 3)))
                    obj.set_angular_velocity(torch.zeros((len(env_idx), 3)))

    def _get_obs_extra(self, info: dict):
        obs = dict(tcp_pose=self.agent.tcp_pose.raw_pose, gripper_opening=self.agent.gripper_opening[:, None])
        if self.object_poses_in_obs or self.obs_mode_struct.use_state:
            for name, obj in self.task_objects.items():
                obs[f"{name}_pose"] = obj.pose.raw_pose
        return obs

    def _evaluate(self) -> dict[str, torch.Tensor]:
        """``success`` and one ``subtask_<k>_<name>`` flag per subtask, from physics state only."""
        return dict(success=torch.zeros(self.num_envs, dtype=torch.bool, device=self.device))

    def subtask_flags(self, info: dict) -> torch.Tensor:
        """The ``subtask_<k>_<name>`` flags in the spec's order (not their names' order): (B, K) bool."""
        return torch.stack([info[f"subtask_{k}_{sub.name}"] for k, sub in enumerate(self.task_spec.subtasks)], dim=1)

    def stage_goal(self, k: int) -> torch.Tensor:
        """Where subtask ``k`` (a place, hang or pour) takes the carried object: (B, 3). Default: its
        reference object's origin; a task whose goal sits elsewhere overrides this."""
        return self.objects[self.task_spec.subtasks[k].object].pose.p

    def stage_progress(self, k: int, info: dict) -> torch.Tensor:
        """Shaped progress in [0, 1] towards subtask ``k`` while it is the current stage: (B,).

        grasp and press: the tcp's approach to the object, ``1 - tanh(REWARD_DISTANCE_SCALE d)``;
        place, hang and pour: the approach of the object carried (that of the latest grasp before
        ``k``) to ``stage_goal(k)``."""
        subtasks = self.task_spec.subtasks
        sub = subtasks[k]
        if sub.kind in ("grasp", "press"):
            d = torch.linalg.norm(self.agent.tcp_pose.p - self.objects[sub.object].pose.p, dim=1)
        else:
            carried = next((subtasks[j].object for j in range(k - 1, -1, -1) if subtasks[j].kind == "grasp"), None)
            moving = self.objects[carried].pose.p if carried else self.agent.tcp_pose.p
            d = torch.linalg.norm(moving - self.stage_goal(k), dim=1)
        return 1 - torch.tanh(REWARD_DISTANCE_SCALE * d)

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        """Staged, in ManiSkill's style: each stage done counts 1, the current stage its shaped
        progress (``stage_progress``, scaled to at most ``STAGE_SHAPING_MAX``), success 1 more; the
        maximum, K + 1, is reached at success and only there.

        Stages done = 1 + the index of the last subtask whose flag has held in this episode: once
        reached, a stage stays reached (a grasp flag ends when the object is let go at its place,
        before the place's flag fires). The count lives in the env, reset with each episode; it is
        not part of ``get_state``."""
        if not self.task_spec or not self.task_spec.subtasks:
            return torch.zeros(self.num_envs, device=self.device)
        flags = self.subtask_flags(info)
        K = flags.shape[1]
        done = (flags * torch.arange(1, K + 1, device=self.device)).max(dim=1).values
        done = self._stages_reached = torch.maximum(self._stages_reached, done)
        progress = torch.stack([self.stage_progress(k, info) for k in range(K)], dim=1)
        current = progress.gather(1, done.clamp(max=K - 1)[:, None])[:, 0] * (done < K)
        reward = done.float() + STAGE_SHAPING_MAX * current
        return torch.where(info["success"], torch.full_like(reward, K + 1.0), reward)

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        """``compute_dense_reward`` / (K + 1): in [0, 1], and 1 exactly at success."""
        stages = len(self.task_spec.subtasks) + 1 if self.task_spec else 1
        return self.compute_dense_reward(obs, action, info) / stages


@register_env(*EMPTY_TABLE)
class EmptyTableEnv(TableTopEnv):
    """**Task Description:** none; the robot on the bare table, for benchmarks and controller checks.

    **Randomizations:** the robot's initial joint positions, by ``robot_init_qpos_noise`` (rad).

    **Success Conditions:** never (there is no task).
    """
