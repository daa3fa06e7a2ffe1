"""The results ledger: every finished job leaves a small record; tables read records first; a rebuilt
job is held against its record; merging refuses conflicts; verify reruns a sample from nothing."""

import json
import random
import shutil

import pytest

from atg_maniskill.cli import main as atg
from atg_maniskill.harness.config import HarnessConfig, LedgerVerifyConfig
from atg_maniskill.harness.jobs import earlier_work_s, generation_job, train_job
from atg_maniskill.harness.launch import plan, run_jobs
from atg_maniskill.harness.ledger import (
    REBUILT,
    LedgerError,
    RebuiltElsewhereError,
    ReproducibilityError,
    alike,
    all_records,
    environment,
    episode_smoothness,
    find_record,
    merge,
    read_record,
    record_path,
    record_rebuilt,
)
from atg_maniskill.harness.verify import recorded_cost_s, verify

TASK = "button_pressing"


def test_every_finished_job_leaves_a_small_record_that_names_no_machine_path(recorded):
    gen, cache, ledger = recorded
    paths = all_records(ledger)
    assert [p.relative_to(ledger).as_posix() for p in paths] == sorted(
        [f"generate/{gen.key}.json", f"skills/{gen.needs[0].key}.json"]
    )
    record = read_record(record_path(ledger, gen))
    assert record["needs"] == [f"skills/{gen.needs[0].key}"]
    assert record["result"]["attempts"] == len(record["outcomes"]) <= 3
    assert record["result"]["successes"] == sum(o["success"] for o in record["outcomes"])
    assert record["made"]["commit"] and record["made"]["wall_s"] > 0 and record["made"]["threads"] >= 1
    assert len(episode_smoothness(gen, ledger)) == record["result"]["successes"]
    for path in paths:
        text = path.read_text()
        assert str(cache.parent) not in text and "/tmp" not in text
        assert len(text) < 8_000  # a few attempts: hundreds of bytes each


def test_a_recorded_job_is_not_run_again_even_without_its_cache(recorded, tmp_path):
    gen, _, ledger = recorded
    assert plan([gen], tmp_path / "empty_cache", ledger).run == []
    cfg = HarnessConfig(cache=tmp_path / "empty_cache", ledger=ledger)
    run_jobs([gen], cfg, "jobs")
    assert not (tmp_path / "empty_cache").exists()  # nothing ran, nothing was built


def test_a_job_that_needs_a_recorded_jobs_artifacts_rebuilds_it(recorded, tmp_path):
    gen, _, ledger = recorded
    downstream = generation_job(TASK, "weighted", 1, max_attempts=2)
    assert downstream.needs == gen.needs  # the same skills job, recorded but not in this cache
    assert [j.kind for j in plan([downstream], tmp_path / "cache", ledger).run] == ["skills", "generate"]


def test_a_caller_that_reads_a_recorded_jobs_artifacts_gets_it_rebuilt(recorded, tmp_path):
    gen, _, ledger = recorded
    assert [j.kind for j in plan([gen], tmp_path / "cache", ledger, artifacts=True).run] == ["skills", "generate"]
    assert plan([gen.needs[0]], tmp_path / "cache", ledger).run == []  # without it, the record suffices


def test_a_tampered_record_is_caught(recorded, tmp_path):
    gen, _, ledger = recorded
    tampered = tmp_path / "ledger"
    shutil.copytree(ledger, tampered)
    path = record_path(tampered, gen)
    record = json.loads(path.read_text())
    record["result"]["successes"] += 1  # what the job measured, changed by hand
    path.write_text(json.dumps(record))
    report = verify(LedgerVerifyConfig(sample=2, budget_min=60, workers=1, ledger=tampered))
    assert f"generate/{gen.key}" in report["failed"]
    assert any("result.successes" in d for d in report["checked"][f"generate/{gen.key}"])
    assert report["checked"][f"skills/{gen.needs[0].key}"] == []  # the untouched one reruns the same
    record["params"]["num"] = 5  # and a job's parameters changed by hand no longer match its key
    path.write_text(json.dumps(record))
    with pytest.raises(LedgerError, match="key does not match"):
        read_record(path)


def test_verify_made_here_holds_reruns_against_what_this_environment_measured(recorded, tmp_path):
    gen, _, ledger = recorded
    other = tmp_path / "ledger"
    shutil.copytree(ledger, other)
    skills = f"skills/{gen.needs[0].key}"
    path = record_path(other, gen)
    here = json.loads(path.read_text())
    record_rebuilt(other, here)  # what this environment measured, filed as a rebuild
    elsewhere = {**here, "made": {**here["made"], "environment": {**environment(), "cpu": "another CPU"}}}
    elsewhere["result"] = {**here["result"], "attempts": here["result"]["attempts"] + 1}
    path.write_text(json.dumps(elsewhere))  # the record, as another machine measured it
    skills_path = record_path(other, gen.needs[0])
    skills_elsewhere = json.loads(skills_path.read_text())
    skills_elsewhere["made"]["environment"] = elsewhere["made"]["environment"]
    skills_path.write_text(json.dumps(skills_elsewhere))  # made elsewhere too, with no rebuild filed

    strict = verify(LedgerVerifyConfig(sample=2, budget_min=60, workers=1, ledger=other))
    assert strict["failed"] == [f"generate/{gen.key}"] and strict["alike"] == {}  # a count differs
    assert strict["elsewhere"][f"generate/{gen.key}"] == ["cpu: another CPU against " + environment()["cpu"]]

    here_only = verify(LedgerVerifyConfig(sample=2, budget_min=60, workers=1, ledger=other, made_here=True))
    assert here_only["picks"] == [f"generate/{gen.key}"]  # the skills record was measured elsewhere only
    assert here_only["against_rebuilt"] == [f"generate/{gen.key}"]
    assert here_only["checked"] == {f"generate/{gen.key}": [], skills: []}
    assert here_only["failed"] == []


def test_merging_adds_new_records_and_refuses_conflicts(recorded, tmp_path, capsys):
    gen, _, ledger = recorded
    other = tmp_path / "other"
    shutil.copytree(ledger, other)
    into = tmp_path / "into"
    assert merge(into, [other])["added"] == sorted(f"{p.parent.name}/{p.stem}" for p in all_records(other))
    assert merge(into, [other])["added"] == []  # the same records again: already there and equal
    path = record_path(other, gen)
    record = json.loads(path.read_text())
    record["outcomes"][0]["success"] = not record["outcomes"][0]["success"]
    path.write_text(json.dumps(record))
    before = record_path(into, gen).read_text()
    assert atg(["ledger", "merge", str(other), "--ledger", str(into)]) == 1
    err = capsys.readouterr().err
    assert f"conflict: generate/{gen.key}" in err and "outcomes[0]" in err
    assert record_path(into, gen).read_text() == before  # never overwritten
    assert find_record(into, gen)["outcomes"][0]["success"] != record["outcomes"][0]["success"]


def test_a_rerun_that_measures_something_else_stops_the_harness(recorded, tmp_path):
    gen, _, ledger = recorded
    tampered = tmp_path / "ledger"
    shutil.copytree(ledger, tampered)
    path = record_path(tampered, gen.needs[0])
    record = json.loads(path.read_text())
    record["result"]["skills"] += 1
    path.write_text(json.dumps(record))
    downstream = generation_job(TASK, "weighted", 1, max_attempts=2)
    cfg = HarnessConfig(cache=tmp_path / "cache", ledger=tampered, workers=1, accept_rebuilt_elsewhere=True)
    with pytest.raises(ReproducibilityError, match="in this same environment.*result.skills") as caught:
        run_jobs([downstream], cfg, "jobs")  # accepting rebuilds from elsewhere does not accept this one
    assert not isinstance(caught.value, RebuiltElsewhereError)
    assert json.loads(path.read_text()) == record  # the record is kept as it was


def test_a_cache_entry_that_differs_from_its_record_is_set_aside_before_any_job_uses_it(recorded, tmp_path):
    gen, cache, ledger = recorded
    shutil.copytree(cache, tmp_path / "cache")
    shutil.copytree(ledger, tmp_path / "ledger")
    path = record_path(tmp_path / "ledger", gen)
    record = json.loads(path.read_text())
    record["outcomes"][0]["steps"] += 1
    path.write_text(json.dumps(record))
    training = train_job(gen, "smoke", 2, seed=0, iters=10)
    with pytest.raises(ReproducibilityError, match=r"outcomes\[0\]"):
        run_jobs([training], HarnessConfig(cache=tmp_path / "cache", ledger=tmp_path / "ledger", workers=1), "jobs")
    assert not gen.folder(tmp_path / "cache").exists() and not training.folder(tmp_path / "cache").exists()


def test_every_record_names_the_environment_it_was_made_in(recorded):
    import numpy

    gen, _, ledger = recorded
    made = read_record(record_path(ledger, gen))["made"]
    assert made["environment"] == environment() and made["environment"]["numpy"] == numpy.__version__
    assert made["environment"]["cpu"] and "rebuilt_inputs" not in made


def test_a_rebuild_that_differs_from_a_record_made_elsewhere_is_filed_beside_it_when_accepted(recorded, tmp_path):
    """Another machine's simulation differs in the last digits: the harness stops unless told to go on,
    and then keeps the record, files the rebuild's own, and names it in the records made from it."""
    gen, _, ledger = recorded
    elsewhere = tmp_path / "ledger"
    shutil.copytree(ledger, elsewhere)
    skills = gen.needs[0]
    path = record_path(elsewhere, skills)
    record = json.loads(path.read_text())
    record["result"]["skills"] += 1
    record["made"]["environment"] = {**record["made"]["environment"], "cpu": "another CPU"}
    path.write_text(json.dumps(record))
    downstream = generation_job(TASK, "weighted", 1, max_attempts=2)
    cfg = HarnessConfig(cache=tmp_path / "cache", ledger=elsewhere, workers=1)
    with pytest.raises(RebuiltElsewhereError, match="in another environment: cpu: another CPU against"):
        run_jobs([downstream], cfg, "jobs")
    assert find_record(elsewhere, downstream) is None
    assert not skills.folder(cfg.cache).exists() and (cfg.cache / "skills" / f"{skills.key}.differs").is_dir()
    cfg.accept_rebuilt_elsewhere = True
    run_jobs([downstream], cfg, "jobs")
    assert json.loads(path.read_text()) == record  # the record is kept as it was
    (rebuilt,) = (elsewhere / REBUILT / "skills" / skills.key).glob("*.json")
    assert json.loads(rebuilt.read_text())["result"]["skills"] == record["result"]["skills"] - 1
    assert find_record(elsewhere, downstream)["made"]["rebuilt_inputs"] == [f"skills/{skills.key}"]
    assert {p.parent.name for p in all_records(elsewhere)} == {"skills", "generate"}  # tables never read it


def test_a_train_job_stopped_before_it_saved_a_state_starts_over(recorded, tmp_path):
    """A training killed before its first checkpoint leaves only a TensorBoard log in its folder; the
    harness trains again there instead of refusing the folder as another command's data."""
    gen, cache, ledger = recorded
    shutil.copytree(ledger, tmp_path / "ledger")
    training = train_job(gen, "smoke", 2, seed=0, iters=10)
    leftover = training.folder(cache) / "events.out.tfevents.1.killed"
    leftover.parent.mkdir(parents=True)
    leftover.write_bytes(b"")
    run_jobs([training], HarnessConfig(cache=cache, ledger=tmp_path / "ledger", workers=1), "jobs")
    assert find_record(tmp_path / "ledger", training)["result"]["episodes"] == 2
    assert not leftover.exists()


def test_a_job_resumed_from_an_interrupted_run_records_the_earlier_runs_time(recorded, tmp_path):
    """A generation stopped part way (no ``job.json``) and finished by a later command: its record's
    wall time holds the earlier run's attempting time too, so its price is the whole job's."""
    gen, cache, _ = recorded
    resumed = tmp_path / "cache"
    shutil.copytree(cache, resumed)
    folder = gen.folder(resumed)
    (folder / "job.json").unlink()  # as if the command had been stopped before it committed
    (folder / "wall_time.json").write_text(json.dumps(dict(wall_s=1234.5)))
    assert earlier_work_s(gen, resumed) == 1234.5
    run_jobs([gen], HarnessConfig(cache=resumed, ledger=tmp_path / "ledger", workers=1), "jobs")
    made = find_record(tmp_path / "ledger", gen)["made"]
    assert made["resumed_s"] == 1234.5 and 1234.5 <= made["wall_s"] < 1234.5 + 120  # this run: assembling only
    assert "resumed_s" not in find_record(tmp_path / "ledger", gen.needs[0])["made"]  # its skills: cached


def test_earlier_work_is_a_trainings_time_up_to_its_saved_state_and_nothing_once_done(tmp_path):
    gen = generation_job(TASK, "weighted", 2, max_attempts=3)
    training = train_job(gen, "smoke", 2, seed=0, iters=10)
    folder = training.folder(tmp_path)
    assert earlier_work_s(training, tmp_path) == 0.0  # never started
    folder.mkdir(parents=True)
    (folder / "train_state.json").write_text('{"iteration": 5, "rest": {"train_s": 7')  # torn by a kill
    assert earlier_work_s(training, tmp_path) == 0.0
    (folder / "train_state.json").write_text(json.dumps(dict(iteration=5, rest=dict(train_s=61.25))))
    assert earlier_work_s(training, tmp_path) == 61.25
    (folder / "job.json").write_text("{}")  # finished: nothing is resumed
    assert earlier_work_s(training, tmp_path) == 0.0


def test_a_rerun_elsewhere_with_the_same_outcomes_and_numbers_alike_passes_and_says_so(recorded, tmp_path):
    """Another CPU's simulation of the same attempts: every outcome the same, the smoothness in its
    fourth digit. That is not a failure; the same change in this environment is (and 5 % anywhere:
    the next test)."""
    gen, _, ledger = recorded
    other = tmp_path / "ledger"
    shutil.copytree(ledger, other)
    path = record_path(other, gen)
    record = json.loads(path.read_text())
    name = f"generate/{gen.key}"

    def filed(scale: float, env: dict) -> dict:
        changed = json.loads(json.dumps(record))
        changed["result"]["smoothness_deg_s"] *= scale
        for o in changed["outcomes"]:
            o["smoothness"] = None if o["smoothness"] is None else o["smoothness"] * scale
        changed["made"]["environment"] = env
        path.write_text(json.dumps(changed))
        return verify(LedgerVerifyConfig(sample=1, budget_min=60, workers=1, ledger=other, seed=_pick(other, name)))

    elsewhere = {**environment(), "cpu": "another CPU"}
    close = filed(1 + 2e-4, elsewhere)
    assert close["failed"] == [] and close["alike"][name] == pytest.approx(2e-4, rel=1e-2)
    assert close["checked"][name]  # the difference is still listed
    assert filed(1 + 2e-4, environment())["failed"] == [name]  # here, any difference is a failure


def _pick(ledger, name):
    """A seed whose one-record draw is ``name``."""
    records = {f"{p.parent.name}/{p.stem}": json.loads(p.read_text()) for p in all_records(ledger)}
    fits = sorted(n for n in records if recorded_cost_s(n, records) is not None)
    return next(seed for seed in range(100) if random.Random(seed).sample(fits, 1) == [name])


def test_records_are_alike_when_only_their_numbers_differ_and_by_little():
    a = dict(result=dict(rate=0.5, smooth=3.719), outcomes=[dict(success=True, steps=190, smoothness=3.8621)])
    same_but_digits = dict(
        result=dict(rate=0.5, smooth=3.7197), outcomes=[dict(success=True, steps=190, smoothness=3.862)]
    )
    assert alike(a, same_but_digits) == pytest.approx(0.7e-3 / 3.7197, rel=1e-3)
    assert alike(a, a) == 0.0
    for changed in (
        dict(a, outcomes=[dict(success=False, steps=190, smoothness=3.8621)]),  # an outcome
        dict(a, outcomes=[dict(success=True, steps=191, smoothness=3.8621)]),  # a step count
        dict(a, result=dict(rate=0.5, smooth=3.9)),  # a number by 5 %
        dict(a, result=dict(rate=0.5)),  # a field missing
        dict(a, outcomes=[]),  # an attempt missing
    ):
        assert alike(a, changed) is None
