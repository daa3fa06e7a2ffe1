"""``atg replay``: ManiSkill's replay tool on our datasets, with every saved trajectory checked.

ManiSkill's tool (``mani_skill.trajectory.replay_trajectory``) converts a dataset to other observation
and control modes by replaying it. Two things keep that exact here:

- the dataset's ``trajectory.json`` is brought to the current format first
  (``dataset_reader.upgrade_dataset_json``), so every episode resets with the scene rebuild it was recorded
  with;
- the file the tool saves is checked episode by episode against its source (``check_replayed``),
  which repairs what ManiSkill 3.0.1 gets wrong:
  - it does not clear its recording buffer after a failed replay unless the next reset rebuilds the
    scene, so a saved trajectory can begin with the failed episode's steps: they are cut off;
  - with ``--use-first-env-state`` (or ``--use-env-states``) it records the source's second state
    as the first one, though the replay starts from the first: the first state is put back.
  A saved trajectory that matches no source episode is dropped, and the command then fails instead
  of leaving a wrong file.

``<saved>.replay.json`` reports per source episode whether its replay was saved.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from atg_maniskill.demos.dataset_reader import check_trajectory_file, read_trajectory_json, upgrade_dataset_json
from atg_maniskill.files import write_json
from atg_maniskill.inputs import InputError

log = logging.getLogger(__name__)

STATE_ATOL = 1e-6
"""Largest difference between a replay's first state and its source's (both float32 from the same reset)."""


class ReplayError(InputError):
    """The dataset to replay is missing or not in ManiSkill's format."""


class ReplayMismatchError(RuntimeError):
    """The replay tool saved trajectories that match no source episode (they were dropped)."""


CUT_PREFIX = "began with a failed replay's steps (ManiSkill's recording buffer); cut back to its own steps"
FIRST_STATE = "recorded the source's second state as its first (ManiSkill's --use-first-env-state); put the first back"


@dataclass
class ReplayCheck:
    """The saved file against its source: which source episodes it holds, which were repaired and how,
    which saved trajectories matched nothing and were dropped."""

    saved: list[int] = field(default_factory=list)
    """Source episode ids, in the saved file's order."""
    repaired: dict[int, list[str]] = field(default_factory=dict)
    """Source episode id -> what was wrong with its saved trajectory (``CUT_PREFIX``, ``FIRST_STATE``)."""
    dropped: list[int] = field(default_factory=list)
    """Indices (in the tool's output) of the trajectories that matched no source episode."""


def _flat_states(group: h5py.Group) -> np.ndarray:
    """``env_states`` of one trajectory as (T+1, D), actors then articulations, by name."""
    parts = [
        group[kind][name][()].reshape(len(group[kind][name]), -1)
        for kind in sorted(group)
        for name in sorted(group[kind])
    ]
    return np.concatenate(parts, axis=1)


def _steps(group: h5py.Group) -> int:
    return len(group["actions"])


def _match(out: h5py.Group, src: h5py.Group, same_actions: bool, recorded_first: int) -> int | None:
    """The step at which ``out`` (a saved trajectory) starts replaying ``src``, or None if it doesn't.

    0 is a clean trajectory. A later step is where the upstream buffer bug left a failed replay's
    steps in front. The saved state there is ``src``'s state number ``recorded_first`` (0, or 1 where
    the tool records the second state in place of the first)."""
    out_states = _flat_states(out["env_states"])
    src_states = _flat_states(src["env_states"])
    if out_states.shape[1] != src_states.shape[1]:
        return None
    first = src_states[min(recorded_first, len(src_states) - 1)]
    starts = np.flatnonzero(np.abs(out_states - first).max(axis=1) <= STATE_ATOL)
    for start in starts:
        if not same_actions:
            return int(start)
        actions = out["actions"][int(start) :]
        if len(actions) == _steps(src) and np.array_equal(actions, src["actions"][()]):
            return int(start)
    return None


def _copy_from(src: h5py.Group, dst: h5py.Group, start: int) -> None:
    """Copy trajectory ``src`` into ``dst`` from step ``start`` on (every per-step array is sliced)."""
    for name, item in src.items():
        if isinstance(item, h5py.Group):
            _copy_from(item, dst.create_group(name), start)
        else:
            dst.create_dataset(name, data=item[start:])


def check_replayed(source_h5: Path, output_h5: Path, same_actions: bool, recorded_first: int = 0) -> ReplayCheck:
    """Check (and, where needed, rewrite atomically) the replay tool's ``output_h5`` against ``source_h5``.

    Saved trajectories come in source order (the tool replays episodes in order and saves some), so
    each is matched with the next source episode of its seed from which it replays: the same first
    state and, when actions were replayed as they are (``same_actions``), the same length and actions.
    ``recorded_first``: 1 where the tool recorded the source's second state as the first (see ``_match``).
    """
    source_json, output_json = source_h5.with_suffix(".json"), output_h5.with_suffix(".json")
    sources = json.loads(source_json.read_text())["episodes"]
    out_info = json.loads(output_json.read_text())
    check, kept = ReplayCheck(), []
    with h5py.File(source_h5, "r") as src_file, h5py.File(output_h5, "r") as out_file:
        cursor = 0
        for k, ep in enumerate(out_info["episodes"]):
            group = out_file[f"traj_{ep['episode_id']}"]
            seed = ep.get("reset_kwargs", {}).get("seed", ep.get("episode_seed"))
            found = None
            for j in range(cursor, len(sources)):
                if sources[j]["episode_seed"] != seed:
                    continue
                start = _match(group, src_file[f"traj_{sources[j]['episode_id']}"], same_actions, recorded_first)
                if start is not None:
                    found = (j, start)
                    break
            if found is None:
                check.dropped.append(k)
                continue
            j, start = found
            cursor = j + 1
            episode_id = sources[j]["episode_id"]
            check.saved.append(episode_id)
            wrong = ([CUT_PREFIX] if start else []) + ([FIRST_STATE] if recorded_first else [])
            if wrong:
                check.repaired[episode_id] = wrong
            kept.append((ep, group.name, start, f"traj_{episode_id}" if recorded_first else None))
        if not check.repaired and not check.dropped:
            return check
        tmp_h5 = output_h5.with_name(f".{output_h5.name}.tmp")
        episodes = []
        with h5py.File(tmp_h5, "w") as dst:
            for i, (ep, name, start, first_from) in enumerate(kept):
                _copy_from(out_file[name], dst.create_group(f"traj_{i}"), start)
                if first_from is not None:  # the replay started from the source's first state
                    states = src_file[first_from]["env_states"]
                    for kind in states:
                        for body in states[kind]:
                            dst[f"traj_{i}/env_states/{kind}/{body}"][0] = states[kind][body][0]
                episodes.append(dict(ep, episode_id=i, elapsed_steps=_steps(out_file[name]) - start))
    os.replace(tmp_h5, output_h5)  # after the replay's own file is closed
    write_json(output_json, dict(out_info, episodes=episodes), indent=2)
    return check


def _output_path(args: Any, source_h5: Path, env_kwargs: dict[str, Any]) -> Path:
    """Where ManiSkill's tool saves: ``<stem>.<obs_mode>.<control_mode>.<sim_backend>.h5`` beside the source."""
    obs_mode = args.obs_mode or env_kwargs.get("obs_mode", "state")
    control_mode = args.target_control_mode or env_kwargs.get("control_mode", "pd_joint_pos")
    backend = args.sim_backend or env_kwargs.get("sim_backend", "physx_cpu")
    return source_h5.with_name(f"{source_h5.name.split('.')[0]}.{obs_mode}.{control_mode}.{backend}.h5")


def replay(argv: list[str]) -> dict[str, Any] | None:
    """Run ManiSkill's replay tool with ``argv`` (its own flags) on one of our datasets; with
    ``--save-traj``, check the saved file and return the per-episode report (also written beside it)."""
    from mani_skill.trajectory import replay_trajectory

    args = replay_trajectory.parse_args(argv)
    source_h5 = Path(args.traj_path)
    if source_h5.suffix != ".h5" or not source_h5.is_file() or not source_h5.with_suffix(".json").is_file():
        raise ReplayError(f"{source_h5}: no trajectory file with its .json beside it (ManiSkill's format)")
    # reads and checks the json first: a damaged one is one line, not the tool's traceback
    if note := upgrade_dataset_json(source_h5.with_suffix(".json")):
        log.warning("note: %s", note)
    check_trajectory_file(source_h5)  # shapes, ranges, env and ids: one line here, not the tool's AssertionError
    replay_trajectory.main(args)
    if not args.save_traj:
        return None
    source_info = read_trajectory_json(source_h5.with_suffix(".json"))
    env_kwargs = source_info["env_info"]["env_kwargs"]
    output_h5 = _output_path(args, source_h5, env_kwargs)
    control_mode = env_kwargs.get("control_mode", "pd_joint_pos")
    same_actions = args.target_control_mode in (None, control_mode)
    check = check_replayed(
        source_h5, output_h5, same_actions, recorded_first=int(args.use_first_env_state or args.use_env_states)
    )
    by_problem: dict[str, list[int]] = {}
    for episode_id, wrong in check.repaired.items():
        for problem in wrong:
            by_problem.setdefault(problem, []).append(episode_id)
    for problem, ids in by_problem.items():
        log.warning(
            "warning: %s: the saved replay of %d episode(s) %s (source episodes %s)",
            output_h5,
            len(ids),
            problem,
            ", ".join(map(str, ids)),
        )
    saved = set(check.saved)
    episodes = source_info["episodes"][: args.count]
    report = dict(
        source=str(source_h5),
        output=str(output_h5),
        control_mode=args.target_control_mode or control_mode,
        obs_mode=args.obs_mode,
        replayed=len(episodes),
        saved=len(saved),
        repaired={str(k): v for k, v in check.repaired.items()},
        dropped=len(check.dropped),
        episodes=[
            dict(episode_id=ep["episode_id"], seed=ep["episode_seed"], success=ep["episode_id"] in saved)
            for ep in episodes
        ],
    )
    report_path = output_h5.with_suffix(".replay.json")
    write_json(report_path, report)
    if check.dropped:
        raise ReplayMismatchError(
            f"{output_h5}: {len(check.dropped)} saved trajectories match no source episode of "
            f"{source_h5} and were dropped; the file now holds the {len(saved)} that do"
        )
    return report
