"""Table III's grouping into short-horizon, long-horizon and all tasks, from cached evaluation results."""

import json

import numpy as np
import pytest

from atg_maniskill.harness.table3 import RATIOS, Table3Config, plot_table3, table3_frame, table3_jobs


def test_table3_averages_each_ratio_over_short_long_and_all_tasks(tmp_path):
    cfg = Table3Config(tasks=["button_pressing", "cup_hanging", "storage_box_t0"], seeds=[0, 1], cache=tmp_path)
    plan = table3_jobs(cfg)
    assert len(plan) == 3 * len(RATIOS)
    assert len({gen.key for gen, _ in plan.values()}) == len(plan)  # every ratio generates its own data
    success = {}
    for (task, ratio), (_, evals) in plan.items():
        values = np.random.default_rng(len(success)).uniform(0, 1, len(evals))
        success[(task, ratio)] = 100 * values.mean()
        for job, value in zip(evals, values):
            job.folder(tmp_path).mkdir(parents=True)
            (job.folder(tmp_path) / "job.json").write_text(json.dumps(dict(result=dict(success_once=value))))
    table = table3_frame(plan, tmp_path).set_index("group")
    assert list(table.index) == ["short_horizon", "long_horizon", "all"]
    for a, b in RATIOS:
        r = f"{a}:{b}"
        assert table.loc["short_horizon", r] == pytest.approx((success[("button_pressing", r)] + success[("cup_hanging", r)]) / 2)
        assert table.loc["long_horizon", r] == pytest.approx(success[("storage_box_t0", r)])
        assert table.loc["all", r] == pytest.approx(np.mean([success[(t, r)] for t in cfg.tasks]))
    assert table.loc["all", "paper 1:1"] == 77.3 and table.loc["short_horizon", "tasks"] == 2
    plot_table3(table.reset_index(), tmp_path / "table3.png")
    assert (tmp_path / "table3.png").stat().st_size > 10_000
