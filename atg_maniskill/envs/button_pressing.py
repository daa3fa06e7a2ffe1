"""Button pressing (paper V-A): press a sprung push button on the table."""

from __future__ import annotations

import sapien
import torch

from atg_maniskill.envs.objects import add_body, meta
from atg_maniskill.envs.predicates import finger_contact
from atg_maniskill.envs.registration import register_env
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.envs.table_top import TableTopEnv

_X_TO_Z = sapien.Pose(q=[0.7071068, 0.0, -0.7071068, 0.0])  # SAPIEN prismatic joints slide along x


@register_env("ATG-ButtonPressing-v1", max_episode_steps=load_spec("button_pressing").max_episode_steps)
class ButtonPressingEnv(TableTopEnv):
    """**Task Description:** press the push button on the table with the closed gripper until its
    cap goes down past the switching point (6 mm of its 12 mm travel).

    **Randomizations:** the button's position within a 25 x 30 cm region and its yaw over +-180 deg
    (``tasks/button_pressing.yaml``).

    **Success Conditions:** the cap's prismatic joint is depressed by at least 6 mm while a finger
    touches the cap (an arm link swung into the button does not count).
    """

    TASK = "button_pressing"

    def _load_objects(self, options: dict):
        m = meta("button")
        builder = self.scene.create_articulation_builder()
        housing = builder.create_link_builder(parent=None)
        housing.set_name("housing")
        add_body(housing, "button", "housing")
        cap = builder.create_link_builder(housing)
        cap.set_name("cap")
        add_body(cap, "button", "cap")
        cap.set_joint_name("cap_joint")
        cap.set_joint_properties(
            type="prismatic",
            limits=[[-m["travel"], 0.0]],
            pose_in_parent=sapien.Pose(p=[0, 0, m["cap_rest_z"]]) * _X_TO_Z,
            pose_in_child=_X_TO_Z,
            friction=0.0,
            damping=0.0,
        )
        builder.set_initial_pose(self.nominal_pose("button"))
        self.button = builder.build(name="button", fix_root_link=True)
        self.button.joints_map["cap_joint"].set_drive_properties(m["spring_stiffness"], m["spring_damping"])
        self.button.joints_map["cap_joint"].set_drive_target(0.0)
        self.objects = {"button": self.button}

    def _evaluate(self) -> dict[str, torch.Tensor]:
        depression = -self.button.qpos[:, 0]
        by_finger = finger_contact(self, self.button.links_map["cap"])
        pressed = (depression >= meta("button")["pressed_depth"]) & by_finger
        return dict(
            success=pressed, subtask_0_press=pressed, cap_depression=depression, cap_touched_by_finger=by_finger
        )
