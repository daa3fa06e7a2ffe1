"""bench/training_throughput.py at toy scale: a rate per setting in the JSON, and a missing dataset
answered in one line."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench" / "training_throughput.py"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(BENCH), *args], capture_output=True, text=True)


@pytest.mark.slow  # 31 s idle, a subprocess that loads the dataset and trains; the bad-input test below stays
def test_the_bench_reports_each_setting_s_rate(source, tmp_path):
    out = tmp_path / "throughput.json"
    done = run(
        "--tasks", "button_pressing", "--dataset", str(source["button_pressing"]), "--preset", "smoke",
        "--threads", "1", "--batch", "8", "16", "--iters", "2", "--warmup", "1", "--out", str(out),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(out.read_text())
    assert [(r["batch_size"], r["threads"], r["compiled"]) for r in report["rows"]] == [(8, 1, False), (16, 1, False)]
    for row in report["rows"]:
        assert row["iters_per_s"] > 0
        # the three figures are one measured rate (iters_per_s is rounded to 3 decimals)
        assert abs(row["samples_per_s"] - row["batch_size"] * row["iters_per_s"]) <= row["batch_size"] * 5e-4 + 0.05
        assert abs(row["iters_in_45_min"] - 45 * 60 * row["iters_per_s"]) <= 45 * 60 * 5e-4 + 1
    assert len(report["load_average_before"]) == 3


def test_a_missing_dataset_is_one_line(tmp_path):
    done = run("--tasks", "button_pressing", "--dataset", str(tmp_path), "--out", str(tmp_path / "t.json"))
    assert done.returncode == 1
    assert done.stderr.strip().count("\n") == 0 and "no trajectory.h5" in done.stderr
    assert not (tmp_path / "t.json").exists()


@pytest.mark.slow
def test_a_compiled_network_is_timed_beside_the_eager_one(source, tmp_path):
    out = tmp_path / "throughput.json"
    done = run(
        "--tasks", "button_pressing", "--dataset", str(source["button_pressing"]), "--preset", "smoke",
        "--threads", "1", "--batch", "8", "--iters", "2", "--warmup", "1", "--compile", "--out", str(out),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    rows = json.loads(out.read_text())["rows"]
    assert [r["compiled"] for r in rows] == [False, True] and all(r["iters_per_s"] > 0 for r in rows)
