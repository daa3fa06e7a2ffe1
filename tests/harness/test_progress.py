"""Progress records: a generation still running keeps its attempts in the ledger, and a fresh machine
resumes it from there, running again only its successes; a recorded generation rebuilt for its data
can do the same from its record."""

import json
import shutil
import time

import pytest

from atg_maniskill.generate.store import RunStore, committed_outcomes, read_adoption
from atg_maniskill.harness.config import HarnessConfig
from atg_maniskill.harness.jobs import generation_job
from atg_maniskill.harness.launch import run_jobs
from atg_maniskill.harness.ledger import ReproducibilityError, all_records, find_record
from atg_maniskill.harness.progress import (
    ProgressError,
    kept_progress,
    prepare_adoption,
    progress_path,
    read_progress,
    save_progress,
)
from atg_maniskill.inputs import InputError

TASK = "button_pressing"
MADE = dict(commit="abc123", environment=dict(cpu="the other machine's CPU"))


def interrupted_copy(gen, cache, dest):
    """The job's cache entry as a run stopped part way leaves it (no job.json, no assembled dataset),
    with attempt 0 turned into a failure, so that there is one to adopt."""
    folder = gen.folder(dest)
    shutil.copytree(gen.folder(cache), folder)
    for name in ("job.json", "trajectory.h5", "trajectory.json", "stats.json"):
        (folder / name).unlink()
    shutil.rmtree(folder / "attempts" / "000000", ignore_errors=True)
    first = folder / "attempts" / "000000.json"
    first.write_text(json.dumps({**json.loads(first.read_text()), "success": False, "reason": "adopted:test"}))
    return folder


def fresh_cache(gen, cache, dest):
    """A cache on a new machine, with only the job's skills (to save their time)."""
    shutil.copytree(gen.needs[0].folder(cache), gen.needs[0].folder(dest))
    return dest


def test_a_fresh_machine_resumes_a_generation_from_its_progress_record(recorded, tmp_path):
    """The failures come from the progress record, the successes run again, and the final record says so;
    rebuilt later for its data, the job reruns only its successes when told to, and holds them against
    its record, while a full rebuild finds that the adopted failure was a success here."""
    gen, cache, ledger = recorded
    elsewhere = interrupted_copy(gen, cache, tmp_path / "elsewhere")
    ours = tmp_path / "ledger"
    committed = len(committed_outcomes(elsewhere))
    assert save_progress(gen, tmp_path / "elsewhere", ours, MADE, wall_s=321.0) == committed >= 2
    progress = read_progress(ours, gen)
    assert [o["index"] for o in progress["outcomes"]] == [0] and 0 not in progress["successes"]
    assert "vel_change_deg_s" not in progress["outcomes"][0]
    assert all_records(ours) == []  # tables never read it
    shutil.rmtree(elsewhere)  # that machine is gone
    run_jobs([gen], HarnessConfig(cache=fresh_cache(gen, cache, tmp_path / "cache"), ledger=ours, workers=1), "jobs")
    record, original = find_record(ours, gen), find_record(ledger, gen)
    assert record["outcomes"][0]["reason"] == "adopted:test"  # adopted, not run again
    assert record["outcomes"][1:committed] == original["outcomes"][1:]  # the successes ran again, as themselves
    assert record["made"]["adopted"] == dict(attempts=1, wall_s=321.0, **MADE)
    assert record["made"]["resumed_s"] == 321.0 <= record["made"]["wall_s"]
    assert not progress_path(ours, gen).exists()  # the final record replaces it

    rebuilt = HarnessConfig(cache=fresh_cache(gen, cache, tmp_path / "rebuilt"), ledger=ours, workers=1)
    with pytest.raises(ReproducibilityError, match="in this same environment"):
        run_jobs([gen], rebuilt, "jobs", artifacts=True)  # every attempt again: attempt 0 succeeds here
    rebuilt.cache = fresh_cache(gen, cache, tmp_path / "successes_only")
    rebuilt.rebuild_successes_only = True
    run_jobs([gen], rebuilt, "jobs", artifacts=True)
    assert committed_outcomes(gen.folder(rebuilt.cache))[0]["reason"] == "adopted:test"
    assert find_record(ours, gen) == record  # held against its record, on its successes


def test_a_running_generation_rewrites_its_progress_record_and_leaves_one_when_stopped(recorded, tmp_path):
    gen, cache, _ = recorded
    folder = interrupted_copy(gen, cache, tmp_path / "cache")
    ledger = tmp_path / "ledger"
    with kept_progress(gen, tmp_path / "cache", ledger, MADE, earlier_s=100.0, every_s=0.05):
        deadline = time.monotonic() + 10
        while not progress_path(ledger, gen).is_file() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert read_progress(ledger, gen)["wall_s"] >= 100.0  # written by the thread, while running
        committed = len(committed_outcomes(folder))
        (folder / "attempts" / f"{committed - 1:06d}.json").unlink()  # as if that attempt were redone
    assert read_progress(ledger, gen)["attempts"] == committed - 1  # the last snapshot, taken when it stopped
    with kept_progress(gen, cache, ledger, MADE, earlier_s=0.0):
        pass  # a job that has its result: its record replaces the progress record
    assert not progress_path(ledger, gen).exists()


def test_a_progress_record_filed_under_another_job_is_refused_with_one_line(recorded, tmp_path):
    gen, cache, _ = recorded
    save_progress(gen, cache, tmp_path, MADE, wall_s=1.0)
    other = generation_job(TASK, "weighted", 3, max_attempts=3)
    progress_path(tmp_path, other).write_text(progress_path(tmp_path, gen).read_text())
    with pytest.raises(ProgressError, match=f"{other.key}.json: the progress record of another job"):
        prepare_adoption(other, tmp_path / "cache", tmp_path)


def test_only_failures_are_adopted_and_only_into_a_run_that_has_no_attempts(recorded, tmp_path):
    gen, cache, _ = recorded
    success = next(o for o in committed_outcomes(gen.folder(cache)) if o["success"])
    adoption = tmp_path / "adopt.json"
    adoption.write_text(json.dumps(dict(wall_s=1.0, outcomes=[success])))
    with pytest.raises(InputError, match=r"adopt.json: outcomes\[0\] \(attempt \d+\) succeeded"):
        read_adoption(adoption)
    store = RunStore(tmp_path / "run", dict(task=TASK))
    failure = {**success, "success": False, "reason": "ik", "smoothness": None}  # a record's row: extra fields
    assert store.adopt([failure], 12.5) == 1
    assert store.wall_time() == 12.5 and store.done()[failure["index"]]["reason"] == "ik"
    assert store.adopt([{**failure, "index": 7}], 99.0) == 0  # it has attempts now
