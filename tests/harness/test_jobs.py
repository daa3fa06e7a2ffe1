"""harness/jobs.py: a job and its cache entry."""

from __future__ import annotations

from atg_maniskill.harness.jobs import cached_result, commit_result, generation_job


def test_a_job_with_tuple_settings_finds_its_own_cache_entry(tmp_path):
    """Regression: MimicGen's ``term_offset=(10, 20)`` came back from job.json as a list, so the
    entry read as another job's and a finished generation was set aside as damaged."""
    job = generation_job("mouse_placement", "weighted", 3, settings=dict(segments="contiguous", term_offset=(10, 20)))
    assert job.params["settings"]["term_offset"] == [10, 20]
    as_list = generation_job(
        "mouse_placement", "weighted", 3, settings=dict(segments="contiguous", term_offset=[10, 20])
    )
    assert job == as_list and job.key == as_list.key
    folder = job.folder(tmp_path)
    folder.mkdir(parents=True)
    for name in ("trajectory.h5", "trajectory.json", "stats.json"):
        (folder / name).write_text("")
    commit_result(job, tmp_path, {"successes": 3})
    assert cached_result(job, tmp_path) == {"successes": 3}
    assert not list(folder.glob("job.json.damaged.*"))
