"""Where attempts run: a local pool of processes (one env each), or a Ray cluster.

Both take (index, seed) attempts and hand back (Outcome, Episode | None) in completion order. A
worker that dies mid-attempt (a simulator segfault included) turns that attempt into a ``crash``
outcome and is replaced. ``ATG_CRASH_ATTEMPTS`` (comma-separated attempt indices, read when the
pool starts) makes a worker kill itself with SIGSEGV at those attempts: the fault injection the
tests use.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
from multiprocessing.connection import Connection, wait
from typing import Protocol

from atg_maniskill.demos.dataset import Episode
from atg_maniskill.generate.attempt import Attempter, AttemptOptions, Outcome
from atg_maniskill.generate.skills import SkillLibrary

Result = tuple[Outcome, Episode | None]


class WorkerStartError(RuntimeError):
    """A worker could not build its env or sandbox (the same would happen to every worker)."""


def _crash_points() -> set[int]:
    return {int(x) for x in os.environ.get("ATG_CRASH_ATTEMPTS", "").split(",") if x.strip()}


def _attempt(attempter: Attempter, index: int, seed: int, crash_at: set[int]) -> Result:
    if index in crash_at:
        os.kill(os.getpid(), signal.SIGSEGV)
    return attempter.run(index, seed)


def crash_outcome(index: int, seed: int, detail: str) -> Outcome:
    return Outcome(index, seed, success=False, reason="crash", detail=detail)


class Backend(Protocol):
    capacity: int

    def submit(self, index: int, seed: int) -> None: ...

    def next_result(self) -> Result: ...

    def close(self) -> None: ...


def _worker_main(conn: Connection, task: str, library: SkillLibrary, options: AttemptOptions,
                 crash_at: set[int]) -> None:
    from atg_maniskill.envs.spec import load_spec

    try:
        attempter = Attempter(load_spec(task), library, options)
    except Exception as e:  # reported to the parent, which stops the run with this message
        conn.send(("error", f"{type(e).__name__}: {e}"))
        return
    conn.send(("ready", None))
    while (job := conn.recv()) is not None:
        conn.send(("result", _attempt(attempter, *job, crash_at)))
    attempter.close()


class _Worker:
    def __init__(self, ctx, args):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, *args), daemon=True)
        self.proc.start()
        child.close()
        self.job: tuple[int, int] | None = None
        self.ready = False


class LocalPool:
    """``workers`` processes, forked from a server process that has imported SAPIEN, ManiSkill and
    torch once (multiprocessing's forkserver). A worker then only makes its env and sandbox (under
    a second) instead of first importing them again (about 3.5 s here), at every start and every
    replacement after a crash. The server never builds a scene or runs torch, so forking it is
    safe, which forking the calling process (it may hold a render device or torch threads) is not."""

    def __init__(self, workers: int, task: str, library: SkillLibrary, options: AttemptOptions):
        self.capacity = workers
        self._ctx = mp.get_context("forkserver")
        self._ctx.set_forkserver_preload([__name__])  # has effect when the server starts (once per process)
        self._args = (task, library, options, _crash_points())
        self._workers = [_Worker(self._ctx, self._args) for _ in range(workers)]
        self._queue: list[tuple[int, int]] = []

    def submit(self, index: int, seed: int) -> None:
        self._queue.append((index, seed))
        self._dispatch()

    def _dispatch(self) -> None:
        for w in self._workers:
            if w.ready and w.job is None and self._queue:
                w.job = self._queue.pop(0)
                w.conn.send(w.job)

    def next_result(self) -> Result:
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

    def _replace(self, dead: _Worker) -> Result:
        dead.proc.join()
        job, code = dead.job, dead.proc.exitcode
        dead.conn.close()
        self._workers[self._workers.index(dead)] = _Worker(self._ctx, self._args)
        if job is None:
            raise WorkerStartError(f"a worker exited (code {code}) before it was ready")
        self._dispatch()
        return crash_outcome(*job, f"worker died (exit code {code})"), None

    def close(self) -> None:
        for w in self._workers:
            if w.proc.is_alive():
                w.proc.kill()
            w.proc.join()
            w.conn.close()


_RAY_ATTEMPTERS: dict[tuple, Attempter] = {}


def _ray_attempt(task: str, library: SkillLibrary, options: AttemptOptions, index: int, seed: int) -> Result:
    """Runs in a Ray worker process, which keeps its env between tasks."""
    from atg_maniskill.envs.spec import load_spec

    key = (task, library.digest, options)
    if key not in _RAY_ATTEMPTERS:
        _RAY_ATTEMPTERS[key] = Attempter(load_spec(task), library, options)
    return _attempt(_RAY_ATTEMPTERS[key], index, seed, _crash_points())


def connect_ray(address: str):
    """The ``ray`` module, connected to the cluster at ``address`` (once per process)."""
    try:
        import ray
    except ImportError:
        raise ValueError("--ray-address needs Ray: pip install 'atg_maniskill[cluster]'") from None
    if not ray.is_initialized():
        ray.init(address=address, log_to_driver=False)
    return ray


class RayPool:
    """The same attempts as Ray tasks on the cluster at ``address``, at most ``workers`` at a time."""

    def __init__(self, address: str, workers: int, task: str, library: SkillLibrary, options: AttemptOptions):
        self._ray = ray = connect_ray(address)
        self.capacity = workers
        self._remote = ray.remote(max_retries=0)(_ray_attempt)
        self._args = (task, ray.put(library), options)
        self._pending: dict = {}

    def submit(self, index: int, seed: int) -> None:
        ref = self._remote.remote(self._args[0], self._args[1], self._args[2], index, seed)
        self._pending[ref] = (index, seed)

    def next_result(self) -> Result:
        [ref], _ = self._ray.wait(list(self._pending), num_returns=1)
        job = self._pending.pop(ref)
        try:
            return self._ray.get(ref)
        except (self._ray.exceptions.WorkerCrashedError, self._ray.exceptions.RayTaskError) as e:
            return crash_outcome(*job, f"ray worker failed: {type(e).__name__}"), None

    def close(self) -> None:
        for ref in self._pending:
            self._ray.cancel(ref, force=True)
        self._pending.clear()
