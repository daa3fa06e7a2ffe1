"""The physical ranges every input is held to, in one place, and the checks of ``reset`` options.

Specs (``spec.py``), reset options (``TableTopEnv.reset``) and meshes (``mesh_assets.py``) use these
bounds, so "physical" means the same thing everywhere. A value outside them is an error naming the
option or file, before anything is built or simulated; an unknown key is an error that suggests the
nearest valid one.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from atg_maniskill.inputs import nearest

SIM_FREQ = 100
CONTROL_FREQ = 20
"""Physics steps and control steps per second of every table-top env (a dataset's frames per second)."""
TABLE_SIZE = (1.8, 1.2, 0.05)
"""x, y, thickness of the table (m); its top is the plane z = 0, centred on the world origin."""
FRICTION_MAX = 5.0
"""Friction coefficients above this are not a material (rubber on rubber is about 1-2)."""
MASS_SCALE_MAX = 100.0
FOOTPRINT_MAX = 0.6
"""An object's footprint radius (m): half the table's short side."""
MAX_EPISODE_STEPS = 100_000
MASS_MAX_KG = 100.0
"""The heaviest task object (kg); a mesh's mass or density must give a mass in (0, MASS_MAX_KG]."""


class LimitError(ValueError):
    """An input outside its physical range, or with an unknown key; one line."""


def check_keys(where: str, given: Iterable[str], valid: Iterable[str], what: str = "key") -> None:
    valid = list(valid)
    for key in given:
        if key not in valid:
            raise LimitError(f"{where}: unknown {what} {key!r}{nearest(str(key), valid)}")


def finite_number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise LimitError(f"{where}: {value!r} is not a number")
    if not math.isfinite(value):
        raise LimitError(f"{where}: {value} is not finite")
    return float(value)


def in_range(where: str, value: Any, lo: float, hi: float, *, lo_open: bool = False) -> float:
    """``value`` as a finite float in [lo, hi] (``(lo, hi]`` with ``lo_open``)."""
    v = finite_number(where, value)
    if v < lo or v > hi or lo_open and v == lo:
        raise LimitError(f"{where}: {v:g} is outside {'(' if lo_open else '['}{lo:g}, {hi:g}]")
    return v


def on_table(where: str, x: Any, y: Any) -> tuple[float, float]:
    hx, hy = TABLE_SIZE[0] / 2, TABLE_SIZE[1] / 2
    return in_range(f"{where} x (m, on the table)", x, -hx, hx), in_range(f"{where} y (m, on the table)", y, -hy, hy)


def check_reset_options(options: Any, objects: Iterable[str], movable: Iterable[str]) -> None:
    """``reset(options=...)`` of a table-top env: ManiSkill's own keys, ``object_poses`` (name ->
    [x, y, yaw_deg] on the table) and ``dynamics`` (name -> {friction, mass_scale}, for ``movable``
    objects)."""
    if options is None:
        return
    if not isinstance(options, dict):
        raise LimitError(f"reset options: expected a dict, got {type(options).__name__}")
    check_keys("reset options", options, ("object_poses", "dynamics", "reconfigure", "env_idx", "reset_to_env_states"))
    objects, movable = list(objects), list(movable)
    poses = options.get("object_poses") or {}
    if not isinstance(poses, dict):
        raise LimitError(
            f"reset option object_poses: expected a dict of name -> [x, y, yaw_deg], got {type(poses).__name__}"
        )
    check_keys("reset option object_poses", poses, objects, "object")
    for name, pose in poses.items():
        where = f"reset option object_poses.{name}"
        if not isinstance(pose, (list, tuple)) or len(pose) != 3:
            raise LimitError(f"{where}: expected [x, y, yaw_deg], got {pose!r}")
        on_table(where, pose[0], pose[1])
        in_range(f"{where} yaw (deg)", pose[2], -360.0, 360.0)
    dynamics = options.get("dynamics") or {}
    if not isinstance(dynamics, dict):
        raise LimitError(
            f"reset option dynamics: expected a dict of name -> {{friction, mass_scale}}, got {type(dynamics).__name__}"
        )
    check_keys("reset option dynamics", dynamics, movable, "movable object")
    for name, values in dynamics.items():
        where = f"reset option dynamics.{name}"
        if not isinstance(values, dict):
            raise LimitError(f"{where}: expected {{friction, mass_scale}}, got {values!r}")
        check_keys(where, values, ("friction", "mass_scale"))
        if "friction" in values:
            in_range(f"{where}.friction", values["friction"], 0.0, FRICTION_MAX)
        if "mass_scale" in values:
            in_range(f"{where}.mass_scale", values["mass_scale"], 0.0, MASS_SCALE_MAX, lo_open=True)
