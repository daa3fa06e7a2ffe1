"""The harness's job backends: the same jobs in-process, in local processes and as Ray tasks give the
same results, and a failing job is one clear error naming it."""

import json
import shutil

import h5py
import numpy as np
import pytest

from atg_maniskill.harness.config import HarnessConfig
from atg_maniskill.harness.jobs import Job, JobError, cached_result, generation_job
from atg_maniskill.harness.launch import run_jobs

TASK = "button_pressing"


def actions(run_folder):
    with h5py.File(run_folder / "trajectory.h5") as f:
        return [f[k]["actions"][()] for k in sorted(f.keys(), key=lambda k: int(k.split("_")[1]))]


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    """A cache with the task's skills job and a 3-demo generation job, both run in this process."""
    cache = tmp_path_factory.mktemp("cache_in_process")
    gen = generation_job(TASK, "random", 3)
    run_jobs([gen], HarnessConfig(cache=cache, ledger=cache / "ledger", workers=1), "jobs")
    return cache, gen


def test_a_generation_job_on_ray_gives_the_same_result_as_in_process(in_process, ray_cluster, tmp_path, monkeypatch):
    import ray

    cache, gen = in_process
    skills = gen.needs[0]
    shutil.copytree(skills.folder(cache), skills.folder(tmp_path))  # only the generation job runs on Ray
    address, env = ray_cluster
    for name in ("RAY_AUTH_MODE", "RAY_AUTH_TOKEN"):
        monkeypatch.setenv(name, env[name])
    try:
        run_jobs(
            [gen], HarnessConfig(cache=tmp_path, ledger=tmp_path / "ledger", workers=1, ray_address=address), "jobs"
        )
    finally:
        ray.shutdown()
    assert cached_result(gen, tmp_path) == cached_result(gen, cache)
    for a, b in zip(actions(gen.folder(tmp_path)), actions(gen.folder(cache)), strict=True):
        np.testing.assert_array_equal(a, b)
    assert gen.folder(tmp_path).with_suffix(".log").is_file()  # the job's output, written on the node


def test_a_failing_job_in_its_own_process_is_one_error_naming_it(tmp_path):
    broken = Job("evaluate", dict(episodes=1, seed=0), (Job("train", dict(preset="smoke", demos=1, seed=0)),))
    train = broken.needs[0]
    train.folder(tmp_path).mkdir(parents=True)
    (train.folder(tmp_path) / "job.json").write_text(json.dumps(dict(kind=train.kind, params=train.params, result={})))
    for name in ("policy.safetensors", "config.json"):  # "done", but its checkpoint is empty
        (train.folder(tmp_path) / name).touch()
    with pytest.raises(
        JobError, match=rf"evaluate job {broken.key} failed \(exit 1; log .*\): .*config.json: empty file"
    ):
        run_jobs([broken], HarnessConfig(cache=tmp_path, ledger=tmp_path / "ledger", parallel=2), "jobs")


@pytest.mark.parametrize("parallel", [1, 2])
def test_local_jobs_get_their_share_of_torch_threads(parallel, tmp_path, monkeypatch):
    """Uncapped, parallel torch jobs oversubscribe the cores (a 30x slowdown measured here)."""
    import os
    import sys

    import atg_maniskill.harness.launch as launch

    script = "import os, torch; print('threads', os.environ['OMP_NUM_THREADS'], torch.get_num_threads())"
    monkeypatch.setattr(launch, "_job_command", lambda cache, workers, job: [sys.executable, "-c", script])
    log = tmp_path / "job.log"
    proc = launch.LocalLauncher(parallel).start(Job("train", {}, ()), tmp_path, 1, log)
    assert proc.wait() == 0
    share = max(1, os.cpu_count() // parallel)
    assert log.read_text().split()[-3:] == ["threads", str(share), str(share)]
