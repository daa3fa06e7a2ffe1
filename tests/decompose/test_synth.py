"""Offline decomposition: boundaries recovered on source and unseen demos, and the skill library's frames."""

import json

import numpy as np
import pytest

from atg_maniskill.decompose.pipeline import segment_demos
from atg_maniskill.decompose.synth import load_demo_states
from atg_maniskill.demos.collect import collect_retargeted
from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.envs.spec import load_spec, task_names
from atg_maniskill.geometry import pose_to_matrix

TASKS = task_names()
LARGE_STORAGE = ("storage_box_t1", "storage_box_t2")
"""T0 with 7 and 10 objects: T0 covers the storage box in the default run, these two in the slow one."""
TOLERANCE = 3  # control steps


def _assert_close(found: list[list[int]], truth: list[list[int]], what: str):
    for i, (f, t) in enumerate(zip(found, truth)):
        assert np.abs(np.array(f) - np.array(t)).max() <= TOLERANCE, f"{what} demo {i}: found {f}, truth {t}"


@pytest.mark.parametrize(
    # tea's three subtasks take 40 s idle, T1's and T2's longer: make test-slow; T0's four stay by default
    "task",
    [t if t not in (*LARGE_STORAGE, "tea_pouring") else pytest.param(t, marks=pytest.mark.slow) for t in TASKS],
)
def test_synth_recovers_the_recorded_boundaries_on_source_demos(source, skills, task):
    segmentation = json.loads((skills[task] / "segmentation.json").read_text())
    info = json.loads((source[task] / "trajectory.json").read_text())
    assert segmentation["backend"] == "synth"
    found = [d["subtask_ends"] for d in segmentation["demos"]]
    _assert_close(found, [e["subtask_ends"] for e in info["episodes"]], task)
    for d in segmentation["demos"]:  # free space, then the object-centric part, for every subtask
        for k, (start, end) in enumerate(zip(d["object_centric_starts"], d["subtask_ends"])):
            assert d["free_space"][k][0] <= start <= end


def _unseen(task, num, tmp_path):
    episodes, _ = collect_retargeted(task, num=num, seed=123, out=tmp_path, progress=False)
    assert len(episodes) >= num // 2
    return [ep.subtask_ends for ep in episodes]


@pytest.mark.parametrize("task", [t for t in TASKS if load_spec(t).horizon == "short"])
def test_synth_discriminators_segment_unseen_demos(skills, task, tmp_path):
    truth = _unseen(task, 5, tmp_path)
    code = (skills[task] / "discriminators.py").read_text()
    found = [s.ends for s in segment_demos(code, load_spec(task), load_demo_states(tmp_path))]
    _assert_close(found, truth, f"{task} unseen")


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_synth_discriminators_segment_20_unseen_demos(skills, task, tmp_path):
    truth = _unseen(task, 20, tmp_path)
    code = (skills[task] / "discriminators.py").read_text()
    found = [s.ends for s in segment_demos(code, load_spec(task), load_demo_states(tmp_path))]
    _assert_close(found, truth, f"{task} unseen")


@pytest.mark.parametrize(
    "task", [t if t not in LARGE_STORAGE else pytest.param(t, marks=pytest.mark.slow) for t in TASKS]
)
def test_skill_library_reapplied_reproduces_the_demo(source, skills, task):
    library = json.loads((skills[task] / "library.json").read_text())
    arrays = np.load(skills[task] / "library.npz")
    _, episodes = read_dataset(source[task])
    spec = load_spec(task)
    assert len(library["skills"]) == len(episodes) * len(spec.subtasks)
    for skill in library["skills"]:
        ep = episodes[skill["demo"]]
        T_W_O = pose_to_matrix(ep["object_poses"][skill["object"]][skill["start"]])
        np.testing.assert_allclose(arrays[f"{skill['arrays']}_T_W_O"], T_W_O, atol=1e-12)
        T_W_E = T_W_O @ arrays[f"{skill['arrays']}_T_O_E"]
        expected = np.stack([pose_to_matrix(p) for p in ep["tcp_cmd"][skill["start"] : skill["end"] + 1]])
        np.testing.assert_allclose(T_W_E, expected, atol=1e-6)
        np.testing.assert_allclose(skill["initiation"], arrays[f"{skill['arrays']}_T_O_E"][0], atol=1e-6)
        assert skill["object"] == spec.subtasks[skill["subtask"]].object
