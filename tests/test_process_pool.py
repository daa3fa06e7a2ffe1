"""The worker pool under generation and evaluation, with plain runners: results, crashes, bad starts."""

import os
from functools import partial

import pytest

from atg_maniskill.process_pool import LocalPool, WorkerStartError


class Product:
    """A runner with no simulator: job (index, seed) -> (index, index * seed, its worker's pid)."""

    def run(self, index: int, seed: int):
        return index, index * seed, os.getpid()

    def close(self) -> None:
        pass


class Broken:
    def __init__(self, reason: str):
        raise RuntimeError(reason)


def crashed(index: int, seed: int, detail: str):
    return index, "crash", detail


def results(pool: LocalPool, jobs: int) -> dict:
    for i in range(jobs):
        pool.submit(i, 10 + i)
    out = {}
    for _ in range(jobs):
        index, *rest = pool.next_result()
        out[index] = rest
    pool.close()
    return out


def test_every_job_runs_once_across_the_workers():
    out = results(LocalPool(2, Product, preload=__name__, on_crash=crashed), 6)
    assert {i: v for i, (v, _) in out.items()} == {i: i * (10 + i) for i in range(6)}
    assert len({pid for _, pid in out.values()}) <= 2


def test_a_dead_worker_gives_a_crash_result_and_is_replaced(monkeypatch):
    monkeypatch.setenv("ATG_CRASH_AT", "2,3")
    out = results(LocalPool(1, Product, preload=__name__, on_crash=crashed), 5)
    assert out[2] == out[3] == ["crash", "worker died (exit code -11)"]
    assert {i: out[i][0] for i in (0, 1, 4)} == {0: 0, 1: 11, 4: 56}
    assert out[0][1] == out[1][1] != out[4][1]  # the replacement is a new process


def test_a_runner_that_cannot_be_built_stops_the_pool_with_its_reason():
    pool = LocalPool(2, partial(Broken, "no such task"), preload=__name__, on_crash=crashed)
    pool.submit(0, 0)
    with pytest.raises(WorkerStartError, match="RuntimeError: no such task"):
        pool.next_result()
    pool.close()
