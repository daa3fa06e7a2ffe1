"""harness/jobs.py: a job and its cache entry."""

from __future__ import annotations

import threading

from atg_maniskill.harness.jobs import Job, building, cached_result, commit_result, generation_job, run_job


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


def test_a_presets_data_recipe_reaches_every_dataset_a_policy_trains_on_and_no_generation_only_run(monkeypatch):
    """``HarnessPreset.data`` and ``.recipe``: Table I, II, III, Fig. 5 and the ablation's policy cells
    train on the recipe's data with its policy settings; ``--attempts`` runs keep each method's own."""
    from dataclasses import replace

    from atg_maniskill.harness.ablation import ablation_jobs
    from atg_maniskill.harness.config import (
        PRESETS,
        AblationConfig,
        Fig5Config,
        Table1Config,
        Table2Config,
        Table3Config,
    )
    from atg_maniskill.harness.fig5 import fig5_jobs
    from atg_maniskill.harness.table1 import table1_jobs
    from atg_maniskill.harness.table2 import table2_jobs
    from atg_maniskill.harness.table3 import table3_jobs

    data = {"autotrialgen": {"action_noise": 0.05}, "mimicgen": {"hold_after_success": 10}}
    monkeypatch.setitem(PRESETS, "smoke", replace(PRESETS["smoke"], data=data, recipe={"phase_cue": True}))
    task = ["mouse_placement"]

    def check(gen, evals, expected):
        assert {k: v for k, v in gen.params.get("settings", {}).items() if k in expected} == expected
        for evaluation in evals:
            training = evaluation.needs[0]
            assert training.needs[0] == gen and training.params["policy"]["phase_cue"] is True

    for (_, name), (gen, evals) in table1_jobs(Table1Config(tasks=task)).items():
        check(gen, evals, data[name])
    for (_, name), evals in table2_jobs(Table2Config(tasks=task)).items():
        check(evals[0].needs[0].needs[0], evals, data[name])
    for (_, _, pipeline), (gen, evals) in ablation_jobs(AblationConfig(tasks=task)).items():
        check(gen, evals, data["autotrialgen" if pipeline == "ours" else "mimicgen"])
    for (_, source, _), evals in fig5_jobs(Fig5Config(tasks=task)).items():
        if source != "expert":
            check(evals[0].needs[0].needs[0], evals, data["autotrialgen" if source == "generated" else "mimicgen"])
    for gen, evals in table3_jobs(Table3Config(tasks=task)).values():
        check(gen, evals, data["autotrialgen"])
    generation_only = [gen for gen, _ in ablation_jobs(AblationConfig(tasks=task, attempts=5)).values()]
    generation_only += [gen for gen, _ in table3_jobs(Table3Config(tasks=task, attempts=5)).values()]
    assert not any(
        set(gen.params.get("settings", {})) & {"action_noise", "hold_after_success"} for gen in generation_only
    )


def test_a_job_another_process_is_building_is_waited_for_and_not_built_again(tmp_path, capsys):
    """Two harness runs on one cache: the second waits for the first's build and takes its result (built
    again, this evaluation of a checkpoint that does not exist would fail)."""
    job = Job("evaluate", dict(episodes=1, seed=0), (Job("train", dict(preset="smoke", demos=1, seed=0)),))
    result = dict(success_once=1.0, success_at_end=1.0, episodes=1, crashed=0)
    holding, release = threading.Event(), threading.Event()

    def first_run() -> None:
        with building(job, tmp_path):
            holding.set()
            release.wait(10)
            job.folder(tmp_path).mkdir(parents=True)
            (job.folder(tmp_path) / "eval.json").write_text("{}")
            commit_result(job, tmp_path, result)

    first = threading.Thread(target=first_run)
    first.start()
    holding.wait(10)
    threading.Timer(0.5, release.set).start()
    assert run_job(job, tmp_path) == result
    first.join()
    assert f"waiting for another process building evaluate job {job.key}" in capsys.readouterr().err
