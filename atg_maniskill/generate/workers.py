"""Where attempts run: a local pool of processes (one env each), or a Ray cluster.

Both take (index, seed) attempts and hand back (Outcome, Episode | None) in completion order. A
worker that dies mid-attempt (a simulator segfault included) turns that attempt into a ``crash``
outcome (see ``atg_maniskill.process_pool``, which also runs evaluation episodes).
"""

from __future__ import annotations

from functools import partial
from typing import Protocol

from atg_maniskill.demos.dataset import Episode
from atg_maniskill.generate.attempt import Attempter, Outcome
from atg_maniskill.generate.config import AttemptOptions
from atg_maniskill.generate.skills import SkillLibrary
from atg_maniskill.process_pool import LocalPool, connect_ray, crash_points, run_or_crash

Result = tuple[Outcome, Episode | None]


def crash_result(index: int, seed: int, detail: str) -> Result:
    return Outcome(index, seed, success=False, reason="crash", detail=detail), None


class Backend(Protocol):
    capacity: int

    def submit(self, index: int, seed: int) -> None: ...

    def next_result(self) -> Result: ...

    def close(self) -> None: ...


def make_attempter(task: str, library: SkillLibrary, options: AttemptOptions) -> Attempter:
    from atg_maniskill.envs.spec import load_spec

    return Attempter(load_spec(task), library, options)


def local_pool(workers: int, task: str, library: SkillLibrary, options: AttemptOptions) -> LocalPool:
    """``workers`` local attempt processes."""
    return LocalPool(workers, partial(make_attempter, task, library, options), preload=__name__, on_crash=crash_result)


_RAY_ATTEMPTERS: dict[tuple, Attempter] = {}


def _ray_attempt(task: str, library: SkillLibrary, options: AttemptOptions, index: int, seed: int) -> Result:
    """Runs in a Ray worker process, which keeps its env between tasks."""
    key = (task, library.digest, options)
    if key not in _RAY_ATTEMPTERS:
        _RAY_ATTEMPTERS[key] = make_attempter(task, library, options)
    return run_or_crash(_RAY_ATTEMPTERS[key], index, seed, crash_points())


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
            return crash_result(*job, f"ray worker failed: {type(e).__name__}")

    def close(self) -> None:
        for ref in self._pending:
            self._ray.cancel(ref, force=True)
        self._pending.clear()
