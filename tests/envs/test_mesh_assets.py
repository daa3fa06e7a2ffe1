"""Real-to-sim assets: a task object from a mesh file (a stand-in for a scan) instead of the built-in."""

import gymnasium as gym
import pytest
import trimesh
import yaml

from atg_maniskill.demos.expert import run_expert
from atg_maniskill.envs.mesh_assets import MeshAssetError, load_mesh_asset
from atg_maniskill.envs.spec import SPEC_DIR, load_spec_file


def scanned_mouse(folder):
    """A mouse-shaped mesh in millimetres, centred on its middle, like a raw scan export."""
    body = trimesh.creation.box(extents=[110, 62, 24])
    hump = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    hump.apply_scale([45, 28, 12])
    hump.apply_translation([-5, 0, 10])
    mesh = trimesh.util.concatenate([body, hump])
    path = folder / "mouse_scan.obj"
    mesh.export(path)
    return path, float(mesh.bounds[0][2]), float(mesh.extents[2])


def spec_with_mesh(tmp_path, **mesh):
    data = yaml.safe_load((SPEC_DIR / "mouse_placement.yaml").read_text())
    data["objects"]["mouse"]["mesh"] = mesh
    path = tmp_path / "mouse_placement.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_scanned_mouse_replaces_the_builtin_and_the_task_runs(tmp_path, caplog):
    mesh_file, bottom, height_mm = scanned_mouse(tmp_path)
    spec_path = spec_with_mesh(tmp_path, file=mesh_file.name, scale=0.001, origin=[0, 0, -bottom * 0.001], mass=0.1)
    spec = load_spec_file(spec_path)
    env = gym.make(spec.env_id, control_mode="pd_joint_pos", task_spec=str(spec_path))
    demo = spec.source_demos[0]
    env.reset(seed=0, options={"object_poses": {n: list(p) for n, p in demo.object_poses.items()}})
    mouse = env.unwrapped.mouse
    assert mouse.mass.item() == pytest.approx(0.1, rel=0.02)  # PhysX cooks the hull slightly smaller
    assert "convex hull" in caplog.text or "coacd" not in caplog.text  # no CoACD here: the hull, with a warning
    bounds = mouse.get_first_collision_mesh().bounds
    assert bounds[1][2] - bounds[0][2] == pytest.approx(height_mm / 1000, abs=1e-3)  # the scan's height, in metres
    recording = run_expert(env, spec, demo.variant)
    assert recording.success[-1]
    env.close()
    assert len(list(tmp_path.glob(".atg-collision/mouse_scan-*/part_*.ply"))) >= 1  # cached in the spec's folder


@pytest.mark.parametrize(
    "mesh, message",
    [
        (dict(file="mouse_scan.obj", mass=0.1), "wrong units"),
        (dict(file="missing.obj", scale=0.001, mass=0.1), "not found"),
        (dict(file="mouse_scan.obj", scale=0.001, mass=0.1, density=500), "exactly one of mass"),
        (dict(file="mouse_scan.obj", scale=0.001, colour="red", mass=0.1), "unknown key .colour."),
        (dict(file="mouse_scan.obj", scale=0.001, mass=float("nan")), "mesh mass \\(kg\\): nan is not finite"),
        (dict(file="mouse_scan.obj", scale=0.001, mass=-1), "mesh mass \\(kg\\): -1 is outside \\(0, 100\\]"),
        (dict(file="mouse_scan.obj", scale=0.001, mass=0), "mesh mass \\(kg\\): 0 is outside"),
        (dict(file="mouse_scan.obj", scale=0.001, density=-5), "mesh density"),
        (dict(file="mouse_scan.obj", scale=[0.001, 0.001], mass=0.1), "scale must be one or three"),
        (
            dict(file="mouse_scan.obj", scale=0.001, origin=[0, 0, float("inf")], mass=0.1),
            "origin \\(m\\): inf is not finite",
        ),
    ],
)
def test_bad_mesh_entries_are_clear_errors(tmp_path, mesh, message):
    scanned_mouse(tmp_path)
    with pytest.raises(MeshAssetError, match=message):
        load_mesh_asset(mesh, tmp_path, "objects.mouse")


def test_an_oversized_mesh_is_refused_before_it_is_read(tmp_path):
    big = tmp_path / "huge.obj"
    with open(big, "wb") as f:  # sparse: 3 GB on paper, nothing on disk
        f.truncate(3 * 2**30)
    with pytest.raises(MeshAssetError, match="huge.obj is 3072 MiB, more than the 256 MiB"):
        load_mesh_asset(dict(file="huge.obj", mass=0.1), tmp_path, "objects.mouse")


def test_the_collision_cache_stays_in_the_spec_folder_for_a_mesh_outside_it(tmp_path):
    outside, spec_dir = tmp_path / "scans", tmp_path / "spec"
    outside.mkdir()
    spec_dir.mkdir()
    mesh_file, bottom, _ = scanned_mouse(outside)
    before = sorted(p.name for p in outside.iterdir())
    load_mesh_asset(dict(file=f"../scans/{mesh_file.name}", scale=0.001, mass=0.1), spec_dir, "objects.mouse")
    assert sorted(p.name for p in outside.iterdir()) == before
    assert list(spec_dir.glob(".atg-collision/mouse_scan-*/part_*.ply"))
