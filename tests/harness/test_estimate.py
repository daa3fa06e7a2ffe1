"""Pricing a plan from the ledger (``--dry-run``): each job to run at the pace of its kind's records on
its task, a recorded job rebuilt for its artifacts at its own record's time, and nothing run."""

import json
import re
from pathlib import Path

from atg_maniskill.cli import main as atg
from atg_maniskill.harness.config import Table1Config
from atg_maniskill.harness.estimate import describe_plan, ledger_paces
from atg_maniskill.harness.jobs import Job
from atg_maniskill.harness.ledger import LEDGER_FORMAT, read_ledger, record_path
from atg_maniskill.harness.table1 import table1_jobs

TASK = "mouse_placement"


def _record(ledger: Path, job: Job, wall_s: float | None) -> None:
    """A hand-made record of ``job`` that took ``wall_s`` (none: recorded without a wall time)."""
    made = {} if wall_s is None else dict(wall_s=wall_s)
    record = dict(
        format=LEDGER_FORMAT,
        kind=job.kind,
        key=job.key,
        params=job.params,
        needs=[f"{n.kind}/{n.key}" for n in job.needs],
        result={},
        made=made,
    )
    path = record_path(ledger, job)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record))


def _lineage(iters: int, episodes: int, seed: int = 0) -> tuple[Job, Job, Job, Job]:
    skills = Job("skills", dict(task=TASK))
    gen = Job("generate", dict(task=TASK, num=100, seed=seed), (skills,))
    train = Job("train", dict(policy=dict(iters=iters), seed=seed), (gen,))
    return skills, gen, train, Job("evaluate", dict(episodes=episodes, seed=seed), (train,))


def test_paces_are_per_unit_of_work_by_kind_and_task(tmp_path):
    skills, gen, train, evaluation = _lineage(iters=20_000, episodes=50)
    for job, wall_s in [(skills, 10.0), (gen, 300.0), (train, 6000.0), (evaluation, None)]:
        _record(tmp_path, job, wall_s)
    paces = ledger_paces(read_ledger(tmp_path))
    assert paces[("skills", TASK)] == [10.0]
    assert paces[("generate", TASK)] == [3.0]  # s per demo
    assert paces[("train", TASK)] == [0.3]  # s per iteration
    assert ("evaluate", TASK) not in paces  # no wall time, no pace


def test_a_plan_is_priced_at_the_ledgers_pace_and_a_rebuild_at_its_own_record(tmp_path):
    ledger, cache = tmp_path / "ledger", tmp_path / "cache"
    skills, gen, train, evaluation = _lineage(iters=20_000, episodes=50)
    for job, wall_s in [(skills, 10.0), (gen, 300.0), (train, 6000.0), (evaluation, 520.0)]:
        _record(ledger, job, wall_s)
    # seed 1: a new training of half the length and a new evaluation of 20 episodes on the same data;
    # the data are recorded but not cached, so they are rebuilt (with their skills) for the training
    train_1 = Job("train", dict(policy=dict(iters=10_000), seed=1), (gen,))
    eval_1 = Job("evaluate", dict(episodes=20, seed=1), (train_1,))
    text = describe_plan([evaluation, eval_1], cache, ledger, "title")
    lines = text.splitlines()
    assert lines[0] == "title: 6 jobs, 2 done, 4 to run, 2 of them recorded jobs rebuilt for their artifacts"
    rows = {tuple(line.split()[:3]): line for line in lines[2:-1]}
    assert rows[("skills", TASK, "1")].endswith(" 10 s")  # its own record
    assert rows[("generate", TASK, "1")].endswith(" 5 min")  # its own record, 300 s
    assert rows[("train", TASK, "1")].endswith(" 50 min")  # 0.3 s per iteration x 10 000
    assert rows[("evaluate", TASK, "1")].endswith(" 3 min")  # 10.4 s per episode x 20
    assert lines[-1] == "about 59 min one job at a time"


def test_a_kind_never_recorded_on_a_task_is_priced_unknown(tmp_path):
    *_, evaluation = _lineage(iters=100, episodes=4)
    text = describe_plan([evaluation], tmp_path / "cache", tmp_path / "ledger", "empty")
    assert text.splitlines()[0] == "empty: 4 jobs, 0 done, 4 to run"
    assert all("unknown: no record of this kind on this task" in line for line in text.splitlines()[2:-1])
    assert text.splitlines()[-1] == "no estimate: the ledger has no record of these kinds of job on these tasks"


def test_a_table_dry_run_prices_its_plan_and_runs_nothing(tmp_path, capsys):
    cache, ledger = tmp_path / "cache", tmp_path / "ledger"
    cmd = ["table1", "--preset", "smoke", "--tasks", TASK, "--dry-run", "--cache", str(cache), "--ledger", str(ledger)]
    assert atg(cmd + ["--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert re.fullmatch(r"atg table1 --preset smoke: (\d+) jobs, 0 done, \1 to run", out.splitlines()[0])
    assert out.splitlines()[-1] == "nothing ran (--dry-run)"
    assert not cache.exists() and not ledger.exists() and not (tmp_path / "out").exists()


def test_the_cpu_presets_evaluate_the_long_tasks_on_fewer_episodes_unless_told():
    long, short = "storage_box_t1", TASK
    cfg = Table1Config(preset="cpu", tasks=[long, short])
    assert (cfg.episodes_for(long), cfg.episodes_for(short)) == (30, 50)
    plan = table1_jobs(cfg)
    assert {e.params["episodes"] for e in plan[(long, "autotrialgen")][1]} == {30}
    assert [e.params["seed"] for e in plan[(short, "mimicgen")][1]] == [0, 1]
    assert Table1Config(preset="cpu", tasks=[long], episodes=7).episodes_for(long) == 7
