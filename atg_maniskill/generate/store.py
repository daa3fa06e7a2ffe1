"""The files of a generation run, committed one attempt at a time so that a killed run resumes.

``<out>/run.json``: what the run's attempts depend on (task, strategy, seed, options, library
digest); a later command with other settings into the same folder is refused.
``<out>/attempts/<i>.json``: attempt i's ``Outcome`` -- the commit marker, written last and atomically;
for a success, ``<out>/attempts/<i>/trajectory.{h5,json}`` (one-episode dataset) is written before it.
An attempt without its json is not done and is redone. On resume every committed attempt is checked:
one whose outcome or episode is torn, empty or unreadable is moved to ``<out>/attempts/.damaged/``
with a warning and redone with its own seed (so the dataset equals an undamaged run's); a stray file
that is not an attempt is ignored with a warning. When the run is complete, the dataset of the
first ``num`` successes in attempt order, ``trajectory.h5`` + ``trajectory.json``, and ``stats.json``
are assembled from them (atomically). Because only attempt order counts, the dataset is the same for
any number or kind of workers.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from atg_maniskill.demos.dataset import Episode, publish_dataset, write_dataset
from atg_maniskill.demos.dataset_reader import upgrade_episode_meta
from atg_maniskill.files import write_json
from atg_maniskill.generate.attempt import Outcome
from atg_maniskill.inputs import InputError, read_json, require
from atg_maniskill.stats import mean_interval, wilson_interval

log = logging.getLogger(__name__)

SMOOTHNESS_TOP_FRACTION = 0.05
OUTCOME_FIELDS = {"index": int, "seed": int, "success": bool, "steps": int, "skills": list}


class RunConfigError(InputError):
    """The output folder holds a run made with other settings."""


SETTINGS_ADDED_LATER = {
    ("weights", "manip_penalty"): "printed",
    ("select_per_subtask",): True,
    ("segments",): "object_centric",
    ("term_offset",): [0, 0],
    ("transition",): "ruckig",
    ("interpolation_steps",): 5,
    ("fixed_steps",): 0,
    ("executor",): "ik",
    ("checks",): True,
    ("layout",): "default",
    ("hold_after_success",): 0,
    ("retreat_after_success_m",): 0.0,
    ("protective_stop",): 0.0,
    ("noise_in_transitions",): False,
    ("noise_in_segments",): True,
}
"""Settings that ``run.json`` files written before they existed lack, with the value every such run had."""


def _with_later_settings(config: dict[str, Any]) -> dict[str, Any]:
    """An older ``run.json``'s settings with those added since, at the value they implicitly had."""
    config = json.loads(json.dumps(config))
    for (*parents, key), value in SETTINGS_ADDED_LATER.items():
        node = config
        for name in parents:
            node = node.setdefault(name, {})
        node.setdefault(key, value)
    return config


class RunStore:
    def __init__(self, out: Path, config: dict[str, Any]):
        self.out = Path(out)
        self.attempts = self.out / "attempts"
        self.config = config = json.loads(json.dumps(config))  # as run.json will hold it (tuples as lists)
        existing = self.out / "run.json"
        if existing.is_file():
            old = _with_later_settings(read_json(existing, RunConfigError))
            changed = sorted(k for k in set(old) | set(config) if old.get(k) != config.get(k))
            if changed:
                raise RunConfigError(
                    f"{self.out} holds a run with other settings ({', '.join(changed)} differ); "
                    "use another --out or delete the folder"
                )
        self.attempts.mkdir(parents=True, exist_ok=True)
        write_json(existing, config)

    def done(self) -> dict[int, dict]:
        """Committed outcomes by attempt index; damaged attempts are moved aside (and so redone)."""
        out = {}
        for f in sorted(self.attempts.glob("*.json")):
            if not f.stem.isdigit():
                log.warning("warning: %s: not an attempt of this run (attempts are <index>.json); ignored", f)
                continue
            try:
                outcome = read_json(f)
                require(outcome, f, OUTCOME_FIELDS)
                if outcome["index"] != int(f.stem):
                    raise InputError(f"{f}: holds attempt {outcome['index']}")
                if outcome["success"]:
                    self._check_episode(self.attempts / f.stem)
            except InputError as e:
                self._set_aside(f, str(e))
                continue
            out[int(f.stem)] = outcome
        return out

    @staticmethod
    def _check_episode(folder: Path) -> None:
        """A successful attempt's one-episode dataset opens and holds its episode."""
        info = read_json(folder / "trajectory.json")
        require(info, folder / "trajectory.json", {"episodes": list, "env_info": dict})
        try:
            with h5py.File(folder / "trajectory.h5", "r") as f:
                if len(f["traj_0/actions"]) != info["episodes"][0]["elapsed_steps"]:
                    raise InputError(f"{folder / 'trajectory.h5'}: its episode's length differs from its json")
        except (OSError, KeyError, IndexError) as e:
            raise InputError(f"{folder / 'trajectory.h5'}: unreadable ({str(e).splitlines()[0]})") from None

    def _set_aside(self, outcome_json: Path, problem: str) -> None:
        """Move a damaged attempt (outcome and episode) to attempts/.damaged/ so that it is redone."""
        damaged = self.attempts / ".damaged"
        damaged.mkdir(exist_ok=True)
        n = 0
        while (damaged / f"{outcome_json.stem}.{n}").exists():
            n += 1
        dest = damaged / f"{outcome_json.stem}.{n}"
        dest.mkdir()
        episode = self.attempts / outcome_json.stem
        if episode.exists():
            os.replace(episode, dest / "episode")
        os.replace(outcome_json, dest / outcome_json.name)
        log.warning("warning: %s; moved to %s, the attempt runs again", problem, dest)

    def adopt(self, failures: list[dict], wall_s: float) -> int:
        """Commit failed attempts that a run with these settings made elsewhere (another machine, whose
        folder is gone), with the ``wall_s`` seconds it had spent, so that only the other attempts run
        here. A success is never adopted: it needs its episode, and runs again as itself, its seed being
        its index's. Returns how many were adopted; none into a run that holds attempts already, which
        knows its own attempts better."""
        if holds_attempts(self.out):
            return 0
        names = {f.name for f in fields(Outcome)}
        for failure in failures:
            outcome = Outcome(**{k: v for k, v in failure.items() if k in names})
            write_json(self.attempts / f"{outcome.index:06d}.json", asdict(outcome))
        if failures:
            self.add_wall_time(wall_s)
        return len(failures)

    def commit(
        self,
        outcome: Outcome,
        episode: Episode | None,
        env_id: str,
        env_kwargs: dict,
        max_episode_steps: int,
        subtasks: list[str],
    ) -> None:
        name = f"{outcome.index:06d}"
        if episode is not None:
            folder = self.attempts / name
            if folder.exists():  # left by a run killed before its marker: not committed
                shutil.rmtree(folder)
            write_dataset(folder, env_id, env_kwargs, max_episode_steps, [episode], subtasks)
        write_json(self.attempts / f"{name}.json", asdict(outcome))

    def assemble(
        self, chosen: list[int], env_id: str, env_kwargs: dict, max_episode_steps: int, subtasks: list[str]
    ) -> Path:
        """Merge the chosen successes (attempt indices, in order) into ``trajectory.h5`` / ``.json``."""
        h5_tmp = self.out / ".trajectory.h5.tmp"
        episodes = []
        with h5py.File(h5_tmp, "w") as dst:
            for i, index in enumerate(chosen):
                folder = self.attempts / f"{index:06d}"
                with h5py.File(folder / "trajectory.h5", "r") as src:
                    src.copy(src["traj_0"], dst, name=f"traj_{i}")
                meta = json.loads((folder / "trajectory.json").read_text())["episodes"][0]
                upgrade_episode_meta(meta)  # an attempt committed before datasets recorded the rebuild
                episodes.append(dict(meta, episode_id=i))
        return publish_dataset(self.out, h5_tmp, env_id, env_kwargs, max_episode_steps, subtasks, episodes)

    def write_stats(self, stats: dict[str, Any]) -> None:
        write_json(self.out / "stats.json", stats)

    def stats(self) -> dict[str, Any] | None:
        path = self.out / "stats.json"
        return self._optional_json(path)

    def add_wall_time(self, seconds: float) -> None:
        """Wall time spent attempting, summed over the commands that worked on this run."""
        write_json(self.out / "wall_time.json", dict(wall_s=self.wall_time() + seconds))

    def wall_time(self) -> float:
        return recorded_wall_time(self.out)

    @staticmethod
    def _optional_json(path: Path) -> Any:
        """A file the run rewrites (stats, wall time): None if absent; if damaged, None and a warning."""
        if not path.is_file():
            return None
        try:
            return read_json(path)
        except InputError as e:
            log.warning("warning: %s; it is written anew", e)
            return None


def recorded_wall_time(out: Path) -> float:
    """The attempting time a generation run in ``out`` has recorded so far (0 if none, or damaged)."""
    recorded = RunStore._optional_json(out / "wall_time.json")
    return (
        float(recorded["wall_s"])
        if isinstance(recorded, dict) and isinstance(recorded.get("wall_s"), (int, float))
        else 0.0
    )


def holds_attempts(out: Path) -> bool:
    """Whether the run folder ``out`` holds a committed attempt (an ``attempts/<index>.json``)."""
    return any(f.stem.isdigit() for f in (Path(out) / "attempts").glob("*.json"))


def committed_outcomes(out: Path) -> list[dict]:
    """A finished run's committed outcomes in attempt order (read only; ``RunStore.done`` checks them)."""
    return sorted(
        (read_json(f) for f in (Path(out) / "attempts").glob("*.json") if f.stem.isdigit()), key=lambda o: o["index"]
    )


def read_adoption(path: Path) -> tuple[list[dict], float]:
    """The failed attempts and attempting seconds in an adoption file (``GenerateConfig.adopt``)."""
    data = read_json(path)
    require(data, path, {"outcomes": list, "wall_s": (int, float)})
    for i, outcome in enumerate(data["outcomes"]):
        require(outcome, path, OUTCOME_FIELDS)
        if outcome["success"]:
            raise InputError(f"{path}: outcomes[{i}] (attempt {outcome['index']}) succeeded; only failures are adopted")
    return data["outcomes"], float(data["wall_s"])


def settle(outcomes: dict[int, dict], num: int, max_attempts: int) -> tuple[list[int], int] | None:
    """If the committed outcomes decide the run: (the first ``num`` successes' indices, attempts
    counted); the run is decided once attempts 0..m are all committed and hold ``num`` successes,
    or m reaches ``max_attempts``. None while undecided."""
    chosen = []
    for i in range(max_attempts):
        if i not in outcomes:
            return None
        if outcomes[i]["success"]:
            chosen.append(i)
            if len(chosen) == num:
                return chosen, i + 1
    return chosen, max_attempts


def smoothness(vel_change_deg_s: np.ndarray) -> float:
    """The paper's smoothness: the mean of the largest ``SMOOTHNESS_TOP_FRACTION`` of the joint-velocity
    changes |qdot_{t+1} - qdot_t| (norm over the six arm joints, deg/s, between consecutive 50 ms
    control steps)."""
    top = np.sort(vel_change_deg_s)[::-1][: max(1, int(np.ceil(SMOOTHNESS_TOP_FRACTION * len(vel_change_deg_s))))]
    return float(top.mean())


def episode_smoothness(outcomes: list[dict]) -> list[float]:
    """``smoothness`` of each successful outcome, in order."""
    return [
        smoothness(np.asarray(o["vel_change_deg_s"], dtype=float))
        for o in outcomes
        if o["success"] and len(o["vel_change_deg_s"])
    ]


def run_stats(outcomes: list[dict]) -> dict[str, Any]:
    """attempts, successes, success_rate with its 95 % Wilson interval, failures by reason,
    smoothness_deg_s (pooled over every successful step), smoothness per successful episode with
    its mean and 95 % interval, sim_steps."""
    failures: dict[str, int] = {}
    for o in outcomes:
        if not o["success"]:
            failures[o["reason"]] = failures.get(o["reason"], 0) + 1
    changes = np.concatenate(
        [np.asarray(o["vel_change_deg_s"], dtype=float) for o in outcomes if o["success"]] or [np.zeros(0)]
    )
    per_episode = [round(v, 3) for v in episode_smoothness(outcomes)]
    mean, low, high = mean_interval(per_episode)
    successes = sum(o["success"] for o in outcomes)
    return dict(
        attempts=len(outcomes),
        successes=successes,
        success_rate=successes / len(outcomes) if outcomes else 0.0,
        success_ci95=list(wilson_interval(successes, len(outcomes))),
        failures=dict(sorted(failures.items())),
        smoothness_deg_s=smoothness(changes) if len(changes) else None,
        smoothness_episode_mean=None if not per_episode else mean,
        smoothness_episode_ci95=None if len(per_episode) < 2 else [low, high],
        smoothness_per_episode=per_episode,
        sim_steps=int(sum(o["steps"] for o in outcomes)),
    )
