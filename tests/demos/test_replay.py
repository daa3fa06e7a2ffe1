"""Our datasets replay exactly in ManiSkill's own replay tool, through ``atg replay``: generated demos
with dynamics randomization at 100 %, old-format json repaired, saved files checked one to one
against their sources, and ManiSkill's stale recording buffer caught."""

import json
import shutil

import h5py
import numpy as np
import pytest
from mani_skill.trajectory import replay_trajectory

from atg_maniskill.cli import main as atg
from atg_maniskill.demos.dataset import DATASET_FORMAT
from atg_maniskill.demos.replay import CUT_PREFIX, ReplayMismatchError, check_replayed, replay
from atg_maniskill.generate.config import GenerateConfig
from atg_maniskill.generate.runner import generate

TASK = "mouse_placement"
NUM = 20


@pytest.fixture(scope="module")
def generated(skills, tmp_path_factory):
    """NUM generated mouse placements with per-attempt friction and mass (the default)."""
    out = tmp_path_factory.mktemp("generated")
    stats = generate(GenerateConfig(TASK, num=NUM, seed=0, workers=2, skills=skills[TASK], out=out, progress=False))
    assert stats["successes"] == NUM and stats["options"]["randomize_dynamics"]
    return out


def copy_dataset(folder, dest):
    for name in ("trajectory.h5", "trajectory.json"):
        shutil.copy(folder / name, dest)
    return dest / "trajectory.h5"


def saved_against_source(source_h5, output_h5):
    """Per saved episode: (its actions equal its source's, its first state equals the source's)."""
    src_meta = json.loads(source_h5.with_suffix(".json").read_text())["episodes"]
    out_meta = json.loads(output_h5.with_suffix(".json").read_text())["episodes"]
    assert [e["episode_seed"] for e in out_meta] == [e["episode_seed"] for e in src_meta]
    with h5py.File(source_h5) as src, h5py.File(output_h5) as out:
        for s, o in zip(src_meta, out_meta):
            a, b = src[f"traj_{s['episode_id']}"], out[f"traj_{o['episode_id']}"]
            np.testing.assert_array_equal(a["actions"][()], b["actions"][()])
            for kind in a["env_states"]:
                for name in a["env_states"][kind]:
                    np.testing.assert_allclose(
                        b["env_states"][kind][name][0], a["env_states"][kind][name][0], atol=1e-6
                    )


def test_generated_episodes_record_the_rebuild_and_replay_at_100_percent(generated, tmp_path):
    info = json.loads((generated / "trajectory.json").read_text())
    assert info["atg_format"] == DATASET_FORMAT
    assert all(e["reset_kwargs"]["options"] == {"reconfigure": True} for e in info["episodes"])
    source = copy_dataset(generated, tmp_path)
    assert atg(["replay", "--traj-path", str(source), "-o", "state", "--save-traj"]) == 0
    output = tmp_path / "trajectory.state.pd_joint_pos.physx_cpu.h5"
    report = json.loads(output.with_suffix(".replay.json").read_text())
    assert report["saved"] == report["replayed"] == NUM and report["repaired"] == {}
    assert all(e["success"] for e in report["episodes"])
    saved_against_source(source, output)


def test_an_old_format_json_is_repaired_with_a_note_and_replays_at_100_percent(generated, tmp_path, caplog):
    source = copy_dataset(generated, tmp_path)
    info = json.loads(source.with_suffix(".json").read_text())
    del info["atg_format"]
    info["episodes"] = info["episodes"][:10]
    for e in info["episodes"]:
        e["reset_kwargs"]["options"] = {}
    source.with_suffix(".json").write_text(json.dumps(info))
    report = replay(["--traj-path", str(source), "--save-traj"])
    assert "older dataset format" in caplog.text and "to 10 of 10 episodes" in caplog.text
    repaired = json.loads(source.with_suffix(".json").read_text())
    assert all(e["reset_kwargs"]["options"] == {"reconfigure": True} for e in repaired["episodes"])
    assert report["saved"] == 10
    saved_against_source(source, tmp_path / "trajectory.state.pd_joint_pos.physx_cpu.h5")


def test_a_trajectory_saved_after_a_failed_replay_is_cut_back_to_its_own_steps(generated, tmp_path):
    """ManiSkill 3.0.1 keeps a failed replay's steps in its buffer when the next reset does not
    rebuild: the next saved trajectory begins with them. Run the tool itself on an old-format file
    whose first episode cannot succeed, and check that the saved file is repaired."""
    source = copy_dataset(generated, tmp_path)
    info = json.loads(source.with_suffix(".json").read_text())
    info["episodes"] = info["episodes"][:2]
    for e in info["episodes"]:
        e["reset_kwargs"]["options"] = {}  # no rebuild, as format 1 had it
    source.with_suffix(".json").write_text(json.dumps(info))
    with h5py.File(source, "r+") as f:  # episode 0 holds the robot still: it never places the mouse
        actions = f["traj_0/actions"]
        actions[...] = np.repeat(actions[:1], len(actions), axis=0)
    replay_trajectory.main(replay_trajectory.parse_args(["--traj-path", str(source), "--save-traj"]))
    output = tmp_path / "trajectory.state.pd_joint_pos.physx_cpu.h5"
    with h5py.File(output) as f:
        polluted = len(f["traj_0/actions"])
    with h5py.File(source) as f:
        own = len(f["traj_1/actions"])
    assert polluted > own, "the upstream bug is gone: this test and the repair can go"
    check = check_replayed(source, output, same_actions=True)
    assert check.saved == [1] and check.repaired == {1: [CUT_PREFIX]} and check.dropped == []
    with h5py.File(output) as f:
        assert len(f["traj_0/actions"]) == own and len(f["traj_0/env_states/actors/mouse"]) == own + 1
    assert json.loads(output.with_suffix(".json").read_text())["episodes"][0]["elapsed_steps"] == own
    info["episodes"] = info["episodes"][1:]
    source.with_suffix(".json").write_text(json.dumps(info))
    saved_against_source(source, output)


def test_a_saved_trajectory_that_matches_no_source_is_dropped_and_the_command_fails(generated, tmp_path, monkeypatch):
    source = copy_dataset(generated, tmp_path)
    info = json.loads(source.with_suffix(".json").read_text())
    info["episodes"] = info["episodes"][:3]
    source.with_suffix(".json").write_text(json.dumps(info))
    output = tmp_path / "trajectory.state.pd_joint_pos.physx_cpu.h5"
    tool = replay_trajectory.main

    def tool_saving_a_wrong_episode(args):
        tool(args)
        with h5py.File(output, "r+") as f:
            f["traj_1/actions"][0] += 0.01

    monkeypatch.setattr(replay_trajectory, "main", tool_saving_a_wrong_episode)
    with pytest.raises(ReplayMismatchError, match="1 saved trajectories match no source episode"):
        replay(["--traj-path", str(source), "--save-traj"])
    with h5py.File(output) as f:
        assert sorted(f) == ["traj_0", "traj_1"]
    assert [e["episode_seed"] for e in json.loads(output.with_suffix(".json").read_text())["episodes"]] == [
        info["episodes"][0]["episode_seed"],
        info["episodes"][2]["episode_seed"],
    ]
    report = json.loads(output.with_suffix(".replay.json").read_text())
    assert [e["success"] for e in report["episodes"]] == [True, False, True]


def test_a_missing_trajectory_is_one_clear_error(tmp_path, capsys):
    assert atg(["replay", "--traj-path", str(tmp_path / "missing.h5")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"error: {tmp_path / 'missing.h5'}: no trajectory file with its .json beside it (ManiSkill's format)"
    ]
