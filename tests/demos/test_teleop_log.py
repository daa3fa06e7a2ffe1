"""Importing real-robot teleoperation logs: round trip from a source demo, and bad files."""

import numpy as np
import pytest

from atg_maniskill.demos.collect import collect_source
from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.demos.teleop_log import LogError, import_logs, log_from_dataset, read_log, write_log
from atg_maniskill.envs.spec import load_spec

SPEC = load_spec("mouse_placement")


@pytest.fixture(scope="module")
def source_log(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mouse")
    collect_source("mouse_placement", folder)
    _, episodes = read_dataset(folder)
    return episodes[0], log_from_dataset(episodes[0], list(SPEC.objects), control_freq=20)


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_exported_source_demo_reimports_to_the_same_trajectory(source_log, tmp_path, suffix):
    original, log = source_log
    path = tmp_path / f"log{suffix}"
    write_log(log, path)
    (report,) = import_logs([path], SPEC, tmp_path / "out")
    info, (imported,) = read_dataset(tmp_path / "out")
    assert report["success"] and info["episodes"][0]["success"]
    n = min(len(original["tcp_pose"]), len(imported["tcp_pose"]))
    assert abs(len(original["tcp_pose"]) - len(imported["tcp_pose"])) <= 2
    assert np.linalg.norm(original["tcp_pose"][:n, :3] - imported["tcp_pose"][:n, :3], axis=1).max() <= 0.005
    assert report["max_mm"] < 30 and report["steps"] == len(imported["actions"])


def _broken(log, **change):
    fields = dict(t=log.t.copy(), tcp_pose=log.tcp_pose.copy(), gripper=log.gripper.copy(), objects=dict(log.objects))
    fields.update(change)
    return type(log)(**fields)


@pytest.mark.parametrize(
    "breakage, message",
    [
        (lambda log: _broken(log, tcp_pose=log.tcp_pose * np.r_[[1000] * 3, [1] * 4]), "metres"),
        (lambda log: _broken(log, t=np.r_[log.t[:5], log.t[4], log.t[6:]]), "not strictly increasing at row 5"),
        (
            lambda log: _broken(log, gripper=np.where(np.arange(len(log.t)) == 7, np.nan, log.gripper)),
            "NaN or inf at row 7",
        ),
        (lambda log: _broken(log, objects={**log.objects, "keyboard": log.objects["mouse"]}), "unknown object"),
        (lambda log: _broken(log, objects={"mouse": log.objects["mouse"]}), "no pose for object"),
        (lambda log: _broken(log, tcp_pose=log.tcp_pose * np.r_[[1] * 3, [2] * 4]), "unit length"),
    ],
)
@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_bad_logs_get_one_clear_error_and_write_nothing(source_log, tmp_path, capsys, breakage, message, suffix):
    """The reader names the problem; ``atg import-demos`` (in this process: an exception it does not
    turn into its one line would fail the test) prints that one line, exits 2 and writes nothing."""
    from atg_maniskill.cli import main

    path = tmp_path / f"bad{suffix}"
    write_log(breakage(source_log[1]), path)
    with pytest.raises(LogError, match=message):
        read_log(path, SPEC)
    capsys.readouterr()
    status = main(["import-demos", str(path), "--task", "mouse_placement", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert status == 2 and err.startswith("error:") and message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_csv_with_a_missing_column(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("t,x,y,z,qw,qx,qy,gripper\n0,0.5,0,0.3,1,0,0,0\n")
    with pytest.raises(LogError, match="missing column\\(s\\) qz"):
        read_log(path, SPEC)
