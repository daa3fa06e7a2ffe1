"""bench/learning.py end to end at toy scale: generation, training with evaluated snapshots, the
final evaluation as a recorded harness job, filmed episodes, the open-loop error, the JSON and the plot."""

import importlib.util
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
    for point in result["curve"]:  # both metrics, everywhere (issue 30)
        assert 0 <= point["held_at_end"] <= point["episodes"] and len(point["at_end_ci95"]) == 2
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


def test_an_entry_keeps_the_entries_another_bench_wrote_meanwhile(tmp_path):
    """Two benches on different tasks run at once: each one's save keeps what the other saved after it started."""
    spec = importlib.util.spec_from_file_location("learning_bench", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    point = dict(train_s=60.0, success_once=0.5, ci95=[0.3, 0.7])
    entry = dict(preset="cpu", curve=[point], target=0.9, loss_curve=dict(every=100, mean=[1.0, 0.5]))
    out = tmp_path / "learning.json"
    bench.save_entry(out, "mouse_placement", entry)
    bench.save_entry(out, "cup_hanging", entry | dict(target=0.7))
    tasks = json.loads(out.read_text())["tasks"]
    assert sorted(tasks) == ["cup_hanging", "mouse_placement"]
    assert tasks["cup_hanging"]["target"] == 0.7 and tasks["mouse_placement"]["target"] == 0.9
    assert out.with_suffix(".png").stat().st_size > 0
