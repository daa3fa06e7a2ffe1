"""Which phases a policy's training observations show (issue 30: what the phase cue has seen).

A policy with the phase cue reads the subtask in progress, one-hot, at every observation (``policy/phase.py``).
It trains on observations 0 .. T - 1 of each demo (the ones actions follow), so a phase that appears in
none of them is an input it has never seen. "Every subtask done" (phase K) is one: a demo that ends at
its first successful step shows it only at its final observation, which no action follows. This counts,
per phase, the training observations and the demos that show it, as ``load_demos`` computes them.

    python scripts/diagnostics/phase_coverage.py DATASET SKILLS TASK --out R.json

``SKILLS`` is the skill library the dataset's discriminators come from (a harness ``skills/<key>/skills``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from atg_maniskill.cli import reported
from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.files import write_json
from atg_maniskill.policy.phase import PhaseSource, episode_phases


def coverage(phases: list[np.ndarray], actions: list[int], subtasks: int) -> dict:
    """Per phase 0 .. ``subtasks``: the training observations in it (each demo's first ``actions[i]``
    observations) and the demos that have at least one, with the phase at each demo's last training
    observation counted apart."""
    observations, demos, last = ([0] * (subtasks + 1) for _ in range(3))
    for phase, steps in zip(phases, actions, strict=True):
        seen = np.asarray(phase[:steps], dtype=int)
        for k, n in zip(*np.unique(seen, return_counts=True), strict=True):
            observations[k] += int(n)
            demos[k] += 1
        last[int(seen[-1])] += 1
    return dict(observations=observations, demos=demos, last_training_observation=last)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("skills", type=Path)
    parser.add_argument("task")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    spec = load_spec(args.task)
    source = PhaseSource.from_library(args.skills, spec)
    _, episodes = read_dataset(args.dataset, body_states=True)
    sandbox = source.sandbox(spec)
    try:
        phases = [episode_phases(sandbox, ep) for ep in episodes]
    finally:
        sandbox.close()
    report = dict(
        dataset=str(args.dataset),
        task=args.task,
        episodes=len(episodes),
        phases=[*(s.name for s in spec.subtasks), "every subtask done"],
        **coverage(phases, [len(ep["tcp_cmd"]) for ep in episodes], len(spec.subtasks)),
    )
    write_json(args.out, report)
    print(f"{args.task}: training observations per phase {report['observations']}, demos {report['demos']}")


if __name__ == "__main__":
    sys.exit(reported(main))
