"""Is every layout of a range still feasible, and where do the expert's variants part in
manipulability? (issue 35). Per layout (reset seeds ``--first-seed`` on), each named expert variant
runs from the same start state: its success or failure reason, its minimum manipulability (also as
a fraction of ``P_max``) and its minimum within each subtask. A JSON report and a one-line summary per variant.

    python scripts/diagnostics/layout_feasibility.py TASK --variants A B ... [--layout wide]
        [--layouts 20] [--first-seed 5000000] --out docs/results/layout_feasibility_TASK.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from atg_maniskill.agents import kinematics as kin
from atg_maniskill.demos.collect import attempt, demo_env_kwargs
from atg_maniskill.demos.expert import ExecutionFailure
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.files import write_json
from atg_maniskill.policy.phase import advance


def one_run(env, spec, variant: str, seed: int) -> dict:
    try:
        rec = attempt(env, spec, variant, seed, {}).recording
    except ExecutionFailure as failure:
        return dict(success=False, reason=failure.reason)
    w = kin.manipulability(np.asarray(rec.qpos)[:, :6].astype(np.float64))
    # the subtask in progress at each recorded state (one more than the steps): the policy's phase rule
    phase = np.minimum(np.r_[0, advance(0, np.asarray(rec.flags, dtype=bool))], len(spec.subtasks) - 1)
    by_subtask = {
        s.name: round(float(w[phase == k].min() / kin.MANIPULABILITY_MAX), 4)
        for k, s in enumerate(spec.subtasks)
        if (phase == k).any()
    }
    return dict(
        success=bool(rec.success[-1]),
        reason=None if rec.success[-1] else "not successful at the end",
        min_manipulability=round(float(w.min()), 5),
        min_manipulability_fraction=round(float(w.min() / kin.MANIPULABILITY_MAX), 4),
        min_fraction_by_subtask=by_subtask,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task")
    parser.add_argument("--variants", nargs="+", required=True, help="expert variants, from the task's spec")
    parser.add_argument("--layout", default="wide")
    parser.add_argument("--layouts", type=int, default=20, help="how many layouts (reset seeds)")
    parser.add_argument("--first-seed", type=int, default=5_000_000)
    parser.add_argument("--out", type=Path, required=True, help="JSON report")
    args = parser.parse_args()
    spec = load_spec(args.task)
    unknown = sorted(set(args.variants) - set(spec.expert))
    if unknown:
        raise SystemExit(f"error: {spec.path}: no expert variant {', '.join(unknown)} (has {', '.join(spec.expert)})")
    env = gym.make(spec.env_id, **demo_env_kwargs(False, args.layout))
    seeds = range(args.first_seed, args.first_seed + args.layouts)
    runs = {v: [dict(seed=s, **one_run(env, spec, v, s)) for s in tqdm(seeds, desc=v)] for v in args.variants}
    env.close()
    feasible = [any(runs[v][i]["success"] for v in args.variants) for i in range(len(seeds))]
    report = dict(
        task=args.task, layout=args.layout, seeds=[seeds[0], seeds[-1]], runs=runs, every_layout_feasible=all(feasible)
    )
    write_json(args.out, report)
    for v, rs in runs.items():
        ok = [r for r in rs if r["success"]]
        spread = (
            ", ".join(
                f"{s.name} {min(r['min_fraction_by_subtask'][s.name] for r in ok):.3f}-"
                f"{max(r['min_fraction_by_subtask'][s.name] for r in ok):.3f}"
                for s in spec.subtasks
            )
            if ok
            else ""
        )
        failures = sorted({r["reason"] for r in rs if not r["success"]})
        print(f"{v}: {len(ok)}/{len(rs)} succeeded; min manipulability / P_max by subtask: {spread} {failures or ''}")
    print(f"layouts with at least one feasible variant: {sum(feasible)}/{len(feasible)}")


if __name__ == "__main__":
    main()
