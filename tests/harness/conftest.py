"""The harness tests' shared run: one small generation job, recorded."""

import pytest

from atg_maniskill.harness.config import HarnessConfig
from atg_maniskill.harness.jobs import generation_job
from atg_maniskill.harness.launch import run_jobs

TASK = "button_pressing"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A 3-attempt generation job and its skills job, run once per module: (job, cache, ledger)."""
    root = tmp_path_factory.mktemp("ledger_run")
    gen = generation_job(TASK, "weighted", 2, max_attempts=3)
    cfg = HarnessConfig(cache=root / "cache", ledger=root / "ledger", workers=1)
    run_jobs([gen], cfg, "jobs")
    return gen, cfg.cache, cfg.ledger
