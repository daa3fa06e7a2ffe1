"""Write tasks/storage_box_t0|t1|t2.yaml: the same objects and expert, with 4, 7 or 10 objects.

Each object gets a grasp-place subtask pair; the expert's waypoints follow from the object's size
(``assets/objects/<object>/object.json``): grasp across its narrow side as low as the gripper's
body allows (its underside 5 mm over the object's top; lower grasps swing less), at least 24 mm above
the table, fingers opened 3 cm wider than the object; place it in one of the box's
5 x 2 cells, long side along the box's y axis, 1 cm above the floor. Each object has its own cell
in both demos (the k-th object the k-th cell): the two demos differ in the grasp, ``wrist_0`` and
``wrist_180`` (turned 180 deg about the tool axis), which is the kinematic choice that selection
makes. With a different cell per demo, mixing their place segments stacks objects in one cell.
The paper-style demos (``tilted_0``, ``tilted_180``; issue 35) tilt those two grasps 35 deg about the
object's width axis: a top-down grasp's flip turns the last joint only, a tilted one's the whole arm,
so the two demos hold the arm in different postures.
Run: ``python scripts/assets/build_storage_specs.py`` (``make assets`` does it).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[2]
ITEMS = ["soap", "tea_box", "jar", "spice", "sponge", "toothpaste", "tin", "eraser", "block", "roll"]
VARIANTS = {"T0": 4, "T1": 7, "T2": 10}
FINGER_STROKE, CLOSE_TARGET = 0.0425, -0.005
PAPER_TILT = 35
"""The paper-style demos' grasp tilt (deg; ``atg demos --style paper``, issue 35), as mouse placement's."""


def meta(name: str) -> dict:
    return json.loads((ROOT / "assets" / "objects" / name / "object.json").read_text())["meta"]


def gripper_for_opening(width: float) -> float:
    """Gripper action whose finger target gives ``width`` between the pads."""
    q = min(width / 2, FINGER_STROKE)
    return round(2 * (q - CLOSE_TARGET) / (FINGER_STROKE - CLOSE_TARGET) - 1, 3)


def approach(m: dict, z: float, yaw: float, tilt: float, g_open: float) -> list[dict]:
    """The grasp's approach: straight down from above the object, or (``tilt`` > 0) along the tool's own
    axis, tilted ``tilt`` deg about the object's width axis, from 10 cm back with a 3 cm rise before."""
    rpy = [180, tilt, yaw]
    if not tilt:
        return [{"xyz": [0, 0, round(m["height"] + 0.10, 4)], "rpy": rpy, "gripper": g_open}]
    t, y = np.radians(tilt), np.radians(yaw)
    back = 0.10 * np.array([np.sin(t) * np.cos(y), np.sin(t) * np.sin(y), np.cos(t)])  # up the tool's axis
    start = [round(float(v), 4) or 0 for v in back + [0, 0, z]]
    return [
        {"xyz": [start[0], start[1], round(start[2] + 0.03, 4)], "rpy": rpy, "gripper": g_open},
        {"xyz": start, "rpy": rpy, "gripper": g_open, "speed": 0.12},
    ]


def segments(name: str, cell: list[float], yaw: float, tilt: float = 0) -> list[dict]:
    m = meta(name)
    z = round(max(0.024, m["height"] - 0.045), 4)  # as low as the gripper's body allows: less swing
    g_open = gripper_for_opening(m["width"] + 0.03)
    rpy = [180, tilt, yaw]
    grasp = {
        "subtask": f"grasp_{name}",
        "waypoints": [
            *approach(m, z, yaw, tilt, g_open),
            {"xyz": [0, 0, z], "rpy": rpy, "gripper": g_open, "speed": 0.08 if tilt else 0.12},
            {"xyz": [0, 0, z], "rpy": rpy, "gripper": -1, "hold": 8},
            {"xyz": [0, 0, round(z + 0.15, 4)], "rpy": rpy, "gripper": -1, "speed": 0.15},
        ],
    }
    floor = meta("storage_box")["floor"]
    place = {
        "subtask": f"place_{name}",
        "carry": name,
        "waypoints": [
            {"xyz": [cell[0], cell[1], 0.13], "rpy": [0, 0, 90], "gripper": -1},
            {"xyz": [cell[0], cell[1], round(floor + 0.01, 4)], "rpy": [0, 0, 90], "gripper": -1, "speed": 0.08},
            {"xyz": [cell[0], cell[1], round(floor + 0.01, 4)], "rpy": [0, 0, 90], "gripper": g_open, "hold": 6},
            {"xyz": [0, 0, 0.12], "rpy": [0, 0, 0], "gripper": g_open, "relative": True, "speed": 0.2},
        ],
    }
    return [grasp, place]


def spec(variant: str, n: int) -> dict:
    items = ITEMS[:n]
    cells = meta("storage_box")["cells"]
    objects = {
        name: {
            "description": f"{name.replace('_', ' ')}, "
            f"{meta(name)['length'] * 100:.1f} x {meta(name)['width'] * 100:.1f}"
            f" x {meta(name)['height'] * 100:.1f} cm",
            "xy": [-0.17, -0.2],
            "xy_half_range": [0.21, 0.17],
            "yaw_range": [-90, 90],
            "footprint": meta(name)["footprint"],
            "friction": [0.4, 1.0],
            "mass_scale": [0.7, 1.5],
        }
        for name in items
    }
    objects["storage_box"] = {
        "description": "open blue storage box, 50 x 30 cm inside, 8 cm walls",
        "xy": [-0.12, 0.26],
        "xy_half_range": [0.03, 0.02],
        "yaw_range": [-5, 5],
        "footprint": 0.2,
    }
    subtasks = []
    for name in items:
        subtasks += [
            {"name": f"grasp_{name}", "object": name, "kind": "grasp"},
            {"name": f"place_{name}", "object": "storage_box", "kind": "place"},
        ]
    experts = {
        f"{kind}_{yaw}": [s for k, name in enumerate(items) for s in segments(name, cells[k], yaw, tilt)]
        for kind, tilt in (("wrist", 0), ("tilted", PAPER_TILT))
        for yaw in (0, 180)
    }
    listed = ", ".join(items)
    return {
        "name": f"storage_box_{variant.lower()}",
        "env_id": f"ATG-StorageBox{variant}-v1",
        "horizon": "long",
        "max_episode_steps": 320 * n + 200,  # ~15 s per object at 20 Hz, plus slack
        "goal": f"Put all {n} objects on the table into the storage box.",
        "prompt": (
            f"The robot tidies a cluttered table: it picks up each of the {n} objects ({listed}) in "
            f"turn and puts it into an open storage box. There are {2 * n} object-centric segments: for "
            "each object, grasp(object) relative to that object's frame, then place(storage_box) "
            "relative to the box's frame. Frames have their origin at the object's bottom centre, z up."
        ),
        "objects": objects,
        "subtasks": subtasks,
        "expert": experts,
        "source_demos": [{"variant": f"wrist_{yaw}"} for yaw in (0, 180)],
        "paper_source_demos": [{"variant": f"tilted_{yaw}"} for yaw in (0, 180)],
    }


class PlainDumper(yaml.SafeDumper):
    """Writes every value out in full: no YAML anchors for repeated lists, so the spec reads as it runs."""

    def ignore_aliases(self, data) -> bool:
        return True


if __name__ == "__main__":
    for variant, n in VARIANTS.items():
        path = ROOT / "tasks" / f"storage_box_{variant.lower()}.yaml"
        header = "# Generated by scripts/assets/build_storage_specs.py; edit the script, not this file.\n"
        path.write_text(
            header
            + yaml.dump(spec(variant, n), Dumper=PlainDumper, sort_keys=False, width=110, default_flow_style=None)
        )
        print(f"wrote {path}")
