"""Fig. 5's plan: one dataset per task and source serves every size; the plot is drawn from cached results."""

import pandas as pd

from atg_maniskill.harness.config import Fig5Config
from atg_maniskill.harness.fig5 import fig5_jobs, plot_fig5


def test_every_size_trains_on_a_prefix_of_one_dataset_per_source():
    plan = fig5_jobs(Fig5Config(tasks=["button_pressing", "cup_hanging"], sizes=[10, 5], seeds=[0, 1]))
    assert len(plan) == 2 * 3 * 2
    for (task, source, n), evals in plan.items():
        trains = [e.needs[0] for e in evals]
        assert [t.params["demos"] for t in trains] == [n, n] and [t.params["seed"] for t in trains] == [0, 1]
        dataset = trains[0].needs[0]
        assert dataset.kind == ("expert" if source == "expert" else "generate")
        assert dataset.params.get("method", "autotrialgen") == {"mimicgen": "mimicgen"}.get(source, "autotrialgen")
        assert dataset.params["num"] == 10 and dataset.params["task"] == task
    same = {
        (t, s): {e.needs[0].needs[0].key for n in (5, 10) for e in plan[(t, s, n)]}
        for t in ("button_pressing", "cup_hanging")
        for s in ("generated", "mimicgen", "expert")
    }
    assert all(len(keys) == 1 for keys in same.values())


def test_fig5_plot_from_results(tmp_path):
    rows = [
        dict(task=t, source=s, demos=n, success=50 + n, success_std=2.0)
        for t in ("button_pressing", "tea_pouring")
        for s in ("generated", "mimicgen", "expert")
        for n in (5, 10)
    ]
    plot_fig5(pd.DataFrame(rows), tmp_path / "fig5.png")
    assert (tmp_path / "fig5.png").stat().st_size > 10_000
