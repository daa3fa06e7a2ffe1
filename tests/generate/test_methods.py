"""MimicGen as MimicGen: its transition, noise, executor, segments, select-once and term offsets, and
the methods as named bundles."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from atg_maniskill.envs.spec import load_spec
from atg_maniskill.generate.attempt import Attempter
from atg_maniskill.generate.config import GenerateConfig
from atg_maniskill.generate.executors import POS_CLIP, ROT_CLIP, ClippedDeltaExecutor, clipped_command
from atg_maniskill.generate.methods import METHODS, method_options, mixed
from atg_maniskill.generate.runner import generate
from atg_maniskill.generate.segments import contiguous_skill, draw_ends
from atg_maniskill.generate.skills import SourceDemo, load_library
from atg_maniskill.generate.transition import interpolate_transition


def pose(xyz, rotvec=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = xyz
    return T


@pytest.mark.parametrize("distance", [0.0, 0.01, 0.3, 1.5])
@pytest.mark.parametrize("steps, fixed", [(5, 0), (3, 2)])
def test_mimicgens_transition_takes_its_step_count_whatever_the_distance(distance, steps, fixed):
    start, goal = pose([0.2, 0.0, 0.3]), pose([0.2 + distance, 0.0, 0.3], [0.0, 0.0, 2.5])
    path = interpolate_transition(start, goal, steps, fixed)
    assert len(path) == steps + fixed
    # evenly spaced strictly between the ends, then held at the goal
    expected_x = 0.2 + distance * np.arange(1, steps + 1) / (steps + 1)
    np.testing.assert_allclose(path[:steps, 0, 3], expected_x)
    np.testing.assert_allclose(path[steps:], np.repeat(goal[None], fixed, axis=0))


def test_a_clipped_command_moves_at_most_the_clip_per_component_from_the_measured_pose():
    now = pose([0.5, 0.0, 0.4])
    far = pose([1.5, -0.7, 0.41], [0.0, 2.0, 0.0])
    cmd = clipped_command(now, far)
    np.testing.assert_allclose(cmd[:3, 3] - now[:3, 3], [POS_CLIP, -POS_CLIP, 0.01])
    rotvec = Rotation.from_matrix(cmd[:3, :3] @ now[:3, :3].T).as_rotvec()
    np.testing.assert_allclose(rotvec, [0.0, ROT_CLIP, 0.0], atol=1e-9)
    near = pose([0.51, 0.0, 0.4], [0.0, 0.0, 0.1])
    np.testing.assert_allclose(clipped_command(now, near), near, atol=1e-12)  # within the clip: the target itself
    # noise in normalized units: 1.0 on x is one clip, and the sum is clipped again
    np.testing.assert_allclose(
        clipped_command(now, near, np.r_[1.0, 0, 0, 0, 0, 0])[:3, 3] - now[:3, 3], [POS_CLIP, 0.0, 0.0]
    )


def source_demo(ends, length):
    T = np.repeat(np.eye(4)[None], length, axis=0)
    T[:, 0, 3] = np.arange(length)  # the step index, to read slices back
    objects = np.repeat(np.eye(4)[None], length + 1, axis=0)
    objects[:, 1, 3] = np.arange(length + 1)
    return SourceDemo(T, pose([-1.0, 0.0, 0.0]), np.arange(length, dtype=float), np.asarray(ends), {"box": objects})


def test_term_offsets_are_drawn_in_range_and_the_last_end_is_the_demos_end():
    sources = (source_demo([30, 80, 150], 200), source_demo([40, 100, 170], 180))
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(200):
        ends = draw_ends(sources, (10, 20), rng)
        for s, e in zip(sources, ends):
            offsets = e[:-1] - s.ends[:-1]
            assert ((offsets >= 10) & (offsets <= 20)).all()
            seen.update(offsets.tolist())
            assert e[-1] == len(s.tcp_cmd) - 1
    assert seen == set(range(10, 21))  # every offset of the range occurs, none outside it
    # an offset that would reach past the next subtask's end is clamped so every segment keeps a step
    tight = (source_demo([30, 35, 60], 61),)
    ends = draw_ends(tight, (10, 20), np.random.default_rng(1))
    assert ends[0, 0] == 34 and ends[0, 1] > ends[0, 0]


def test_contiguous_segments_tile_the_source_demo(skills):
    spec = load_spec("storage_box_t0")
    library = load_library(skills["storage_box_t0"], spec)
    assert len(library.sources) == 1 + max(s.demo for s in library.skills)
    ends = draw_ends(library.sources, (10, 20), np.random.default_rng(0))
    for demo, source in enumerate(library.sources):
        pieces = [contiguous_skill(library, demo, k, ends) for k in range(len(spec.subtasks))]
        # the first segment starts at the tcp measured before the first action ...
        np.testing.assert_allclose(pieces[0].T_W_O @ pieces[0].T_O_E[0], source.tcp_pose0, atol=1e-9)
        # ... and together they are the whole demo, in order, each in its object's frame at its start
        world = np.concatenate([p.T_W_O @ p.T_O_E for p in pieces])[1:]
        np.testing.assert_allclose(world, source.tcp_cmd, atol=1e-9)
        assert len(np.concatenate([p.gripper for p in pieces])) == len(source.tcp_cmd) + 1
        for k, piece in enumerate(pieces):
            start = ends[demo, k - 1] + 1 if k else 0
            np.testing.assert_allclose(piece.T_W_O, source.object_poses[piece.object][start])


class Spy:
    """Records every ``track`` call of the clipped-delta executor: (number of targets, noise)."""

    calls: list = []

    def __init__(self, monkeypatch):
        original = ClippedDeltaExecutor.track
        Spy.calls = []

        def track(driver, targets, gripper, noise=None):
            Spy.calls.append((len(targets), None if noise is None else np.array(noise)))
            return original(driver, targets, gripper, noise)

        monkeypatch.setattr(ClippedDeltaExecutor, "track", track)


def spied_mouse_attempt(skills, monkeypatch, options):
    """One mouse-placement attempt (seed 0) with ``options`` under the ``Spy``: (outcome, episode, the
    transitions' track calls, the segments' track calls)."""
    spec = load_spec("mouse_placement")
    Spy(monkeypatch)
    attempter = Attempter(spec, load_library(skills["mouse_placement"], spec), options)
    try:
        outcome, episode = attempter.run(0, 0)
    finally:
        attempter.close()
    return outcome, episode, Spy.calls[0::2], Spy.calls[1::2]


def test_mimicgen_noise_is_in_segments_only_with_its_magnitude_and_commands_stay_within_the_clip(skills, monkeypatch):
    spec, options = load_spec("mouse_placement"), METHODS["mimicgen"]
    outcome, episode, transitions, segments = spied_mouse_attempt(skills, monkeypatch, options)
    assert outcome.reason != "ik"
    assert len(transitions) == len(spec.subtasks)
    assert all(n == options.interpolation_steps and noise is None for n, noise in transitions)
    noise = np.concatenate([s for _, s in segments])
    assert noise.shape[1] == 6 and len(noise) > 100
    assert noise.std() == pytest.approx(options.action_noise, rel=0.1)  # 0.05 of the clip: 2.5 mm, 0.025 rad
    assert abs(noise.mean()) < 0.01
    assert outcome.success, outcome.detail
    rec = episode.recording
    for measured, commanded in zip(rec.tcp_pose[:-1], rec.tcp_cmd):
        T_now, T_cmd = (pose_from_pq(p) for p in (measured, commanded))
        assert np.abs(T_cmd[:3, 3] - T_now[:3, 3]).max() <= POS_CLIP + 1e-5
        assert np.abs(Rotation.from_matrix(T_cmd[:3, :3] @ T_now[:3, :3].T).as_rotvec()).max() <= ROT_CLIP + 1e-4


def test_noise_in_transitions_puts_it_on_our_free_space_approach_too(skills, monkeypatch):
    spec = load_spec("mouse_placement")
    options = method_options("autotrialgen", executor="clipped_delta", action_noise=0.05, noise_in_transitions=True)
    outcome, _, transitions, segments = spied_mouse_attempt(skills, monkeypatch, options)
    assert outcome.success, outcome.detail
    assert len(transitions) == len(spec.subtasks)
    for n, noise in transitions + segments:
        assert noise is not None and noise.shape == (n, 6)
    noise = np.concatenate([s for _, s in transitions])
    assert len(noise) > 50 and noise.std() == pytest.approx(options.action_noise, rel=0.15)


def test_noise_on_the_approach_only_leaves_the_segments_as_the_source_did_them(skills, monkeypatch):
    options = method_options(
        "autotrialgen", executor="clipped_delta", action_noise=0.05, noise_in_transitions=True, noise_in_segments=False
    )
    outcome, _, transitions, segments = spied_mouse_attempt(skills, monkeypatch, options)
    assert outcome.success, outcome.detail
    assert segments and all(noise is None for _, noise in segments)
    noise = np.concatenate([s for _, s in transitions])
    assert len(noise) > 50 and noise.std() == pytest.approx(options.action_noise, rel=0.15)


def pose_from_pq(pq):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(pq[3:7], scalar_first=True).as_matrix()
    T[:3, 3] = pq[:3]
    return T


def test_select_once_uses_one_source_demo_for_every_subtask_and_the_executor_never_fails_as_ik(skills, tmp_path):
    stats = generate(
        GenerateConfig(
            "mouse_placement",
            method="mimicgen",
            num=6,
            max_attempts=6,
            skills=skills["mouse_placement"],
            out=tmp_path,
            progress=False,
        )
    )
    assert "ik" not in stats["failures"]
    outcomes = [json.loads(f.read_text()) for f in sorted((tmp_path / "attempts").glob("*.json"))]
    assert len(outcomes) == 6
    demos = [{key.split("_")[0] for key in o["skills"]} for o in outcomes]
    assert all(len(d) == 1 for d in demos) and len(set.union(*demos)) > 1  # one demo per episode, not always the same
    assert all(len(o["skills"]) == 2 for o in outcomes if o["success"])


def test_a_methods_run_is_the_same_for_any_worker_count(skills, tmp_path):
    from tests.generate.test_runner import assert_same_run

    runs = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        generate(
            GenerateConfig(
                "button_pressing",
                method="mimicgen",
                num=3,
                seed=5,
                workers=workers,
                skills=skills["button_pressing"],
                out=out,
                progress=False,
            )
        )
        runs.append(out)
    assert_same_run(*runs)


def test_methods_are_named_bundles_whose_parts_mix():
    assert METHODS["autotrialgen"] == method_options("autotrialgen")
    mg = method_options("mimicgen", strategy="weighted", action_noise=None)
    assert mg.strategy == "weighted" and mg.action_noise == 0.05 and mg.executor == "clipped_delta"
    cell = mixed("autotrialgen", "mimicgen")  # our selection in MimicGen's pipeline
    assert (cell.strategy, cell.select_per_subtask, cell.transition, cell.executor) == (
        "weighted",
        True,
        "interpolate",
        "clipped_delta",
    )
    with pytest.raises(ValueError, match="unknown method"):
        method_options("no_such_method")


def test_a_library_without_the_whole_source_demos_is_one_line_for_contiguous_segments(skills, tmp_path):
    import shutil
    import subprocess
    import sys

    folder = tmp_path / "old_skills"
    shutil.copytree(skills["button_pressing"], folder)
    (folder / "source_demos.npz").unlink()
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "atg_maniskill.cli",
            "generate",
            "button_pressing",
            "--method",
            "mimicgen",
            "--num",
            "1",
            "--skills",
            str(folder),
            "--out",
            str(tmp_path / "run"),
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2, out.stderr[-2000:]
    line = out.stderr.strip().splitlines()[-1]
    assert (
        line.startswith(f"error: {folder}: contiguous segments need the whole source demos") and "atg decompose" in line
    )
    # our own method does not need them
    stats = generate(
        GenerateConfig("button_pressing", num=1, max_attempts=1, skills=folder, out=tmp_path / "ours", progress=False)
    )
    assert stats["attempts"] == 1
