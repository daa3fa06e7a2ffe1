"""Simulator work in child processes that may die: generation attempts and evaluation episodes.

A worker process builds one runner (an env, plus whatever the work needs) and then runs (index,
seed) jobs on it, one at a time. A worker that dies mid-job (a simulator segfault included) turns
that job into a crash result and is replaced; the run goes on. ``ATG_CRASH_AT`` (comma-separated
job indices, read when a pool starts) makes a worker kill itself with SIGSEGV at those jobs: the
fault injection the tests use. While a pool is open, SIGTERM to its owner is a Ctrl-C, so that the
owner's cleanup closes the workers instead of leaving them to finish their job as orphans.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection, wait
from typing import Any, Protocol


class Runner(Protocol):
    def run(self, index: int, seed: int) -> Any: ...

    def close(self) -> None: ...


class WorkerStartError(RuntimeError):
    """A worker could not build its runner (the same would happen to every worker)."""


def crash_points() -> set[int]:
    return {int(x) for x in os.environ.get("ATG_CRASH_AT", "").split(",") if x.strip()}


def run_or_crash(runner: Runner, index: int, seed: int, crash_at: set[int]) -> Any:
    if index in crash_at:
        os.kill(os.getpid(), signal.SIGSEGV)
    return runner.run(index, seed)


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _interrupt_on_sigterm() -> bool:
    """Make SIGTERM raise KeyboardInterrupt in this process, where it still has the default handler
    (which exits at once, skipping every ``finally`` that would close a pool) and this is the main
    thread (the only one that may set handlers); whether it did."""
    if threading.current_thread() is not threading.main_thread():
        return False
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        return False
    signal.signal(signal.SIGTERM, _interrupt)
    return True


def _worker_main(conn: Connection, make_runner: Callable[[], Runner], crash_at: set[int]) -> None:
    # Ctrl-C reaches the whole process group; the parent answers it (closing its workers and saying
    # how to resume), so a worker ignores it instead of printing a traceback of its own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        runner = make_runner()
    except Exception as e:  # reported to the parent, which stops the run with this message
        conn.send(("error", f"{type(e).__name__}: {e}"))
        return
    conn.send(("ready", None))
    while (job := conn.recv()) is not None:
        conn.send(("result", run_or_crash(runner, *job, crash_at)))
    runner.close()


class _Worker:
    def __init__(self, ctx, args):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, *args), daemon=True)
        self.proc.start()
        child.close()
        self.job: tuple[int, int] | None = None
        self.ready = False


class LocalPool:
    """``workers`` processes, forked from a server process that has imported ``preload`` (the
    runner's module: SAPIEN, ManiSkill and torch with it) once (multiprocessing's forkserver). A
    worker then only builds its runner (under a second) instead of first importing them again
    (about 3.5 s here), at every start and every replacement after a crash. The server never builds
    a scene or runs torch, so forking it is safe, which forking the calling process (it may hold a
    render device or torch threads) is not.

    ``make_runner`` is pickled to each worker; ``on_crash(index, seed, detail)`` makes the result of
    a job whose worker died."""

    def __init__(
        self, workers: int, make_runner: Callable[[], Runner], preload: str, on_crash: Callable[[int, int, str], Any]
    ):
        self.capacity = workers
        self._ctx = mp.get_context("forkserver")
        self._ctx.set_forkserver_preload([preload])  # has effect when the server starts (once per process)
        self._args = (make_runner, crash_points())
        self._on_crash = on_crash
        self._workers = [_Worker(self._ctx, self._args) for _ in range(workers)]
        self._queue: list[tuple[int, int]] = []
        self._owns_sigterm = _interrupt_on_sigterm()

    def submit(self, index: int, seed: int) -> None:
        self._queue.append((index, seed))
        self._dispatch()

    def _dispatch(self) -> None:
        for w in self._workers:
            if w.ready and w.job is None and self._queue:
                w.job = self._queue.pop(0)
                w.conn.send(w.job)

    def next_result(self) -> Any:
        """The next finished job's result, in completion order."""
        while True:
            busy = {w.conn: w for w in self._workers} | {w.proc.sentinel: w for w in self._workers}
            for ready in wait(list(busy)):
                w = busy[ready]
                if w not in self._workers:  # replaced earlier in this round
                    continue
                try:
                    message = w.conn.recv() if w.conn.poll() else None
                except EOFError:
                    message = None
                if message is None:
                    if not w.proc.is_alive():
                        return self._replace(w)
                    continue
                kind, payload = message
                if kind == "error":
                    raise WorkerStartError(payload)
                if kind == "ready":
                    w.ready = True
                else:
                    w.job = None
                self._dispatch()
                if kind == "result":
                    return payload

    def _replace(self, dead: _Worker) -> Any:
        dead.proc.join()
        job, code = dead.job, dead.proc.exitcode
        dead.conn.close()
        self._workers[self._workers.index(dead)] = _Worker(self._ctx, self._args)
        if job is None:
            raise WorkerStartError(f"a worker exited (code {code}) before it was ready")
        self._dispatch()
        return self._on_crash(*job, f"worker died (exit code {code})")

    def close(self) -> None:
        for w in self._workers:
            if w.proc.is_alive():
                w.proc.kill()
            w.proc.join()
            w.conn.close()
        if self._owns_sigterm:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            self._owns_sigterm = False


def connect_ray(address: str):
    """The ``ray`` module, connected to the cluster at ``address`` (once per process)."""
    try:
        import ray
    except ImportError:
        raise ValueError("--ray-address needs Ray: pip install 'atg_maniskill[cluster]'") from None
    if not ray.is_initialized():
        ray.init(address=address, log_to_driver=False)
    return ray
