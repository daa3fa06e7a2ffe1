"""Building task objects from ``assets/objects/<object>/object.json`` (written by
``scripts/assets/build_objects.py``): compound box/cylinder collisions, a GLB visual, the nominal mass."""

from __future__ import annotations

import json
from functools import cache
from typing import Any

import numpy as np
import sapien

from atg_maniskill.assets import ASSET_DIR

_Z_TO_X = sapien.Pose(q=[0.7071068, 0.0, 0.7071068, 0.0])  # our cylinders run along z, SAPIEN's along x


@cache
def load_asset(name: str) -> dict[str, Any]:
    """The parsed ``object.json`` of asset ``name``."""
    path = ASSET_DIR / "objects" / name / "object.json"
    if not path.is_file():
        raise FileNotFoundError(f"no object asset {name!r} at {path}; run `make assets`")
    return json.loads(path.read_text())


def meta(name: str) -> dict[str, Any]:
    """Dimensions of asset ``name`` that envs and success checks use."""
    return load_asset(name)["meta"]


def _volume(shape: dict) -> float:
    s = shape["size"]
    return 8 * s[0] * s[1] * s[2] if shape["kind"] == "box" else np.pi * s[0] ** 2 * 2 * s[1]


def add_body(builder, asset: str, body: str) -> None:
    """Add a body's collision shapes (at the density giving its nominal mass) and visual to an
    actor or link builder."""
    spec = load_asset(asset)["bodies"][body]
    density = spec["mass"] / sum(_volume(s) for s in spec["shapes"])
    for s in spec["shapes"]:
        pose = sapien.Pose(p=s["p"], q=s["q"])
        if s["kind"] == "box":
            builder.add_box_collision(pose, s["size"], density=density)
        else:
            builder.add_cylinder_collision(pose * _Z_TO_X, s["size"][0], s["size"][1], density=density)
    builder.add_visual_from_file(str(ASSET_DIR / "objects" / asset / spec["visual"]))


def build_actor(scene, asset: str, name: str, initial_pose: sapien.Pose, kind: str = "dynamic"):
    """An actor from a single-body asset; ``kind`` is dynamic, kinematic or static."""
    builder = scene.create_actor_builder()
    add_body(builder, asset, asset)
    builder.initial_pose = initial_pose
    return getattr(builder, {"dynamic": "build", "kinematic": "build_kinematic", "static": "build_static"}[kind])(
        name=name
    )
