"""The harness: content-hashed jobs, and Table I end to end at the smoke preset."""

import subprocess
import sys

import pandas as pd
import pytest

from atg_maniskill.harness import jobs
from atg_maniskill.harness.config import PRESETS, Table1Config
from atg_maniskill.harness.jobs import Job
from atg_maniskill.harness.table1 import table1_jobs
from atg_maniskill.policy.config import PRESETS as POLICY_PRESETS
from atg_maniskill.policy.config import PolicyConfig


def test_job_keys_follow_their_inputs_and_everything_upstream():
    a = table1_jobs(Table1Config(tasks=["button_pressing"]))
    b = table1_jobs(Table1Config(tasks=["button_pressing"]))
    c = table1_jobs(Table1Config(tasks=["button_pressing"], seeds=[1]))
    gen, evals = a[("button_pressing", "autotrialgen")]
    assert gen.key == b[("button_pressing", "autotrialgen")][0].key
    assert gen.key != a[("button_pressing", "mimicgen")][0].key
    assert gen.key == c[("button_pressing", "autotrialgen")][0].key  # policy seeds do not touch generation
    assert evals[0].key != c[("button_pressing", "autotrialgen")][1][0].key
    changed = Job("generate", dict(gen.params, num=11), gen.needs)
    assert Job("train", evals[0].needs[0].params, (changed,)).key != evals[0].needs[0].key


@pytest.mark.slow  # four minutes of real jobs; by default the plan and ledger are tested apart, and the table
# is rebuilt from the committed records (test_results_page.py)
def test_smoke_table1_runs_end_to_end_with_real_numbers_and_a_rerun_computes_nothing(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "atg_maniskill.cli",
        "table1",
        "--preset",
        "smoke",
        "--tasks",
        "button_pressing",
        "--episodes",
        "2",
        "--parallel",
        "2",
        "--cache",
        str(tmp_path / "cache"),
        "--ledger",
        str(tmp_path / "ledger"),
        "--out",
        str(tmp_path / "results"),
    ]
    first = subprocess.run(cmd, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr[-3000:]
    table = pd.read_csv(tmp_path / "results" / "table1.csv")
    assert list(table.task) == ["button_pressing", "button_pressing", "averaged", "averaged"]
    rows = table[table.task == "button_pressing"].set_index("method")
    assert set(rows.index) == {"MimicGen", "AutoTrialGen"}
    assert rows.generation_success.between(1, 100).all() and (rows.smoothness_deg_s > 0).all()
    assert rows.policy_success.isin([0.0, 50.0, 100.0]).all()  # 2 episodes, one seed
    assert (rows.crashed_episodes == 0).all()
    assert rows.loc["AutoTrialGen", "paper_policy_success"] == 86.0
    assert (rows.episodes == 2).all() and (rows.policy_ci95_low <= rows.policy_ci95_high).all()
    assert (rows.generation_ci95_low <= rows.generation_success).all()
    assert 0 <= rows.loc["AutoTrialGen", "p_generation"] <= 1 and 0 <= rows.loc["AutoTrialGen", "p_policy"] <= 1
    assert rows.loc["AutoTrialGen", "generation_diff_pts"] == pytest.approx(
        rows.loc["AutoTrialGen", "generation_success"] - rows.loc["MimicGen", "generation_success"]
    )
    assert table[table.task == "averaged"].p_generation.isna().all()  # no test of averages
    markdown = (tmp_path / "results" / "table1.md").read_text()
    assert markdown.startswith("Preset `smoke`: data: each method's own; policy `smoke`.") and "| task" in markdown
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "cache").rglob("job.json")}
    assert len(stamps) == 1 + 2 * 3  # skills, and per method: generate, train, evaluate
    second = subprocess.run(cmd, capture_output=True, text=True)
    assert second.returncode == 0, second.stderr[-3000:]
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "cache").rglob("job.json")} == stamps
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "results" / "table1.csv"), table)


def test_an_unknown_task_is_one_clear_error(tmp_path, capsys):
    from atg_maniskill.cli import main

    assert main(["table1", "--tasks", "no_such_task", "--cache", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("error: unknown task(s) no_such_task")


def test_the_learning_bench_trains_the_policy_table1_evaluates():
    """train_job at the preset's iterations is Table I's seed-0 training, and other settings give other keys."""
    gen = jobs.generation_job("cup_hanging", "weighted", 100)
    table1_training = jobs.policy_jobs(gen, PRESETS["cpu-v2"], [0], 20)[0].needs[0]
    assert jobs.train_job(gen, "cpu", 100, seed=0) == table1_training
    assert jobs.train_job(gen, "cpu", 100, seed=0, iters=POLICY_PRESETS["cpu"].iters) == table1_training
    assert jobs.train_job(gen, "cpu", 100, seed=0, iters=50).key != table1_training.key
    assert PolicyConfig(**table1_training.params["policy"]) == POLICY_PRESETS["cpu"]
    assert "phase_cue" not in table1_training.params["policy"]  # a setting added later, at its old value
    recipe = PRESETS["cpu"].recipe  # the harness's `cpu` recipe: the policy preset with its own iterations
    assert jobs.policy_jobs(gen, PRESETS["cpu"], [0], 20)[0].needs[0] == jobs.train_job(gen, "cpu", 100, 0, **recipe)
    cued = jobs.train_job(gen, "cpu", 100, seed=0, phase_cue=True)
    assert cued.params["policy"]["phase_cue"] and cued.needs == (gen, gen.needs[0])  # the skills job too
