"""Primitive shapes shared by the asset build scripts: boxes and cylinders with a pose and a colour,
turned into trimesh meshes (visuals), URDF elements (the robot) or JSON shape lists (objects)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

GREY, BLUE, BLACK = (170, 175, 180, 255), (60, 110, 160, 255), (40, 40, 45, 255)


@dataclass(frozen=True)
class Shape:
    """A box (``size`` = half extents) or a cylinder along its local z (``size`` = radius, half length)."""

    kind: str
    T: np.ndarray  # (4, 4) pose of the shape's centre in its body frame
    size: tuple[float, ...]
    color: tuple[int, int, int, int] = GREY

    def transformed(self, T: np.ndarray) -> Shape:
        return Shape(self.kind, T @ self.T, self.size, self.color)

    def mesh(self) -> trimesh.Trimesh:
        if self.kind == "box":
            m = trimesh.creation.box(extents=2 * np.asarray(self.size))
        else:
            m = trimesh.creation.cylinder(radius=self.size[0], height=2 * self.size[1], sections=32)
        m.apply_transform(self.T)
        m.visual.face_colors = self.color
        return m

    def as_dict(self) -> dict:
        """JSON form read by the envs: SAPIEN pose (p, wxyz) and half sizes; cylinders along local z."""
        q = trimesh.transformations.quaternion_from_matrix(self.T)  # wxyz
        return {
            "kind": self.kind,
            "p": [round(float(x), 6) for x in self.T[:3, 3]],
            "q": [round(float(x), 8) for x in q],
            "size": [round(float(x), 6) for x in self.size],
        }


def pose(xyz=(0.0, 0.0, 0.0), R: np.ndarray | None = None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = xyz
    return T


def rot_z(deg: float) -> np.ndarray:
    return trimesh.transformations.rotation_matrix(np.deg2rad(deg), [0, 0, 1])[:3, :3]


def box(lo, hi, color=GREY) -> Shape:
    """Axis-aligned box between two corners."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return Shape("box", pose((lo + hi) / 2), tuple((hi - lo) / 2), color)


def box_at(center, half, R=None, color=GREY) -> Shape:
    return Shape("box", pose(center, R), tuple(float(h) for h in half), color)


def cyl(a, b, radius, color=GREY) -> Shape:
    """Cylinder between two end points."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = b - a
    length = float(np.linalg.norm(axis))
    R = trimesh.geometry.align_vectors([0, 0, 1], axis / length)[:3, :3]
    return Shape("cylinder", pose((a + b) / 2, R), (radius, length / 2), color)


def export_visual(shapes: list[Shape], path: Path) -> None:
    """One GLB, one PBR material per colour (SAPIEN reads materials, not vertex colours)."""
    scene = trimesh.Scene()
    for color in dict.fromkeys(s.color for s in shapes):
        mesh = trimesh.util.concatenate([s.mesh() for s in shapes if s.color == color])
        material = trimesh.visual.material.PBRMaterial(baseColorFactor=color, metallicFactor=0.1, roughnessFactor=0.6)
        mesh.visual = trimesh.visual.TextureVisuals(material=material)
        scene.add_geometry(mesh)
    path.parent.mkdir(parents=True, exist_ok=True)
    scene.export(path)


def mass_properties(shapes: list[Shape], mass: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass and inertia tensor (about it) of the shapes' union volume scaled to ``mass``.
    Overlaps count twice, which is fine for the small overlaps at joints."""
    mesh = trimesh.util.concatenate([s.mesh() for s in shapes])
    return mesh.center_mass, mesh.moment_inertia * (mass / mesh.mass)
