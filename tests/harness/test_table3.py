"""Table III's grouping into short-horizon, long-horizon and all tasks, from cached evaluation results."""

import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from atg_maniskill.generate.config import TABLE3_RATIOS
from atg_maniskill.harness.config import Table3Config
from atg_maniskill.harness.jobs import cached_result
from atg_maniskill.harness.ledger import make_record, write_record
from atg_maniskill.harness.table3 import plot_table3, run_table3, table3_frame, table3_jobs


def test_table3_averages_each_ratio_over_short_long_and_all_tasks(tmp_path):
    cfg = Table3Config(tasks=["button_pressing", "cup_hanging", "storage_box_t0"], seeds=[0, 1], ledger=tmp_path)
    plan = table3_jobs(cfg)
    assert len(plan) == 3 * len(TABLE3_RATIOS)
    assert len({gen.key for gen, _ in plan.values()}) == len(plan)  # every ratio generates its own data
    success = {}
    for (task, ratio), (_, evals) in plan.items():
        values = np.random.default_rng(len(success)).uniform(0, 1, len(evals))
        success[(task, ratio)] = 100 * values.mean()
        for job, value in zip(evals, values):
            write_record(tmp_path, make_record(job, dict(success_once=value), None, made={}))
    table = table3_frame(plan, tmp_path).set_index("group")
    assert list(table.index) == ["short_horizon", "long_horizon", "all"]
    for a, b in TABLE3_RATIOS:
        r = f"{a}:{b}"
        assert table.loc["short_horizon", r] == pytest.approx(
            (success[("button_pressing", r)] + success[("cup_hanging", r)]) / 2
        )
        assert table.loc["long_horizon", r] == pytest.approx(success[("storage_box_t0", r)])
        assert table.loc["all", r] == pytest.approx(np.mean([success[(t, r)] for t in cfg.tasks]))
    assert table.loc["all", "paper 1:1"] == 77.3 and table.loc["short_horizon", "tasks"] == 2
    plot_table3(table.reset_index(), tmp_path / "table3.png")
    assert (tmp_path / "table3.png").stat().st_size > 10_000


def test_the_generation_side_runs_end_to_end_with_intervals_and_p_values(tmp_path):
    """``--attempts``: exactly N attempts per cell, no policies; 0:1 and 1:0 share one job across readings."""
    cmd = [
        "table3",
        "--attempts",
        "6",
        "--ratios",
        "0:1",
        "1:1",
        "1:0",
        "--tasks",
        "button_pressing",
        "--cache",
        str(tmp_path / "cache"),
        "--ledger",
        str(tmp_path / "ledger"),
        "--out",
        str(tmp_path / "results"),
    ]
    from atg_maniskill.cli import main as atg

    assert atg([*cmd, "--manip-penalty", "normalized"]) == 0
    table = pd.read_csv(tmp_path / "results" / "table3.csv").set_index("ratio")
    assert list(table.index) == ["0:1", "1:1", "1:0"] and (table.attempts == 6).all()
    assert ((table.ci95_low <= table.generation_success) & (table.generation_success <= table.ci95_high)).all()
    assert table.loc["1:1"].p_vs_1_1 != table.loc["1:1"].p_vs_1_1  # NaN: no test against itself
    assert table.loc[["0:1", "1:0"]].p_vs_1_1.between(0, 1).all()
    assert "generation side" in (tmp_path / "results" / "table3.md").read_text()
    assert (tmp_path / "results" / "table3.png").stat().st_size > 0
    assert not list((tmp_path / "cache").glob("train/*"))
    jobs = [json.loads(p.read_text()) for p in (tmp_path / "cache").glob("generate/*/job.json")]
    assert sorted(j["params"].get("manip_penalty", "printed") for j in jobs) == ["normalized", "printed", "printed"]
    printed = Table3Config(
        tasks=["button_pressing"],
        attempts=6,
        ratios=["0:1", "1:1", "1:0"],
        cache=tmp_path / "cache",
        manip_penalty="printed",
    )
    plan = table3_jobs(printed)
    assert sum(cached_result(gen, tmp_path / "cache") is not None for gen, _ in plan.values()) == 2  # only 1:1 is new


def test_an_unknown_ratio_is_one_clear_error():
    with pytest.raises(ValueError, match="unknown ratio"):
        table3_jobs(Table3Config(tasks=["button_pressing"], ratios=["3:1"]))


def test_a_damaged_cache_entry_is_recomputed_into_the_same_result(tmp_path, caplog):
    cfg = Table3Config(
        tasks=["button_pressing"],
        attempts=3,
        ratios=["1:1"],
        cache=tmp_path / "cache",
        ledger=tmp_path / "ledger",
        out=tmp_path / "results",
    )
    first = run_table3(cfg)
    entry = next((tmp_path / "cache").glob("generate/*/job.json"))
    entry.write_text(entry.read_text()[:30])  # torn
    second = run_table3(replace(cfg, ledger=tmp_path / "fresh_ledger"))  # no record: the job must run
    assert "damaged cache entry, recomputed" in caplog.text and str(entry) in caplog.text
    pd.testing.assert_frame_equal(first, second)
    assert json.loads(entry.read_text())["result"]["attempts"] == 3
