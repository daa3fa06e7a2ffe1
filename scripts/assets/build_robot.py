"""Build the ur10_robotiq URDF and its visual meshes into assets/robots/ur10_robotiq/.

The arm's joint frames come from the UR10 DH constants in ``atg_maniskill.agents.kinematics``, so the
simulated robot and our analytic kinematics share one source of truth. Link bodies are described in
world coordinates at the zero configuration (arm stretched along -x, tool pointing along -y) and
moved into each link's frame here. Visuals are trimesh meshes (one coloured GLB per link); collisions
are URDF boxes and cylinders (convex, cheap for PhysX). The gripper has the Robotiq 2F-85's size:
85 mm stroke, two prismatic fingers with rubber pads, its tcp midway between the pads.

Run: ``python scripts/assets/build_robot.py`` (``make assets`` does it).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import trimesh
from shapes import BLACK, BLUE, Shape, box, cyl, export_visual, mass_properties

from atg_maniskill.agents import kinematics as kin

OUT = Path(__file__).resolve().parents[2] / "assets" / "robots" / "ur10_robotiq"

# Link masses (kg): UR10 (CB3) published values; the gripper weighs about 0.9 kg like a 2F-85.
MASSES = {
    "base_link": 4.0,
    "shoulder_link": 7.778,
    "upper_arm_link": 12.93,
    "forearm_link": 3.87,
    "wrist_1_link": 1.96,
    "wrist_2_link": 1.96,
    "wrist_3_link": 0.202,
    "gripper_base": 0.7,
    "left_finger": 0.1,
    "right_finger": 0.1,
}
EFFORT = [330.0, 330.0, 150.0, 54.0, 54.0, 54.0]  # UR10 rated joint torques (N m)
FINGER_STROKE = 0.0425  # per finger: 85 mm between the pads when open
PAD = (25, 25, 25, 255)


def _fmt(v) -> str:
    return " ".join(f"{x:.9g}" for x in np.asarray(v, dtype=float).ravel())


def _origin(parent: ET.Element, T: np.ndarray) -> None:
    rpy = trimesh.transformations.euler_from_matrix(T[:3, :3], axes="sxyz")  # URDF fixed-axis rpy
    ET.SubElement(parent, "origin", xyz=_fmt(T[:3, 3]), rpy=_fmt(rpy))


def _geometry(shape: Shape) -> ET.Element:
    geom = ET.Element("geometry")
    if shape.kind == "box":
        ET.SubElement(geom, "box", size=_fmt(2 * np.asarray(shape.size)))
    else:  # URDF cylinders run along z, as ours do
        ET.SubElement(geom, "cylinder", radius=f"{shape.size[0]:.6g}", length=f"{2 * shape.size[1]:.6g}")
    return geom


def arm_parts_world() -> dict[str, list[Shape]]:
    """Arm bodies in world coordinates at q = 0 (UR10 shoulder/elbow/wrist offsets along -y)."""
    z2 = kin.DH_D[0]  # height of the shoulder-lift, elbow and wrist-1 axes
    x3, x4 = kin.DH_A[1], kin.DH_A[1] + kin.DH_A[2]  # x of the elbow and wrist-1 axes
    y_upper, y_fore, y_w = -0.220941, -0.049041, -kin.DH_D[3]  # planes of upper arm, forearm, wrist
    z5 = z2 - kin.DH_D[4]  # height of the wrist-3 axis
    y_flange = y_w - kin.DH_D[5]
    return {
        "base_link": [cyl([0, 0, 0], [0, 0, 0.076], 0.075, BLACK)],
        "shoulder_link": [
            cyl([0, 0, 0.076], [0, 0, z2 + 0.07], 0.075),
            cyl([0, 0.06, z2], [0, -0.16, z2], 0.075, BLUE),
        ],
        "upper_arm_link": [
            cyl([0, -0.16, z2], [0, -0.29, z2], 0.075, BLUE),
            cyl([-0.06, y_upper, z2], [x3 + 0.05, y_upper, z2], 0.054),
            cyl([x3, -0.28, z2], [x3, -0.15, z2], 0.06, BLUE),
        ],
        "forearm_link": [
            cyl([x3, -0.15, z2], [x3, 0.0, z2], 0.06, BLUE),
            cyl([x3 - 0.05, y_fore, z2], [x4 + 0.045, y_fore, z2], 0.045),
            cyl([x4, 0.0, z2], [x4, -0.11, z2], 0.045, BLUE),
        ],
        "wrist_1_link": [cyl([x4, y_w, z2 + 0.045], [x4, y_w, z5 + 0.045], 0.045, BLUE)],
        "wrist_2_link": [
            cyl([x4, y_w, z5 + 0.045], [x4, y_w, z5], 0.045),
            cyl([x4, y_w + 0.045, z5], [x4, y_flange + 0.02, z5], 0.045, BLUE),
        ],
        "wrist_3_link": [cyl([x4, y_flange + 0.02, z5], [x4, y_flange, z5], 0.045, BLACK)],
    }


def gripper_parts() -> dict[str, list[Shape]]:
    """Gripper bodies in the flange frame (z: approach, y: opening direction), fingers at q = 0."""
    pad_lo, pad_hi = kin.TCP_OFFSET - 0.015, kin.TCP_OFFSET + 0.015

    def finger(side: float) -> list[Shape]:
        def span(a: float, b: float) -> tuple[float, float]:
            return min(side * a, side * b), max(side * a, side * b)

        (b0, b1), (p0, p1) = span(0.008, 0.02), span(0.0, 0.008)
        return [
            box([-0.011, b0, 0.095], [0.011, b1, pad_hi + 0.002], BLACK),
            box([-0.011, p0, pad_lo], [0.011, p1, pad_hi], PAD),
        ]

    return {
        "gripper_base": [
            cyl([0, 0, 0], [0, 0, 0.015], 0.038, BLACK),
            box([-0.03, -0.0525, 0.015], [0.03, 0.0525, 0.095], BLACK),
        ],
        "left_finger": finger(+1.0),
        "right_finger": finger(-1.0),
    }


def _link(robot: ET.Element, name: str, shapes: list[Shape]) -> None:
    link = ET.SubElement(robot, "link", name=name)
    if not shapes:
        return
    export_visual(shapes, OUT / "meshes" / f"{name}.glb")
    com, inertia = mass_properties(shapes, MASSES[name])
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_fmt(com), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=f"{MASSES[name]:.6g}")
    ET.SubElement(
        inertial,
        "inertia",
        ixx=f"{inertia[0, 0]:.6g}",
        ixy=f"{inertia[0, 1]:.6g}",
        ixz=f"{inertia[0, 2]:.6g}",
        iyy=f"{inertia[1, 1]:.6g}",
        iyz=f"{inertia[1, 2]:.6g}",
        izz=f"{inertia[2, 2]:.6g}",
    )
    visual = ET.SubElement(link, "visual")
    ET.SubElement(visual, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(ET.SubElement(visual, "geometry"), "mesh", filename=f"meshes/{name}.glb")
    for shape in shapes:
        collision = ET.SubElement(link, "collision")
        _origin(collision, shape.T)
        collision.append(_geometry(shape))


def _joint(robot, name, kind, parent, child, T, axis=(0, 0, 1), lower=None, upper=None, effort=None, velocity=None):
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    _origin(joint, T)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    if kind != "fixed":
        ET.SubElement(joint, "axis", xyz=_fmt(axis))
        ET.SubElement(
            joint,
            "limit",
            lower=f"{lower:.9g}",
            upper=f"{upper:.9g}",
            effort=f"{effort:.6g}",
            velocity=f"{velocity:.6g}",
        )
        ET.SubElement(joint, "dynamics", damping="0", friction="0")


def build() -> Path:
    robot = ET.Element("robot", name="ur10_robotiq")
    frames0 = kin.joint_frames(np.zeros(6))  # world poses of DH frames 0..6 and the tcp at q = 0
    world_parts = arm_parts_world()
    arm_links = list(world_parts)

    # Link i's frame is DH frame i-1 turned by q_i, so its bodies move in with inv(frame_{i-1}(0)),
    # and joint i sits in its parent at the constant part Tz(d) Tx(a) Rx(alpha) of DH row i-1.
    _link(robot, "base_link", world_parts["base_link"])
    for i, name in enumerate(arm_links[1:]):
        _link(robot, name, [p.transformed(np.linalg.inv(frames0[i])) for p in world_parts[name]])
        joint_origin = np.eye(4) if i == 0 else np.linalg.inv(frames0[i - 1]) @ frames0[i]
        _joint(
            robot,
            kin.JOINT_NAMES[i],
            "revolute",
            arm_links[i],
            name,
            joint_origin,
            lower=kin.JOINT_LOWER[i],
            upper=kin.JOINT_UPPER[i],
            effort=EFFORT[i],
            velocity=kin.VELOCITY_LIMIT[i],
        )

    grip = gripper_parts()
    _link(robot, "gripper_base", grip["gripper_base"])
    _joint(robot, "flange_joint", "fixed", "wrist_3_link", "gripper_base", np.linalg.inv(frames0[5]) @ frames0[6])
    for side, sign in (("left", 1.0), ("right", -1.0)):
        _link(robot, f"{side}_finger", grip[f"{side}_finger"])
        _joint(
            robot,
            f"{side}_finger_joint",
            "prismatic",
            "gripper_base",
            f"{side}_finger",
            np.eye(4),
            axis=(0, sign, 0),
            lower=0.0,
            upper=FINGER_STROKE,
            effort=140.0,
            velocity=0.15,
        )
    _link(robot, "tcp", [])
    _joint(robot, "tcp_joint", "fixed", "gripper_base", "tcp", np.linalg.inv(frames0[6]) @ frames0[7])

    ET.indent(robot)
    path = OUT / "ur10_robotiq.urdf"
    path.write_text(
        '<?xml version="1.0"?>\n<!-- Generated by scripts/assets/build_robot.py; do not edit. -->\n'
        + ET.tostring(robot, encoding="unicode")
        + "\n"
    )
    return path


if __name__ == "__main__":
    print(f"wrote {build()}")
