"""The worker pool under generation and evaluation, with plain runners: results, crashes, bad starts."""

import os
import signal
import subprocess
import sys
import time
from functools import partial
from pathlib import Path

import pytest

from atg_maniskill.process_pool import LocalPool, WorkerStartError


class Product:
    """A runner with no simulator: job (index, seed) -> (index, index * seed, its worker's pid)."""

    def run(self, index: int, seed: int):
        return index, index * seed, os.getpid()

    def close(self) -> None:
        pass


class Sleeper:
    """A runner whose jobs outlast any test: its worker is busy when the owner is stopped."""

    def run(self, index: int, seed: int):
        print(os.getpid(), flush=True)  # the worker's stdout is its owner's
        time.sleep(600)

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


OWNER = """
from tests.test_process_pool import LocalPool, Sleeper, crashed
pool = LocalPool(1, Sleeper, preload="tests.test_process_pool", on_crash=crashed)
pool.submit(0, 0)
try:
    pool.next_result()
finally:
    pool.close()
"""
"""A pool's owner, busy with one Sleeper job until it is stopped."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"  # a zombie has exited


def test_sigterm_to_the_owner_closes_its_busy_workers():
    root = Path(__file__).resolve().parents[1]
    owner = subprocess.Popen([sys.executable, "-c", OWNER], cwd=root, stdout=subprocess.PIPE, text=True)
    worker = int(owner.stdout.readline())
    assert _alive(worker)
    owner.send_signal(signal.SIGTERM)
    assert owner.wait(timeout=30) != 0
    deadline = time.monotonic() + 10
    while _alive(worker) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(worker), "the busy worker outlived its owner"


def test_a_closed_pool_gives_sigterm_back():
    previous = signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a test runner may have set its own
    try:
        pool = LocalPool(1, Product, preload=__name__, on_crash=crashed)
        assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
        pool.close()
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_a_pool_leaves_a_sigterm_handler_it_did_not_set():
    def handler(signum, frame):
        pass

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        pool = LocalPool(1, Product, preload=__name__, on_crash=crashed)
        assert signal.getsignal(signal.SIGTERM) is handler
        pool.close()
        assert signal.getsignal(signal.SIGTERM) is handler
    finally:
        signal.signal(signal.SIGTERM, previous)
