"""Generation runs end to end: determinism across workers and Ray, resume after kill -9, worker
crashes, replay with ManiSkill's tool, and clear errors."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest

from atg_maniskill.generate.config import GenerateConfig
from atg_maniskill.generate.runner import generate

TASK = "button_pressing"
NUM = 4


def atg(*args, env=None, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "atg_maniskill.cli", *map(str, args)], capture_output=True, text=True, env=env, cwd=cwd
    )


def episodes(folder):
    """(attempt indices, actions per episode) of a run's dataset."""
    meta = json.loads((folder / "trajectory.json").read_text())["episodes"]
    with h5py.File(folder / "trajectory.h5", "r") as f:
        actions = [f[f"traj_{e['episode_id']}"]["actions"][()] for e in meta]
    return [e["attempt"] for e in meta], actions


def assert_same_run(a, b):
    (ia, xa), (ib, xb) = episodes(a), episodes(b)
    assert ia == ib
    for u, v in zip(xa, xb):
        np.testing.assert_array_equal(u, v)
    sa, sb = (json.loads((f / "stats.json").read_text()) for f in (a, b))
    for key in ("attempts", "successes", "failures", "smoothness_deg_s", "sim_steps", "skills_used"):
        assert sa[key] == sb[key], key


@pytest.fixture(scope="module")
def reference(skills, tmp_path_factory):
    """One uninterrupted single-worker run: the ground truth the other runs must equal."""
    out = tmp_path_factory.mktemp("reference")
    stats = generate(GenerateConfig(TASK, num=NUM, seed=3, skills=skills[TASK], out=out, progress=False))
    return out, stats


def test_a_run_keeps_num_successes_with_stats(reference):
    out, stats = reference
    assert stats["successes"] == NUM and stats["attempts"] >= NUM
    assert stats["success_rate"] == pytest.approx(NUM / stats["attempts"])
    assert sum(stats["failures"].values()) == stats["attempts"] - NUM
    assert stats["smoothness_deg_s"] > 0 and stats["sim_steps"] > 0 and stats["wall_s"] > 0
    attempts, actions = episodes(out)
    assert attempts == sorted(attempts) and len(set(attempts)) == NUM
    meta = json.loads((out / "trajectory.json").read_text())["episodes"]
    assert all(e["episode_seed"] == 3 + e["attempt"] and e["success"] for e in meta)
    assert all(len(e["skills"]) == 1 and e["skills"][0].endswith("_sub0") for e in meta)
    with h5py.File(out / "trajectory.h5", "r") as f:
        g = f["traj_0"]
        T = len(g["actions"])
        assert g["atg/tcp_cmd"].shape == (T, 7) and g["atg/qpos"].shape == (T + 1, 8)
        assert g["atg/object_poses/button"].shape == (T + 1, 7) and g["success"][-1]


def test_two_workers_give_the_same_episodes(reference, skills, tmp_path):
    generate(GenerateConfig(TASK, num=NUM, seed=3, workers=2, skills=skills[TASK], out=tmp_path, progress=False))
    assert_same_run(reference[0], tmp_path)


def test_a_finished_run_is_not_redone_and_a_larger_one_extends_it(reference, skills, tmp_path):
    shutil.copytree(reference[0], tmp_path, dirs_exist_ok=True)
    before = {f.name: f.stat().st_mtime_ns for f in (tmp_path / "attempts").iterdir()}
    stats = generate(GenerateConfig(TASK, num=NUM, seed=3, skills=skills[TASK], out=tmp_path, progress=False))
    assert stats == reference[1]
    assert {f.name: f.stat().st_mtime_ns for f in (tmp_path / "attempts").iterdir()} == before
    bigger = generate(GenerateConfig(TASK, num=NUM + 1, seed=3, skills=skills[TASK], out=tmp_path, progress=False))
    attempts, _ = episodes(tmp_path)
    assert bigger["successes"] == NUM + 1 and attempts[:NUM] == episodes(reference[0])[0]


def test_kill_9_mid_run_then_the_same_command_resumes_without_loss_or_duplicates(reference, skills, tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "atg_maniskill.cli",
        "generate",
        TASK,
        "--num",
        NUM,
        "--seed",
        3,
        "--skills",
        skills[TASK],
        "--out",
        tmp_path,
        "--no-progress",
    ]
    proc = subprocess.Popen(
        list(map(str, cmd)), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    deadline = time.time() + 120
    while len(list((tmp_path / "attempts").glob("*.json"))) < 2 and time.time() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    committed = len(list((tmp_path / "attempts").glob("*.json")))
    assert 2 <= committed and not (tmp_path / "stats.json").exists()
    out = subprocess.run(list(map(str, cmd)), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert_same_run(reference[0], tmp_path)


def test_a_crashing_worker_costs_one_attempt_and_is_replaced(skills, tmp_path):
    env = dict(os.environ, ATG_CRASH_AT="1")
    out = atg(
        "generate",
        TASK,
        "--num",
        3,
        "--seed",
        3,
        "--workers",
        2,
        "--skills",
        skills[TASK],
        "--out",
        tmp_path,
        "--no-progress",
        env=env,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["successes"] == 3 and stats["failures"].get("crash") == 1
    outcome = json.loads((tmp_path / "attempts" / "000001.json").read_text())
    assert outcome["reason"] == "crash" and "-11" in outcome["detail"]  # SIGSEGV
    assert 1 not in episodes(tmp_path)[0]


@pytest.mark.slow  # over two minutes; a harness job on Ray (tests/harness/test_backends.py) runs by default
def test_ray_backend_gives_the_same_episodes(reference, skills, ray_cluster, tmp_path):
    address, env = ray_cluster
    out = atg(
        "generate",
        TASK,
        "--num",
        NUM,
        "--seed",
        3,
        "--workers",
        2,
        "--skills",
        skills[TASK],
        "--out",
        tmp_path,
        "--no-progress",
        "--ray-address",
        address,
        env=env,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert_same_run(reference[0], tmp_path)
    assert json.loads((tmp_path / "stats.json").read_text())["backend"] == "ray"


def test_generated_episodes_replay_with_maniskills_tool_and_succeed(reference, tmp_path):
    shutil.copy(reference[0] / "trajectory.h5", tmp_path)
    shutil.copy(reference[0] / "trajectory.json", tmp_path)
    out = atg("replay", "--traj-path", tmp_path / "trajectory.h5", "--use-first-env-state", "--save-traj", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    replayed = json.loads(next(tmp_path.glob("trajectory.state.pd_joint_pos.*.json")).read_text())["episodes"]
    assert len(replayed) == NUM and all(e["success"] for e in replayed)


@pytest.mark.parametrize(
    "args, code, message",
    [
        (["--num", "0"], 2, "error: --num must be at least 1, got 0"),
        (["--skills", "/nonexistent"], 2, "error: no skill library in /nonexistent"),
        (["--protective-stop", "1.5"], 2, "error: --protective-stop is a fraction of P_max below 1, got 1.5"),
    ],
)
def test_bad_input_is_one_clear_error(args, code, message, tmp_path, capsys):
    from atg_maniskill.cli import main

    assert main(["generate", TASK, "--out", str(tmp_path), *args]) == code  # in process: no 7 s interpreter start
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1].startswith(message)
    assert "Traceback" not in err


def test_an_output_folder_of_another_run_is_refused(reference, skills, tmp_path):
    shutil.copytree(reference[0], tmp_path, dirs_exist_ok=True)
    out = atg("generate", TASK, "--num", NUM, "--seed", 4, "--skills", skills[TASK], "--out", tmp_path)
    assert out.returncode == 2 and "holds a run with other settings (seed differ)" in out.stderr


def test_videos_show_every_recorded_state(reference, tmp_path):
    import imageio.v3 as iio

    from atg_maniskill.generate.video import render_videos

    for name in ("trajectory.h5", "trajectory.json"):
        shutil.copy(reference[0] / name, tmp_path)
    [video] = render_videos(tmp_path, 1)
    frames = np.stack(list(iio.imiter(video)))
    with h5py.File(tmp_path / "trajectory.h5", "r") as f:
        assert len(frames) == len(f["traj_0"]["actions"]) + 1
    assert frames.std() > 10  # a rendered scene, not a blank image


def test_a_damaged_run_folder_heals_into_the_undamaged_dataset(reference, skills, tmp_path, caplog):
    """A torn outcome json, a truncated episode and a stray file: named, set aside, redone."""
    shutil.copytree(reference[0], tmp_path, dirs_exist_ok=True)
    successes = sorted(
        int(p.stem) for p in (tmp_path / "attempts").glob("*.json") if json.loads(p.read_text())["success"]
    )
    torn, truncated = (tmp_path / "attempts" / f"{i:06d}.json" for i in successes[:2])
    torn.write_text(torn.read_text()[:40])
    h5 = tmp_path / "attempts" / truncated.stem / "trajectory.h5"
    h5.write_bytes(h5.read_bytes()[:2000])
    (tmp_path / "attempts" / "notes.json").write_text("mine")
    stats = generate(GenerateConfig(TASK, num=NUM, seed=3, skills=skills[TASK], out=tmp_path, progress=False))
    assert stats["successes"] == NUM
    assert f"{torn}: torn" in caplog.text and f"{h5}: unreadable" in caplog.text
    assert "notes.json: not an attempt of this run" in caplog.text
    damaged = sorted(p.name for p in (tmp_path / "attempts" / ".damaged").iterdir())
    assert damaged == [f"{torn.stem}.0", f"{truncated.stem}.0"]
    assert (tmp_path / "attempts" / ".damaged" / f"{truncated.stem}.0" / "episode" / "trajectory.h5").is_file()
    assert_same_run(tmp_path, reference[0])


def test_generate_prints_the_folder_it_wrote(skills, tmp_path):
    out = atg("generate", TASK, "--num", 1, "--skills", skills[TASK], "--no-progress", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    written = Path(out.stdout.strip().splitlines()[-1].rsplit("written to ", 1)[1])
    assert written == Path(f"runs/{TASK}/weighted") and (tmp_path / written / "trajectory.h5").is_file()


def test_what_follows_success_is_recorded_when_asked(skills, generated, tmp_path):
    """With a hold and a rise after success, each demo is its default self up to its first successful
    step, then the hold (pose and gripper kept) and the rise, and stats count the demos still placed."""
    from atg_maniskill.demos.dataset_reader import read_dataset

    task, hold, rise = "mouse_placement", 6, 0.05
    out = tmp_path / "after"
    stats = generate(
        GenerateConfig(
            task,
            num=2,
            seed=0,
            skills=skills[task],
            out=out,
            hold_after_success=hold,
            retreat_after_success_m=rise,
            progress=False,
        )
    )
    _, plain = read_dataset(generated[task])
    _, after = read_dataset(out)
    assert "held_after_success" not in json.loads((generated[task] / "stats.json").read_text())
    assert 0 <= stats["held_after_success"] <= 2
    for a, b in zip(plain, after):
        T = len(a["actions"])
        np.testing.assert_array_equal(b["actions"][:T], a["actions"])
        assert len(b["actions"]) > T + hold  # the rise takes steps too
        np.testing.assert_allclose(b["tcp_cmd"][T : T + hold], np.repeat(a["tcp_cmd"][-1:], hold, axis=0))
        assert set(b["gripper_cmd"][T:]) == {a["gripper_cmd"][-1]}
        np.testing.assert_allclose(b["tcp_cmd"][-1, 2] - a["tcp_cmd"][-1, 2], rise, atol=1e-4)
        np.testing.assert_allclose(b["tcp_cmd"][-1, :2], a["tcp_cmd"][-1, :2], atol=1e-6)


def test_the_protective_stop_fails_attempts_near_a_singularity_and_only_those(reference, skills, tmp_path):
    """Below every configuration the run visits, the stop changes nothing; above them all, every
    attempt stops as ``singular``."""
    from atg_maniskill.agents import kinematics as kin
    from atg_maniskill.demos.dataset_reader import read_dataset

    _, demos = read_dataset(reference[0])
    lowest = min(kin.manipulability(np.asarray(d["qpos"])[:, :6].astype(np.float64)).min() for d in demos)
    below = GenerateConfig(TASK, num=NUM, seed=3, skills=skills[TASK], out=tmp_path / "below", progress=False)
    generate(replace(below, protective_stop=0.5 * lowest / kin.MANIPULABILITY_MAX))
    assert_same_run(reference[0], tmp_path / "below")
    above = replace(below, out=tmp_path / "above", max_attempts=2, protective_stop=0.99)
    stats = generate(above)
    assert stats["successes"] == 0 and stats["failures"] == {"singular": 2}


def test_a_wide_layout_run_says_so_in_its_dataset(skills, generated, tmp_path):
    """--layout wide reaches the attempts' env and is named in the dataset's env kwargs, so a reset with
    an episode's reset kwargs rebuilds its layout; a default run's kwargs stay what they always were."""
    import gymnasium as gym

    task = "mouse_placement"
    config = GenerateConfig(task, num=1, seed=0, skills=skills[task], out=tmp_path, layout="wide", progress=False)
    assert generate(config)["options"]["layout"] == "wide"
    info = json.loads((tmp_path / "trajectory.json").read_text())
    assert info["env_info"]["env_kwargs"]["layout"] == "wide"
    default = json.loads((generated[task] / "trajectory.json").read_text())["env_info"]["env_kwargs"]
    assert "layout" not in default
    episode = info["episodes"][0]
    env = gym.make(info["env_info"]["env_id"], **dict(info["env_info"]["env_kwargs"], obs_mode="none"))
    env.reset(**episode["reset_kwargs"])
    with h5py.File(tmp_path / "trajectory.h5", "r") as f:
        first = f[f"traj_{episode['episode_id']}"]["env_states"]["actors"]["mouse"][0, :3]
    np.testing.assert_allclose(env.unwrapped.objects["mouse"].pose.raw_pose[0, :3].numpy(), first, atol=1e-5)
    env.close()
