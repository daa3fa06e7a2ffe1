"""Every reader of a user-given file, fed broken and hostile files: zero-byte, truncated, random bytes,
wrong schema, NaN-laden, wrong units, oversized, and payloads that would run code. Each case must
raise our exception for that kind of input (one line naming the file) and leave the files as they
were; at the CLI, one line and exit status 2. docs/reliability.md lists the cases.

The default run is a fixed set of cases; ``-m slow`` adds a randomized sweep of truncations and
byte flips."""

from __future__ import annotations

import json
import os
import re
import shutil
import struct
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from atg_maniskill.cli import main as atg
from atg_maniskill.demos.dataset import DatasetError
from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.demos.replay import ReplayError, replay
from atg_maniskill.demos.teleop_log import LogError, log_from_dataset, read_log, write_log
from atg_maniskill.envs.spec import SpecError, load_spec, load_spec_file
from atg_maniskill.generate.selection_report import SelectionReportError, load_selections
from atg_maniskill.generate.skills import LibraryError, load_library
from atg_maniskill.generate.store import RunConfigError, RunStore
from atg_maniskill.inputs import EXIT_BAD_INPUT
from atg_maniskill.policy.checkpoint import CheckpointError, load_checkpoint

TASK = "button_pressing"
SPEC = load_spec(TASK)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(Path(folder).rglob("*")) if p.is_file()}


def raises_unchanged(error, message, fn, folder):
    """``fn()`` raises ``error`` with ``message``, one line naming a file in ``folder``, and ``folder`` is unchanged."""
    before = snapshot(folder)
    with pytest.raises(error, match=message) as caught:
        fn()
    text = str(caught.value)
    assert type(caught.value) is error and "\n" not in text and str(folder) in text, text
    assert snapshot(folder) == before


def truncate(path: Path, fraction: float) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])


def random_bytes(path: Path, n: int = 4096) -> None:
    path.write_bytes(np.random.default_rng(7).bytes(n))


def sparse(path: Path, size: int) -> None:
    """A file of ``size`` bytes that takes no time or disk to make."""
    with open(path, "wb") as f:
        f.truncate(size)


def edit_json(path: Path, change) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def edit_h5(path: Path, change) -> None:
    with h5py.File(path, "r+") as f:
        change(f)


# --- datasets (atg train, atg decompose, atg replay, every reader of demos) -------------------------


def _nan_actions(f):
    f["traj_0/actions"][0, 0] = np.nan


def _reshape_tcp_cmd(f):
    data = f["traj_0/atg/tcp_cmd"][()]
    del f["traj_0/atg/tcp_cmd"]
    f["traj_0/atg/tcp_cmd"] = data[:, :3]


DATASET_CASES = {
    "h5 zero bytes": (lambda d: (d / "trajectory.h5").write_bytes(b""), "not a readable HDF5 file"),
    "h5 truncated at 10 %": (lambda d: truncate(d / "trajectory.h5", 0.1), "not a readable HDF5 file"),
    "h5 truncated at 60 %": (lambda d: truncate(d / "trajectory.h5", 0.6), "not a readable HDF5 file"),
    "h5 truncated at 99 %": (lambda d: truncate(d / "trajectory.h5", 0.99), "not a readable HDF5 file"),
    "h5 random bytes": (lambda d: random_bytes(d / "trajectory.h5"), "not a readable HDF5 file"),
    "h5 NaN in actions": (lambda d: edit_h5(d / "trajectory.h5", _nan_actions), "actions holds NaN or inf"),
    "h5 tcp_cmd of the wrong shape": (
        lambda d: edit_h5(d / "trajectory.h5", _reshape_tcp_cmd),
        r"atg/tcp_cmd has shape \(\d+, 3\)",
    ),
    "h5 without our extras (a ManiSkill trajectory)": (
        lambda d: edit_h5(d / "trajectory.h5", lambda f: f.__delitem__("traj_0/atg")),
        "no atg/ group, so not a dataset of ours",
    ),
    "h5 lacks an episode the json lists": (
        lambda d: edit_h5(d / "trajectory.h5", lambda f: f.__delitem__("traj_1")),
        "no group traj_1",
    ),
    "json zero bytes": (lambda d: (d / "trajectory.json").write_bytes(b""), "empty file"),
    "json torn": (lambda d: truncate(d / "trajectory.json", 0.5), "torn"),
    "json random bytes": (lambda d: random_bytes(d / "trajectory.json"), "not a text file"),
    "json not an object": (lambda d: (d / "trajectory.json").write_text("[1, 2]"), "expected a JSON object"),
    "json episodes not a list": (
        lambda d: edit_json(d / "trajectory.json", lambda j: j.update(episodes={})),
        "'episodes' is dict, expected list",
    ),
    "json episode lacks its seed": (
        lambda d: edit_json(d / "trajectory.json", lambda j: j["episodes"][1].pop("episode_seed")),
        r"missing the field 'episode_seed' \(episode 1\)",
    ),
    "json NaN": (
        lambda d: (d / "trajectory.json").write_text(
            (d / "trajectory.json").read_text().replace('"episode_seed": 0', '"episode_seed": NaN', 1)
        ),
        "holds NaN",
    ),
    "json 100 MB": (lambda d: sparse(d / "trajectory.json", 100 * 2**20), "100 MiB, more than"),
}
# what `atg export`, `atg train` and `atg replay` all refuse alike (issue 34)
FOREIGN_CASES = {
    "another env's id": (
        lambda d: edit_json(d / "trajectory.json", lambda j: j["env_info"].update(env_id="ATG-MousePlacement-v1")),
        "holds the poses of button, but its env's objects are mouse, mousepad",
    ),
    "an env that is not ours": (
        lambda d: edit_json(d / "trajectory.json", lambda j: j["env_info"].update(env_id="PickCube-v1")),
        "env_id 'PickCube-v1' is not one of ours",
    ),
    "an unknown control mode": (
        lambda d: edit_json(
            d / "trajectory.json", lambda j: j["env_info"]["env_kwargs"].update(control_mode="pd_magic")
        ),
        "control mode pd_magic; datasets of ours record pd_joint_pos",
    ),
    "(T, 3) actions": (
        lambda d: edit_h5(d / "trajectory.h5", lambda f: _replace(f, "traj_0/actions", lambda a: a[:, :3])),
        r"actions have shape \(\d+, 3\), expected \(T, 7\)",
    ),
    "1e30 actions": (
        lambda d: edit_h5(d / "trajectory.h5", lambda f: f["traj_0/actions"].__setitem__((0, 0), 1e30)),
        "an arm joint target of 1e\\+30 rad",
    ),
    "a gripper action of 5": (
        lambda d: edit_h5(d / "trajectory.h5", lambda f: f["traj_0/actions"].__setitem__((0, 6), 5.0)),
        "a gripper action of 5, outside \\[-1, 1\\]",
    ),
    "string actions": (
        lambda d: edit_h5(d / "trajectory.h5", lambda f: _replace(f, "traj_0/actions", lambda a: a.astype("S8"))),
        "actions holds \\|S8 values, not numbers",
    ),
    "a duplicated episode_id": (
        lambda d: edit_json(d / "trajectory.json", lambda j: j["episodes"].append(dict(j["episodes"][0]))),
        "episode_id 0 is listed twice",
    ),
}
DATASET_CASES.update(FOREIGN_CASES)


def _replace(f, name: str, change) -> None:
    data = change(f[name][()])
    del f[name]
    f[name] = data


@pytest.fixture
def dataset(source, tmp_path):
    folder = tmp_path / "dataset"
    shutil.copytree(source[TASK], folder)
    return folder


@pytest.mark.parametrize("case", DATASET_CASES)
def test_a_bad_dataset_is_a_dataset_error(dataset, case):
    damage, message = DATASET_CASES[case]
    damage(dataset)
    raises_unchanged(DatasetError, message, lambda: read_dataset(dataset), dataset)


def test_train_and_decompose_on_a_truncated_dataset_are_one_line_and_write_nothing(dataset, tmp_path, capsys):
    truncate(dataset / "trajectory.h5", 0.5)
    before = snapshot(dataset)
    assert atg(["train", str(dataset), "--out", str(tmp_path / "ckpt"), "--preset", "smoke"]) == EXIT_BAD_INPUT
    assert atg(["decompose", TASK, "--source", str(dataset), "--out", str(tmp_path / "skills")]) == EXIT_BAD_INPUT
    lines = capsys.readouterr().err.strip().splitlines()
    assert [line.split(":")[0] for line in lines[-2:]] == ["error", "error"]
    assert all("trajectory.h5: not a readable HDF5 file" in line for line in lines[-2:])
    assert not (tmp_path / "ckpt").exists() and not (tmp_path / "skills").exists() and snapshot(dataset) == before


@pytest.mark.parametrize("case", FOREIGN_CASES)
def test_export_train_and_replay_refuse_a_foreign_dataset_alike(dataset, tmp_path, capsys, case):
    damage, message = FOREIGN_CASES[case]
    damage(dataset)
    before = snapshot(dataset)
    commands = [
        ["export", str(dataset), "--to", "robomimic", "--out", str(tmp_path / "export")],
        ["train", str(dataset), "--out", str(tmp_path / "ckpt"), "--preset", "smoke", "--iters", "1"],
        ["replay", "--traj-path", str(dataset / "trajectory.h5")],
    ]
    for command in commands:
        assert atg(command) == EXIT_BAD_INPUT, command
        [line] = capsys.readouterr().err.strip().splitlines()
        assert line.startswith(f"error: {dataset}") and re.search(message, line), line
    assert snapshot(dataset) == before
    assert not (tmp_path / "export" / "dataset.hdf5").exists() and not (tmp_path / "ckpt").exists()


def test_replay_of_a_missing_or_torn_dataset_is_one_line(dataset, capsys):
    raises_unchanged(
        ReplayError, "no trajectory file", lambda: replay(["--traj-path", str(dataset / "missing.h5")]), dataset
    )
    truncate(dataset / "trajectory.json", 0.3)
    raises_unchanged(DatasetError, "torn", lambda: replay(["--traj-path", str(dataset / "trajectory.h5")]), dataset)
    assert atg(["replay", "--traj-path", str(dataset / "trajectory.h5")]) == EXIT_BAD_INPUT
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


# --- checkpoints (atg evaluate, the harness) --------------------------------------------------------


def _declare_a_huge_tensor(folder: Path) -> None:
    header = json.dumps({"net.weight": {"dtype": "F32", "shape": [2**28], "data_offsets": [0, 2**30]}}).encode()
    (folder / "policy.safetensors").write_bytes(struct.pack("<Q", len(header)) + header + b"\0" * 64)


def _nan_weights(folder: Path) -> None:
    from safetensors.torch import load_file, save_file

    state = load_file(str(folder / "policy.safetensors"))
    name = next(k for k in state if k.startswith("net."))
    state[name][...] = float("nan")
    save_file(state, str(folder / "policy.safetensors"))


CHECKPOINT_CASES = {
    "weights declare a 1 GB tensor": (_declare_a_huge_tensor, "not a readable safetensors file"),
    "NaN weights": (_nan_weights, "holds NaN or infinite weights"),
    "config 100 MB": (lambda f: sparse(f / "config.json", 100 * 2**20), "more than the 1 MiB"),
    "config names an unknown network": (
        lambda f: edit_json(f / "config.json", lambda c: c["policy"].update(network="huge")),
        "unknown network 'huge'",
    ),
    "config obs_dim not a number": (
        lambda f: edit_json(f / "config.json", lambda c: c.update(obs_dim="27")),
        "'obs_dim' is str, expected int",
    ),
    "config obs_dim 1e8": (
        lambda f: edit_json(f / "config.json", lambda c: c.update(obs_dim=10**8)),
        "config.json: obs_dim is 100000000, outside \\[1, 4096\\]",
    ),
    "config pred_horizon 1e7": (
        lambda f: edit_json(f / "config.json", lambda c: c["policy"].update(pred_horizon=10**7)),
        "config.json: pred_horizon is 10000000, outside \\[1, 256\\]",
    ),
    "config train_timesteps 1e10": (
        lambda f: edit_json(f / "config.json", lambda c: c["policy"].update(train_timesteps=10**10)),
        "config.json: train_timesteps is 10000000000, outside",
    ),
    "config horizons that do not fit": (
        lambda f: edit_json(f / "config.json", lambda c: c["policy"].update(action_horizon=40)),
        "config.json: obs_horizon 2 - 1 \\+ action_horizon 40 is more than pred_horizon",
    ),
    "config zero inference steps": (
        lambda f: edit_json(f / "config.json", lambda c: c["policy"].update(inference_steps=0)),
        "config.json: inference_steps is 0, outside \\[1, 10000\\]",
    ),
    "config a horizon as a float": (
        lambda f: edit_json(f / "config.json", lambda c: c["policy"].update(obs_horizon=2.5)),
        "config.json: policy.obs_horizon is 2.5, expected int",
    ),
    "config a typo field": (
        lambda f: edit_json(f / "config.json", lambda c: c["policy"].update(pred_horizn=16)),
        "unknown field 'pred_horizn' \\(did you mean 'pred_horizon'\\?\\)",
    ),
}


@pytest.mark.parametrize("case", CHECKPOINT_CASES)
def test_a_bad_checkpoint_is_a_checkpoint_error(smoke_checkpoint, tmp_path, case):
    folder = tmp_path / "ckpt"
    shutil.copytree(smoke_checkpoint[0], folder)
    damage, message = CHECKPOINT_CASES[case]
    damage(folder)
    raises_unchanged(CheckpointError, message, lambda: load_checkpoint(folder), folder)


def test_evaluate_on_a_corrupted_checkpoint_is_one_line(smoke_checkpoint, tmp_path, capsys):
    folder = tmp_path / "ckpt"
    shutil.copytree(smoke_checkpoint[0], folder)
    random_bytes(folder / "policy.safetensors")
    before = snapshot(folder)
    assert atg(["evaluate", str(folder), "--episodes", "1"]) == EXIT_BAD_INPUT
    [line] = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"error: {folder / 'policy.safetensors'}: not a readable safetensors file")
    assert snapshot(folder) == before


# --- teleoperation logs (atg import-demos) ----------------------------------------------------------


@pytest.fixture(scope="module")
def teleop_log(source):
    _, episodes = read_dataset(source[TASK])
    return log_from_dataset(episodes[0], list(SPEC.objects), control_freq=20)


class LeavesAFile:
    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return os.system, (f"touch {self.path}",)


def _npz(log, path, **change):
    arrays = dict(
        t=log.t, tcp_pose=log.tcp_pose, gripper=log.gripper, **{f"object.{n}": p for n, p in log.objects.items()}
    )
    arrays.update(change)
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})


def _zip_bomb(path: Path) -> None:
    """An NPZ whose one member unpacks to 300 MiB of zeros (a few hundred KB on disk)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        with z.open("t.npy", "w", force_zip64=True) as f:
            chunk = b"\0" * 2**20
            for _ in range(300):
                f.write(chunk)


LOG_CASES = {
    "npz zero bytes": (lambda log, p: p.write_bytes(b""), "empty file"),
    "npz truncated": (lambda log, p: (_npz(log, p), truncate(p, 0.5)), "not a readable NPZ file"),
    "npz random bytes": (lambda log, p: random_bytes(p), "not a readable NPZ file"),
    "npz holding a pickle": (
        lambda log, p: _npz(log, p, gripper=np.array([LeavesAFile(p.with_name("pwned"))], dtype=object)),
        "not a readable NPZ file",
    ),
    "npz unpacking to 300 MiB": (lambda log, p: _zip_bomb(p), "unpacks to 300 MiB"),
    "npz without tcp_pose": (lambda log, p: _npz(log, p, tcp_pose=None), "missing field"),
    "npz NaN in the tcp": (
        lambda log, p: _npz(log, p, tcp_pose=np.where(np.arange(7) == 0, np.nan, log.tcp_pose)),
        "tcp_pose has NaN or inf",
    ),
    "npz in millimetres": (
        lambda log, p: _npz(log, p, tcp_pose=np.c_[log.tcp_pose[:, :3] * 1000, log.tcp_pose[:, 3:]]),
        "millimetres",
    ),
    "npz unknown object": (lambda log, p: _npz(log, p, **{"object.cat": log.tcp_pose[0]}), "unknown object"),
}
CSV_CASES = {
    "csv zero bytes": (lambda log, p: p.write_bytes(b""), "no data rows"),
    "csv random bytes": (lambda log, p: random_bytes(p), "not a readable CSV text file"),
    "csv missing a column": (
        lambda log, p: (write_log(log, p), p.write_text(p.read_text().replace("qw", "q?", 1))),
        "missing column",
    ),
    "csv non-numeric": (
        lambda log, p: (write_log(log, p), p.write_text(p.read_text().replace("\n0.05,", "\nsoon,", 1))),
        "non-numeric",
    ),
}


@pytest.mark.parametrize("case", {**LOG_CASES, **CSV_CASES})
def test_a_bad_teleop_log_is_a_log_error(teleop_log, tmp_path, case):
    folder = tmp_path / "logs"
    folder.mkdir()
    path = folder / f"log.{case[:3]}"
    damage, message = {**LOG_CASES, **CSV_CASES}[case]
    damage(teleop_log, path)
    raises_unchanged(LogError, message, lambda: read_log(path, SPEC), folder)
    assert not (folder / "pwned").exists()


def test_import_demos_of_an_empty_npz_is_one_line_and_writes_nothing(tmp_path, capsys):
    (tmp_path / "empty.npz").write_bytes(b"")
    assert atg(["import-demos", str(tmp_path / "empty.npz"), "--task", TASK, "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"error: {tmp_path / 'empty.npz'}: empty file"]
    assert not (tmp_path / "out").exists()


# --- skill libraries (atg generate) -----------------------------------------------------------------


def _resave_npz(path: Path, change) -> None:
    with np.load(path) as data:
        arrays = dict(data)
    change(arrays)
    np.savez(path, **arrays)


LIBRARY_CASES = {
    "library.json torn": (lambda d: truncate(d / "library.json", 0.5), "torn"),
    "library.json without skills": (lambda d: (d / "library.json").write_text("{}"), "missing the field 'skills'"),
    "library.json unknown object": (
        lambda d: edit_json(d / "library.json", lambda j: j["skills"][0].update(object="cat")),
        "unknown object 'cat'",
    ),
    "library.json subtask out of range": (
        lambda d: edit_json(d / "library.json", lambda j: j["skills"][0].update(subtask=9)),
        "does not match the subtasks",
    ),
    "library.npz truncated": (lambda d: truncate(d / "library.npz", 0.5), "not a readable NPZ file"),
    "library.npz NaN pose": (
        lambda d: _resave_npz(
            d / "library.npz", lambda a: a[next(k for k in a if k.endswith("T_O_E"))].__setitem__((0, 0, 0), np.nan)
        ),
        "holds NaN or inf",
    ),
    "library.npz missing an array": (
        lambda d: _resave_npz(d / "library.npz", lambda a: a.pop(next(k for k in a if k.endswith("gripper")))),
        "_gripper is missing",
    ),
    "source_demos.npz truncated": (lambda d: truncate(d / "source_demos.npz", 0.5), "not a readable NPZ file"),
    "source_demos.npz NaN pose": (
        lambda d: _resave_npz(d / "source_demos.npz", lambda a: a["demo0_tcp_cmd"].__setitem__((0, 0, 0), np.nan)),
        "holds NaN or inf",
    ),
    "source_demos.npz end beyond the demo": (
        lambda d: _resave_npz(d / "source_demos.npz", lambda a: a.__setitem__("demo0_ends", a["demo0_ends"] + 10**6)),
        "do not increase within its",
    ),
    "source_demos.npz missing a demo's array": (
        lambda d: _resave_npz(d / "source_demos.npz", lambda a: a.pop("demo1_gripper")),
        "demo 1 lacks gripper",
    ),
    "discriminators.py hostile": (
        lambda d: (d / "discriminators.py").write_text(HOSTILE_DISCRIMINATOR.format(d / "pwned")),
        "discriminators.py: refused by the sandbox: line 1: no default arguments",
    ),
    "discriminators.py missing a subtask": (
        lambda d: (d / "discriminators.py").write_text("def subtask_9_x(state):\n    return True\n"),
        "defines no subtask_0_press",
    ),
    "discriminators.py binary": (lambda d: (d / "discriminators.py").write_bytes(b"\xff\xfe" * 10), "not UTF-8"),
    "discriminators.py oversized": (
        lambda d: (d / "discriminators.py").write_text("x = 1\n" * 20_000),
        "more than discriminator code can be",
    ),
}
HOSTILE_DISCRIMINATOR = (
    'def subtask_0_press(state, pwn=np.ma.core.builtins.getattr(np.ma.core.builtins, "_" + "_import_" + "_")'
    '("o" + "s").system("id > {}")):\n    return True\n'
)
"""The escape of issue 34, verbatim: a default argument reaching the real builtins through numpy."""


@pytest.mark.parametrize("case", LIBRARY_CASES)
def test_a_bad_skill_library_is_a_library_error(skills, tmp_path, case):
    folder = tmp_path / "skills"
    shutil.copytree(skills[TASK], folder)
    damage, message = LIBRARY_CASES[case]
    damage(folder)
    raises_unchanged(LibraryError, message, lambda: load_library(folder, SPEC), folder)


def test_generate_with_a_torn_library_is_one_line_and_writes_nothing(skills, tmp_path, capsys):
    folder = tmp_path / "skills"
    shutil.copytree(skills[TASK], folder)
    truncate(folder / "library.json", 0.5)
    assert atg(["generate", TASK, "--num", "1", "--skills", str(folder), "--out", str(tmp_path / "run")]) == 2
    [line] = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"error: {folder / 'library.json'}: torn") and not (tmp_path / "run").exists()


def test_generate_with_the_issue_34_escape_is_refused_and_runs_nothing(skills, tmp_path, capsys):
    folder = tmp_path / "skills"
    shutil.copytree(skills[TASK], folder)
    (folder / "discriminators.py").write_text(HOSTILE_DISCRIMINATOR.format(tmp_path / "F"))
    assert atg(["generate", TASK, "--num", "2", "--skills", str(folder), "--out", str(tmp_path / "run")]) == 2
    [line] = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"error: {folder / 'discriminators.py'}: refused by the sandbox: line 1:")
    assert not (tmp_path / "F").exists() and not (tmp_path / "run").exists()


# --- task specs (gym.make(..., task_spec=...), every command) ---------------------------------------

SPEC_CASES = {
    "spec zero bytes": (lambda p: p.write_text(""), "top level must be a mapping"),
    "spec not YAML": (lambda p: p.write_text("objects: [unclosed"), "not valid YAML"),
    "spec random bytes": (lambda p: random_bytes(p), "not valid YAML"),
    "spec with a tag that runs code": (
        lambda p: p.write_text(f"objects: !!python/object/apply:os.system ['touch {p.with_name('pwned')}']\n"),
        "not valid YAML",
    ),
    "spec with an unknown key": (
        lambda p: p.write_text(yaml.safe_dump(dict(yaml.safe_load(SPEC.path.read_text()), colour="red"))),
        "unknown key",
    ),
    "spec 2 MB": (lambda p: sparse(p, 2 * 2**20), "more than a task spec can be"),
    "spec NaN xy": (
        lambda p: edit_spec(p, lambda d: d["objects"]["button"].update(xy=[float("nan"), 0.0])),
        "objects.button.xy\\[0\\]: expected a finite number, got nan",
    ),
    "spec xy off the table": (
        lambda p: edit_spec(p, lambda d: d["objects"]["button"].update(xy=[50.0, 0.0])),
        "objects.button.xy x \\(m, on the table\\): 50 is outside",
    ),
    "spec negative footprint": (
        lambda p: edit_spec(p, lambda d: d["objects"]["button"].update(footprint=-0.05)),
        "objects.button.footprint: -0.05 is outside \\(0, 0.6\\]",
    ),
    "spec negative friction range": (
        lambda p: edit_spec(p, lambda d: d["objects"]["button"].update(friction=[-1.0, 0.5])),
        "objects.button.friction\\[0\\]: -1 is outside \\[0, 5\\]",
    ),
    "spec backwards mass range": (
        lambda p: edit_spec(p, lambda d: d["objects"]["button"].update(mass_scale=[2.0, 0.5])),
        "objects.button.mass_scale: \\[2.0, 0.5\\] runs backwards",
    ),
    "spec duplicated object": (
        lambda p: p.write_text(
            SPEC.path.read_text().replace("objects:\n", "objects:\n  button:\n    description: x\n    xy: [0, 0]\n", 1)
        ),
        "the key 'button' is given twice",
    ),
    "spec negative max_episode_steps": (
        lambda p: edit_spec(p, lambda d: d.update(max_episode_steps=-5)),
        "max_episode_steps: -5 is outside \\[1, 100000\\]",
    ),
    "spec string max_episode_steps": (
        lambda p: edit_spec(p, lambda d: d.update(max_episode_steps="many")),
        "max_episode_steps: expected int, got 'many'",
    ),
    "spec objects as a list": (
        lambda p: edit_spec(p, lambda d: d.update(objects=[1, 2])),
        "objects: expected a mapping, got list",
    ),
    "spec subtask naming a missing object": (
        lambda p: edit_spec(p, lambda d: d["subtasks"][0].update(object="mouse")),
        "names unknown object 'mouse'",
    ),
    "spec expert segment not a mapping": (
        lambda p: edit_spec(p, lambda d: d["expert"].update({v: [3] for v in d["expert"]})),
        "expected a mapping, got int",
    ),
    "spec typo key": (
        lambda p: edit_spec(p, lambda d: d["objects"]["button"].update(frction=[0.5, 1.0])),
        "unknown key 'frction' \\(did you mean 'friction'\\?\\)",
    ),
    "spec waypoint speed zero": (
        lambda p: edit_spec(p, lambda d: next(iter(d["expert"].values()))[0]["waypoints"][0].update(speed=0)),
        "speed: 0 is outside \\(0, 2\\]",
    ),
    "spec source demo pose a string": (
        lambda p: edit_spec(p, lambda d: d["source_demos"][0].update(object_poses={"button": "here"})),
        "object_poses.button: expected a list, got str",
    ),
}


def edit_spec(path: Path, change) -> None:
    data = yaml.safe_load(SPEC.path.read_text())
    change(data)
    path.write_text(yaml.safe_dump(data))


@pytest.mark.parametrize("case", SPEC_CASES)
def test_a_bad_task_spec_is_a_spec_error(tmp_path, case):
    folder = tmp_path / "spec"
    folder.mkdir()
    path = folder / "my_button.yaml"
    damage, message = SPEC_CASES[case]
    damage(path)
    raises_unchanged(SpecError, message, lambda: load_spec_file(path), folder)
    assert not (folder / "pwned").exists()


def test_gym_make_with_a_bad_task_spec_raises_the_spec_error(tmp_path):
    import gymnasium as gym

    path = tmp_path / "spec.yaml"
    path.write_text("objects: [unclosed")
    with pytest.raises(SpecError, match=f"{path}: not valid YAML"):
        gym.make(SPEC.env_id, task_spec=str(path))


# --- reset options (env.reset(options=...), in users' own ManiSkill code) ---------------------------

RESET_CASES = {
    "NaN pose": ({"object_poses": {"mouse": [float("nan"), 0.0, 0.0]}}, "object_poses.mouse x .*: nan is not finite"),
    "inf yaw": (
        {"object_poses": {"mouse": [0.0, 0.0, float("inf")]}},
        "object_poses.mouse yaw \\(deg\\): inf is not finite",
    ),
    "50 m away": (
        {"object_poses": {"mouse": [50.0, 0.0, 0.0]}},
        "object_poses.mouse x \\(m, on the table\\): 50 is outside",
    ),
    "two numbers": ({"object_poses": {"mouse": [0.0, 0.0]}}, "object_poses.mouse: expected \\[x, y, yaw_deg\\]"),
    "negative friction": (
        {"dynamics": {"mouse": {"friction": -3.04}}},
        "dynamics.mouse.friction: -3.04 is outside \\[0, 5\\]",
    ),
    "negative mass": (
        {"dynamics": {"mouse": {"mass_scale": -1.0}}},
        "dynamics.mouse.mass_scale: -1 is outside \\(0, 100\\]",
    ),
    "NaN mass": ({"dynamics": {"mouse": {"mass_scale": float("nan")}}}, "dynamics.mouse.mass_scale: nan is not finite"),
    "typo key": ({"dynamics": {"mouse": {"frction": 0.5}}}, "unknown key 'frction' \\(did you mean 'friction'\\?\\)"),
    "unknown object": ({"dynamics": {"cat": {"friction": 0.5}}}, "dynamics: unknown movable object 'cat'"),
    "static object": ({"dynamics": {"mousepad": {"friction": 0.5}}}, "unknown movable object 'mousepad'"),
    "typo option": (
        {"object_pose": {}},
        "reset options: unknown key 'object_pose' \\(did you mean 'object_poses'\\?\\)",
    ),
    "string friction": ({"dynamics": {"mouse": {"friction": "high"}}}, "friction: 'high' is not a number"),
}


@pytest.fixture(scope="module")
def mouse_env():
    import gymnasium as gym

    env = gym.make("ATG-MousePlacement-v1")
    yield env
    env.close()


@pytest.mark.parametrize("case", RESET_CASES)
def test_non_physical_reset_options_are_one_error_before_any_step(mouse_env, case):
    from atg_maniskill.envs.limits import LimitError

    options, message = RESET_CASES[case]
    mouse_env.reset(seed=0)
    before = mouse_env.unwrapped.mouse.pose.raw_pose.clone()
    with pytest.raises(LimitError, match=message) as caught:
        mouse_env.reset(seed=1, options=options)
    assert "\n" not in str(caught.value)
    assert (mouse_env.unwrapped.mouse.pose.raw_pose == before).all()  # nothing was placed or simulated


# --- run folders (atg generate resume, atg selection-report) ----------------------------------------


def test_a_torn_run_json_is_a_run_config_error(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "run.json").write_text('{"task": "button_pre')
    raises_unchanged(RunConfigError, "torn", lambda: RunStore(folder, dict(task=TASK)), folder)


def test_a_random_bytes_attempt_is_a_selection_report_error(tmp_path):
    folder = tmp_path / "run"
    (folder / "attempts").mkdir(parents=True)
    (folder / "run.json").write_text(json.dumps(dict(weights={})))
    random_bytes(folder / "attempts" / "000000.json")
    raises_unchanged(SelectionReportError, "not a text file", lambda: load_selections(folder), folder)


# --- a longer randomized sweep --------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(40))
def test_random_truncations_and_byte_flips_of_a_dataset_never_escape_as_another_error(source, tmp_path, seed):
    rng = np.random.default_rng(seed)
    folder = tmp_path / "dataset"
    shutil.copytree(source[TASK], folder)
    target = folder / ("trajectory.h5" if seed % 2 else "trajectory.json")
    data = bytearray(target.read_bytes())
    if seed % 4 < 2:
        data = data[: int(rng.integers(0, len(data)))]
    else:
        for i in rng.integers(0, len(data), 16):
            data[i] ^= 0xFF
    target.write_bytes(bytes(data))
    try:
        read_dataset(folder)  # a flip may land in padding: then the dataset still reads
    except DatasetError as e:
        assert "\n" not in str(e) and str(folder) in str(e)


# --- the command line (atg generate, train, export) ------------------------------------------------


def test_a_negative_seed_is_one_error_before_any_attempt(skills, tmp_path, capsys):
    out = tmp_path / "run"
    skills[TASK], capsys.readouterr()
    assert atg(["generate", TASK, "--num", "2", "--seed", "-5", "--skills", str(skills[TASK]), "--out", str(out)]) == 2
    [line] = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("error: --seed -5: seeds must lie in [0, 2147483647]") and not out.exists()


def test_generate_never_writes_into_a_folder_of_other_data(source, skills, tmp_path, capsys):
    demos = tmp_path / "source"
    shutil.copytree(source[TASK], demos)
    before = snapshot(demos)
    skills[TASK], capsys.readouterr()
    assert atg(["generate", TASK, "--num", "1", "--skills", str(skills[TASK]), "--out", str(demos)]) == 2
    [line] = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"error: --out {demos}: already holds other data (scene.png, trajectory.h5, trajectory.json")
    assert line.endswith("; choose an empty or new folder")
    assert snapshot(demos) == before


@pytest.mark.parametrize("case", ["a file", "a 300-character name"])
def test_an_output_that_cannot_be_a_folder_is_one_error(skills, tmp_path, capsys, case):
    if case == "a file":
        out, message = tmp_path / "file.txt", "is a file, not a folder"
        out.write_text("keep me")
    else:
        out, message = tmp_path / ("x" * 300), "cannot be written (File name too long)"
    skills[TASK], capsys.readouterr()  # the library is made (and its log read) before the command
    assert atg(["generate", TASK, "--num", "1", "--skills", str(skills[TASK]), "--out", str(out)]) == 2
    [line] = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("error: --out ") and message in line, line
    assert case != "a file" or out.read_text() == "keep me"


@pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("unshare") is None, reason="needs root and unshare for a read-only mount"
)
def test_a_read_only_output_folder_is_one_error(skills, tmp_path):
    import subprocess
    import sys

    folder = tmp_path / "readonly"
    folder.mkdir()
    command = (
        f"mount --bind -o ro {folder} {folder} && {sys.executable} -m atg_maniskill.cli generate {TASK} "
        f"--num 1 --skills {skills[TASK]} --out {folder}/run"
    )
    out = subprocess.run(["unshare", "--mount", "sh", "-c", command], capture_output=True, text=True)
    assert out.returncode == 2, out.stderr[-2000:]
    assert (
        out.stderr.strip().splitlines()[-1] == f"error: --out {folder}/run: cannot be written (Read-only file system)"
    )


def test_workers_are_capped_at_the_cores_with_a_note(capsys):
    from atg_maniskill.inputs import UsageError, cap_workers

    cores = len(os.sched_getaffinity(0))
    assert cap_workers("--workers", 64) == min(64, cores)
    assert (
        f"note: --workers 64 is more than this machine's {cores} cores; using {cores}" in capsys.readouterr().err
    ) == (cores < 64)
    with pytest.raises(UsageError, match="--workers must be at least 1, got 0"):
        cap_workers("--workers", 0)


def test_export_and_train_refuse_a_folder_of_other_data(dataset, tmp_path, capsys):
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert atg(["export", str(dataset), "--to", "robomimic", "--out", str(other)]) == 2
    assert atg(["train", str(dataset), "--out", str(other), "--preset", "smoke", "--iters", "1"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [f"error: --out {other}: already holds other data (notes.txt); choose an empty or new folder"] * 2
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]


@pytest.mark.parametrize(
    "command, hint",
    [
        ("generate", "every attempt committed so far is kept: run the same command again to resume"),
        ("train", "run the same command again with --resume"),
    ],
)
def test_ctrl_c_is_one_line_saying_how_to_resume(skills, dataset, tmp_path, command, hint):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    args = (
        ["generate", TASK, "--num", "1000", "--skills", str(skills[TASK])]  # cannot finish before the signal
        if command == "generate"
        else ["train", str(dataset), "--preset", "smoke", "--iters", "100000", "--checkpoint-every", "50"]
    )

    def as_a_shell_starts_it():
        """SIGINT at its default and unblocked in the child, whatever the test worker's state is."""
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen(
        [sys.executable, "-m", "atg_maniskill.cli", *args, "--out", str(out)],
        stdin=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
        preexec_fn=as_a_shell_starts_it,
    )
    started = out / ("attempts" if command == "generate" else "train_state.json")
    deadline = time.monotonic() + 240
    while (
        not (started.exists() and (command == "train" or any(started.glob("*.json")))) and time.monotonic() < deadline
    ):
        time.sleep(0.2)
    assert proc.poll() is None, proc.stderr.read()[-2000:]
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C does: the whole process group
    try:
        _, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        state = Path(f"/proc/{proc.pid}/status").read_text()
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail("no exit 120 s after SIGINT; " + " ".join(x for x in state.splitlines() if x.startswith("Sig")))
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err, err[-3000:]
    assert err.strip().splitlines()[-1].startswith(f"interrupted; {hint}")
