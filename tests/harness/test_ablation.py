"""`atg ablation`: selection x pipeline, end to end at a tiny scale, with intervals and p-values."""

import subprocess
import sys

import pandas as pd
import pytest

from atg_maniskill.generate.methods import METHODS
from atg_maniskill.harness.ablation import ablation_jobs
from atg_maniskill.harness.config import AblationConfig, Table1Config
from atg_maniskill.harness.table1 import table1_jobs


def test_the_diagonal_cells_are_the_two_methods_and_share_table1s_jobs():
    plan = ablation_jobs(AblationConfig(tasks=["button_pressing"]))
    table1 = table1_jobs(Table1Config(tasks=["button_pressing"]))
    assert plan[("button_pressing", "random", "MimicGen's")][0].key == table1[("button_pressing", "mimicgen")][0].key
    assert plan[("button_pressing", "weighted", "ours")][0].key == table1[("button_pressing", "autotrialgen")][0].key
    mixed = plan[("button_pressing", "weighted", "MimicGen's")][0].params
    assert mixed["method"] == "mimicgen" and mixed["strategy"] == "weighted"
    assert mixed["settings"] == {"select_per_subtask": METHODS["autotrialgen"].select_per_subtask}
    assert len({gen.key for gen, _ in plan.values()}) == 4


def run_ablation(tmp_path, *args):
    cmd = [
        sys.executable,
        "-m",
        "atg_maniskill.cli",
        "ablation",
        "--preset",
        "smoke",
        "--cache",
        str(tmp_path / "cache"),
        "--ledger",
        str(tmp_path / "ledger"),
        "--out",
        str(tmp_path / "results"),
        *args,
    ]
    out = subprocess.run(cmd, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-3000:]
    return pd.read_csv(tmp_path / "results" / "ablation.csv")


def check_table(table, attempts):
    assert len(table) == 4 * table.task.nunique()
    assert set(table.method) >= {"MimicGen", "AutoTrialGen"}
    assert (table.attempts == attempts).all() if attempts else (table.attempts >= 1).all()
    assert (table.generation_ci95_low <= table.generation_success).all()
    assert (table.generation_success <= table.generation_ci95_high).all()
    weighted, ours = table[table.selection == "weighted"], table[table.pipeline == "ours"]
    assert weighted.p_selection.between(0, 1).all() and table[table.selection == "random"].p_selection.isna().all()
    assert ours.p_pipeline.between(0, 1).all() and table[table.pipeline == "MimicGen's"].p_pipeline.isna().all()
    # smoothness is measured per episode: MimicGen's 5-step transitions are far less smooth than ours
    assert (ours.pipeline_effect_smoothness < 0).all() and (ours.p_pipeline_smoothness < 0.05).all()


@pytest.mark.slow  # by default its tables are rebuilt from the committed records (test_results_page.py)
def test_the_generation_side_runs_end_to_end(tmp_path):
    table = run_ablation(tmp_path, "--tasks", "button_pressing", "--attempts", "4")
    check_table(table, 4)
    assert (tmp_path / "results" / "ablation_smoothness.png").stat().st_size > 10_000
    assert "p_pipeline" in (tmp_path / "results" / "ablation.md").read_text()


@pytest.mark.slow
def test_the_smoke_preset_trains_and_evaluates_every_cell(tmp_path):
    table = run_ablation(tmp_path, "--tasks", "button_pressing", "storage_box_t0", "--episodes", "2")
    check_table(table, None)
    assert table.policy_success.between(0, 100).all() and (table.policy_episodes == 2).all()
    assert table[table.selection == "weighted"].p_selection_policy.between(0, 1).all()


def test_the_selection_study_differs_from_the_ablation_only_in_its_demos_and_layouts():
    from atg_maniskill.harness.campaign import SELECTION_STUDY_SCENE, selection_study_plan

    study = selection_study_plan(["mouse_placement"])
    default = ablation_jobs(AblationConfig(tasks=["mouse_placement"], attempts=100))
    assert study.keys() == default.keys()
    for key, (gen, evals) in study.items():
        base = default[key][0]
        assert evals == [] and gen.needs[0].params == dict(task="mouse_placement", style="paper")
        assert gen.params["settings"] == {**base.params.get("settings", {}), **SELECTION_STUDY_SCENE}
        assert {k: v for k, v in gen.params.items() if k != "settings"} == {
            k: v for k, v in base.params.items() if k != "settings"
        }


def test_the_selection_study_shows_the_default_twins_cells_beside_its_own():
    from atg_maniskill.harness.ablation import beside_default_twin

    def cell(selection, success, p, records):
        return dict(
            task="mouse_placement",
            selection=selection,
            pipeline="ours",
            generation_success=success,
            generation_ci95_low=success - 5,
            generation_ci95_high=success + 1,
            selection_effect_pts=p and 2.0,
            p_selection=p,
            records=records,
        )

    study = pd.DataFrame([cell("random", 98, None, "generate/a"), cell("weighted", 100, 0.5, "generate/b")])
    default = pd.DataFrame([cell("weighted", 97, 1.0, "generate/c")])
    out = beside_default_twin(study, default)
    assert list(out.columns[-1:]) == ["records"] and len(out) == 2
    assert out["default_twin_success"].tolist()[1] == 97 and pd.isna(out["default_twin_success"][0])
    assert out["p_default_twin_selection"].tolist()[1] == 1.0
    assert out["records"].tolist() == ["generate/a", "generate/b generate/c"]
    assert beside_default_twin(study, pd.DataFrame()).equals(study)
