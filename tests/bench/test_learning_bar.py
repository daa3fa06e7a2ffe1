"""bench/learning_bar.py end to end at toy scale: the seeds it reports are the ones its jobs used, and
the success and its interval are the evaluation record's."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from atg_maniskill.harness.ledger import read_record

BENCH = Path(__file__).resolve().parents[2] / "bench" / "learning_bar.py"


@pytest.mark.slow
def test_the_bar_is_measured_at_the_seeds_it_reports(tmp_path):
    out = tmp_path / "bar.json"
    args = ["--task", "button_pressing", "--preset", "smoke", "--demos", "2", "--episodes", "2"]
    args += ["--recipe", "iters=10", "--generation-seed", "123456", "--eval-seed", "7", "--table1-episodes", "2"]
    args += ["--policy-seed", "1"]
    args += ["--cache", str(tmp_path / "cache"), "--ledger", str(tmp_path / "ledger"), "--out", str(out)]
    done = subprocess.run([sys.executable, str(BENCH), *args], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(out.read_text())
    gen, training, evaluation = (read_record(tmp_path / "ledger" / f"{r}.json") for r in report["records"])
    assert gen["params"]["seed"] == report["generation_seed"] == 123456
    assert {o["seed"] for o in gen["outcomes"]} <= set(range(123456, 123456 + 100))
    assert evaluation["params"]["seed"] == report["eval_seed"] == 7 and training["params"]["policy"]["iters"] == 10
    assert training["params"]["seed"] == report["policy_seed"] == 1
    assert report["successes"] == sum(o["success_once"] for o in evaluation["outcomes"]) and report["episodes"] == 2
    assert report["ci95"][0] <= report["success_once"] <= report["ci95"][1]
    assert report["met"] == (report["success_once"] >= 0.8) and 0 <= report["p_below_bar"] <= 1
    assert "1/2" in done.stdout or "0/2" in done.stdout or "2/2" in done.stdout
    # crossed with Table I's policy at the same policy seed: each policy on both episode sets, from their records
    cross = report["cross"]
    assert cross["bar_policy_at_bar_episodes"]["record"] == report["records"][2]
    assert cross["bar_policy_at_bar_episodes"]["successes"] == report["successes"]
    for policy in ("bar", "table1"):
        for episodes, seed in (("bar", 7), ("table1", 1)):  # Table I evaluates policy seed s at seed s
            entry = cross[f"{policy}_policy_at_{episodes}_episodes"]
            record = read_record(tmp_path / "ledger" / f"{entry['record']}.json")
            assert record["params"] == dict(episodes=2, seed=seed)
            assert (record["needs"] == [report["records"][1]]) == (policy == "bar")
            training = read_record(tmp_path / "ledger" / f"{record['needs'][0]}.json")
            assert training["params"]["seed"] == 1
            assert entry["successes"] == sum(o["success_once"] for o in record["outcomes"])
        assert 0 <= cross[f"p_policies_at_{policy}_episodes"] <= 1
