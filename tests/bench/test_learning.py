"""bench/learning.py end to end at toy scale: generation, training with evaluated snapshots, the
final evaluation as a recorded harness job, filmed episodes, the open-loop error, the JSON and the plot."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench" / "learning.py"


@pytest.mark.slow
def test_the_learning_bench_writes_its_curve_and_resumes(tmp_path):
    out = tmp_path / "learning.json"
    cmd = [
        sys.executable,
        str(BENCH),
        "--tasks",
        "button_pressing",
        "--preset",
        "smoke",
        "--iters",
        "20",
        "--demos",
        "4",
        "--episodes",
        "2",
        "--curve-points",
        "2",
        "--curve-episodes",
        "1",
        "--open-loop-episodes",
        "2",
        "--videos",
        "1",
        "--workers",
        "1",
        "--cache",
        str(tmp_path / "cache"),
        "--ledger",
        str(tmp_path / "ledger"),
        "--out",
        str(out),
    ]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(out.read_text())["tasks"]["button_pressing"]
    assert [p["iteration"] for p in result["curve"]] == [10, 20]
    assert [p["episodes"] for p in result["curve"]] == [1, 2]
    assert result["final"]["episodes"] == 2 and len(result["final"]["ci95"]) == 2
    assert result["loss_curve"]["every"] == 100 and len(result["loss_curve"]["mean"]) == 1
    assert result["open_loop_training_demos"]["episodes"] == 2
    assert out.with_suffix(".png").is_file()
    records = result["records"]
    for name in records.values():  # Table I's autotrialgen jobs at policy seed 0, each recorded
        assert (tmp_path / "ledger" / f"{name}.json").is_file()
    ckpt = tmp_path / "cache" / records["training"]
    assert (ckpt / "job.json").is_file()
    videos = list(ckpt.glob("eval-s0-videos/*.mp4"))
    assert len(videos) == 1
    # a rerun finds everything done: it trains and evaluates nothing again
    stamp = (ckpt / "policy.safetensors").stat().st_mtime_ns
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr[-3000:]
    assert (ckpt / "policy.safetensors").stat().st_mtime_ns == stamp
    assert json.loads(out.read_text())["tasks"]["button_pressing"]["final"] == result["final"]
