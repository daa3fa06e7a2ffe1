"""Real-to-sim assets (paper IV-B): task objects from mesh files, e.g. multi-view scans.

A spec object may name ``mesh: {file, scale, origin, mass | density}``; the file (OBJ, GLB or PLY,
relative to the spec's folder) is loaded with trimesh, scaled, shifted by ``origin`` (m, after
scaling, so that the object's frame sits at its bottom centre) and checked. Collisions are convex
parts: CoACD's decomposition when the ``coacd`` package is installed, else the convex hull (with a
warning: concave scans then collide as their hull). Parts are cached in ``.atg-collision/`` in the
spec's folder (never beside a mesh outside it), keyed by the mesh's content and the settings, so
every command reuses them. Sizes, scale, mass and density are held to ``limits``' physical ranges
before the file is opened.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sapien
import trimesh

from atg_maniskill.envs import limits
from atg_maniskill.inputs import InputError

log = logging.getLogger(__name__)

MIN_SIZE, MAX_SIZE = 0.005, 1.0
"""Plausible object extents (m) for a table-top task; outside them the units are probably wrong."""
MAX_MESH_BYTES = 256 * 2**20
"""The largest mesh file read (a detailed multi-view scan is tens of MB)."""
DENSITY_MAX = 25_000.0
"""kg/m^3, about osmium's: no task object is denser."""
CACHE_DIR = ".atg-collision"


class MeshAssetError(InputError):
    """A mesh file cannot be used as a task object."""


@dataclass(frozen=True)
class MeshAsset:
    visual: Path
    scale: tuple[float, float, float]
    offset: tuple[float, float, float]  # applied after scaling
    parts: tuple[Path, ...]  # convex collision parts, already scaled and offset
    density: float


def _settings(entry: dict, where: str) -> tuple[np.ndarray, np.ndarray, float | None, float | None]:
    try:
        limits.check_keys(f"{where}: mesh", entry, ("file", "scale", "origin", "mass", "density"))
        if not isinstance(entry.get("file"), str):
            raise limits.LimitError(f"{where}: mesh needs 'file', the mesh's path relative to the spec")
        scale = entry.get("scale", 1.0)
        scale = [scale] * 3 if not isinstance(scale, (list, tuple)) else list(scale)
        origin = entry.get("origin", (0.0, 0.0, 0.0))
        if len(scale) != 3 or not isinstance(origin, (list, tuple)) or len(origin) != 3:
            raise limits.LimitError(f"{where}: mesh scale must be one or three numbers and origin three numbers")
        scale = [limits.in_range(f"{where}: mesh scale", v, 0.0, 1000.0, lo_open=True) for v in scale]
        origin = [limits.in_range(f"{where}: mesh origin (m)", v, -MAX_SIZE, MAX_SIZE) for v in origin]
        mass, density = entry.get("mass"), entry.get("density")
        if (mass is None) == (density is None):
            raise limits.LimitError(f"{where}: give exactly one of mass (kg) or density (kg/m^3)")
        if mass is not None:
            mass = limits.in_range(f"{where}: mesh mass (kg)", mass, 0.0, limits.MASS_MAX_KG, lo_open=True)
        if density is not None:
            density = limits.in_range(f"{where}: mesh density (kg/m^3)", density, 0.0, DENSITY_MAX, lo_open=True)
    except limits.LimitError as e:
        raise MeshAssetError(str(e)) from None
    return np.array(scale), np.array(origin), mass, density


def load_mesh_asset(entry: dict, spec_dir: Path, where: str) -> MeshAsset:
    scale, origin, mass, density = _settings(entry, where)
    path = (spec_dir / entry["file"]).resolve()
    if not path.is_file():
        raise MeshAssetError(f"{where}: mesh file {path} not found")
    if path.suffix.lower() not in (".obj", ".glb", ".gltf", ".ply", ".stl"):
        raise MeshAssetError(f"{where}: unsupported mesh type {path.suffix}; use OBJ, GLB or PLY")
    if path.stat().st_size > MAX_MESH_BYTES:
        raise MeshAssetError(
            f"{where}: {path} is {path.stat().st_size / 2**20:.0f} MiB, more than the "
            f"{MAX_MESH_BYTES / 2**20:.0f} MiB a mesh may be (decimate the scan)"
        )
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as e:  # trimesh raises many types for broken files
        raise MeshAssetError(f"{where}: cannot read {path.name} ({e})") from None
    if mesh.is_empty or len(mesh.faces) == 0:
        raise MeshAssetError(f"{where}: {path.name} has no triangles")
    mesh.apply_scale(scale)
    mesh.apply_translation(origin)
    extents = mesh.extents
    if extents.max() > MAX_SIZE or extents.min() < MIN_SIZE:
        raise MeshAssetError(
            f"{where}: {path.name} is {np.round(extents, 4).tolist()} m after scaling; "
            f"expected {MIN_SIZE}-{MAX_SIZE} m (wrong units? set scale, e.g. 0.001 for mm)"
        )
    if not mesh.is_watertight:
        log.warning("%s: %s is not watertight (holes in the scan); its collision parts close them", where, path.name)
    key = hashlib.sha1(path.read_bytes() + json.dumps([scale.tolist(), origin.tolist()]).encode()).hexdigest()[:12]
    cache = Path(spec_dir).resolve() / CACHE_DIR / f"{path.stem}-{key}"
    parts = sorted(cache.glob("part_*.ply")) if cache.is_dir() else []
    if not parts:
        parts = _decompose(mesh, cache, where, path.name)
    if density is None:  # the collision parts are what PhysX weighs
        volume = sum(trimesh.load(p).volume for p in parts)
        if not volume > 1e-9:
            raise MeshAssetError(f"{where}: {path.name}'s collision parts have no volume to give a mass")
        density = float(mass) / volume
    return MeshAsset(path, tuple(scale), tuple(origin), tuple(parts), density)


def _decompose(mesh: trimesh.Trimesh, cache: Path, where: str, name: str) -> list[Path]:
    try:
        import coacd
    except ModuleNotFoundError:
        log.warning(
            "%s: coacd is not installed; %s collides as its convex hull (pip install coacd for a convex decomposition)",
            where,
            name,
        )
        hulls = [mesh.convex_hull]
    else:
        pieces = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), threshold=0.05)
        hulls = [trimesh.Trimesh(v, f).convex_hull for v, f in pieces]
    tmp = cache.with_name(cache.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)  # a run killed mid-export
    tmp.mkdir(parents=True)
    for i, hull in enumerate(hulls):
        hull.export(tmp / f"part_{i:03d}.ply")
    tmp.rename(cache)
    return sorted(cache.glob("part_*.ply"))


def add_mesh_body(builder, asset: MeshAsset) -> None:
    """Collision parts and the visual of a mesh asset on an actor builder."""
    for part in asset.parts:
        builder.add_convex_collision_from_file(str(part), density=asset.density)
    builder.add_visual_from_file(str(asset.visual), pose=sapien.Pose(p=asset.offset), scale=asset.scale)
