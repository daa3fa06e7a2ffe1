"""Where a beverage-placement policy fails: the can against the rack's slots, step by step (docs/policy.md).

The slots leave 3 mm of clearance around the can, so a place succeeds only if the policy brings the
can down within millimetres of a slot's centre. This plays the evaluation's episodes (same seeds as
``atg evaluate CKPT --seed 0``, so the same outcomes) and records, per episode:

- ``descent_off_mm``: the can's xy offset from the nearest slot centre (rack frame) when the held
  can first comes down to ``DESCENT_MM`` above the rack floor, after having been carried higher,
  ``descent_xy_mm`` the can's xy there (rack frame), which says which slot the descent aimed at, and
  ``descent_can_in_tcp_mm`` the can's position in the tcp's frame there (the grasp's offset, against
  the demos' from ``beverage_slots.py``), and with ``--demos DATASET`` ``descent_off_demos_grasp_mm``,
  the offset the can would have had there in the demos' grasp (their median can-in-tcp position):
  the arm's share of the miss, the rest being the grasp's;
- the outcome class: success, no grasp, held to the end above the rack (the arm hovers),
  dropped or knocked off (can tilted over or off the table), other.

    python scripts/diagnostics/beverage_failures.py CKPT --episodes 30 [--demos DATASET] --out R.json

``--inference-steps`` and ``--action-horizon`` replay the same checkpoint with other sampler
settings (evaluation-time levers).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
from beverage_slots import can_in_tcp_mm, descent_step, profile, slot_index

from atg_maniskill.envs.objects import meta
from atg_maniskill.files import write_json
from atg_maniskill.geometry import pose_to_matrix
from atg_maniskill.inputs import EXIT_BAD_INPUT, InputError
from atg_maniskill.policy.config import EvaluateConfig
from atg_maniskill.policy.rollout import Rollout, episode_seed

SLOT_CLEARANCE_MM = (meta("rack")["slot_inner"] / 2 - meta("can")["radius"]) * 1000
"""Gap between the can and a slot's wall when the can is centred (3 mm)."""
OUTCOMES = ("success", "no grasp", "held to the end above the rack", "dropped or knocked off", "other")


def classify(row: dict) -> str:
    """One of OUTCOMES."""
    if row["success"]:
        return OUTCOMES[0]
    if not row["grasp"]:
        return OUTCOMES[1]
    if row["final_z_mm"] < -100 or row["final_tilt_deg"] > 45:
        return OUTCOMES[3]
    if row["final_z_mm"] > 50 and row["held_at_end"]:
        return OUTCOMES[2]
    return OUTCOMES[4]


def episode(ro: Rollout, index: int, seed: int, demos_grasp_mm: np.ndarray | None = None) -> dict:
    """Play evaluation episode ``index`` and read the can against the slots at every step; with
    ``demos_grasp_mm`` (the can in the tcp's frame), also where that grasp would have put the can."""
    u = ro.env.unwrapped
    rack = meta("rack")
    slots, floor = np.asarray(rack["slots"]), rack["base_height"]
    log = []
    step = ro.env.step

    def logged_step(action):
        out = step(action)
        can_pose, tcp_pose = u.can.pose.raw_pose[0].numpy(), u.agent.tcp_pose.raw_pose[0].numpy()
        can, world_to_rack = pose_to_matrix(can_pose), np.linalg.inv(pose_to_matrix(u.rack.pose.raw_pose[0]))
        local = (world_to_rack @ can)[:3, 3]  # the can's origin in the rack frame
        nearest = slots[slot_index(local[:2], slots)]
        tilt = np.degrees(np.arccos(np.clip(can[2, 2], -1, 1)))  # the can's axis against the vertical
        log.append(
            dict(
                held=bool(out[-1]["subtask_0_grasp"][0]),
                xy=local[:2] * 1000,
                off=(local[:2] - nearest) * 1000,
                z=(local[2] - floor) * 1000,
                tilt=float(tilt),
                in_hand=can_in_tcp_mm(can_pose, tcp_pose),
                tcp=world_to_rack @ pose_to_matrix(tcp_pose),  # in the rack frame
            )
        )
        return out

    ro.env.step = logged_step
    try:
        record = ro.run(index, seed)
    finally:
        ro.env.step = step
    held = [t for t, s in enumerate(log) if s["held"]]
    row = dict(
        episode=index,
        seed=seed,
        success=record["success_once"],
        grasp=bool(held),
        held_at_end=log[-1]["held"],
        final_off_mm=np.round(log[-1]["off"], 1).tolist(),
        final_z_mm=round(log[-1]["z"], 1),
        final_tilt_deg=round(log[-1]["tilt"], 1),
    )
    if held:
        row["max_tilt_held_deg"] = round(max(log[t]["tilt"] for t in held), 1)
        t = descent_step(np.array([s["z"] for s in log]), np.array([s["held"] for s in log]))
        if t is not None:
            row.update(
                descent_step=t,
                descent_xy_mm=np.round(log[t]["xy"], 1).tolist(),
                descent_off_mm=np.round(log[t]["off"], 1).tolist(),
                descent_tilt_deg=round(log[t]["tilt"], 1),
                descent_can_in_tcp_mm=np.round(log[t]["in_hand"], 1).tolist(),
            )
            if demos_grasp_mm is not None:
                xy = (log[t]["tcp"] @ np.r_[demos_grasp_mm / 1000, 1.0])[:2]
                off = (xy - slots[slot_index(xy, slots)]) * 1000
                row["descent_off_demos_grasp_mm"] = np.round(off, 1).tolist()
    row["outcome"] = classify(row)
    return row


def _larger_axis(rows: list[dict], key: str) -> list[float]:
    return sorted(float(np.abs(r[key]).max()) for r in rows if key in r)


def summary(rows: list[dict]) -> dict:
    descents = _larger_axis(rows, "descent_off_mm")
    arm = _larger_axis(rows, "descent_off_demos_grasp_mm")
    return dict(
        episodes=len(rows),
        outcomes={k: sum(r["outcome"] == k for r in rows) for k in OUTCOMES},
        descended=len(descents),
        descent_max_axis_off_mm=[round(d, 1) for d in descents],
        descent_median_mm=round(float(np.median(descents)), 1) if descents else None,
        descent_within_3mm=sum(d <= SLOT_CLEARANCE_MM for d in descents),
        **(
            dict(
                descent_demos_grasp_median_mm=round(float(np.median(arm)), 1),
                descent_demos_grasp_within_3mm=sum(d <= SLOT_CLEARANCE_MM for d in arm),
            )
            if arm
            else {}
        ),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed, as atg evaluate's")
    parser.add_argument("--inference-steps", type=int, help="DDIM steps (default: the checkpoint's)")
    parser.add_argument("--action-horizon", type=int, help="actions executed per chunk (default: the checkpoint's)")
    parser.add_argument(
        "--demos", type=Path, help="the policy's training dataset: also where the demos' grasp would have put the can"
    )
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    try:
        demos = profile(args.demos) if args.demos else None
        ro = Rollout(EvaluateConfig(args.checkpoint, episodes=args.episodes, seed=args.seed, workers=1), threads=1)
    except InputError as e:  # a missing, damaged or foreign checkpoint: one line, no traceback
        print(f"error: {e}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    if ro.summary["task"] != "beverage_placement":
        parser.error(f"{args.checkpoint}: a {ro.summary['task']} policy; this script reads beverage placement's rack")
    overrides = dict(inference_steps=args.inference_steps, action_horizon=args.action_horizon)
    ro.policy.cfg = dataclasses.replace(ro.policy.cfg, **{k: v for k, v in overrides.items() if v})
    grasp = np.asarray(demos["descent_can_in_tcp_mm"]["median"]) if demos else None
    rows = []
    for i in range(args.episodes):
        rows.append(episode(ro, i, episode_seed(args.seed, i), grasp))
        print(json.dumps(rows[-1]), flush=True)
    ro.close()
    result = dict(
        checkpoint=str(args.checkpoint),
        policy=dataclasses.asdict(ro.policy.cfg),
        demos_can_in_tcp_mm=demos["descent_can_in_tcp_mm"] if demos else None,
        summary=summary(rows),
        episodes=rows,
    )
    write_json(args.out, result)
    print(json.dumps(result["summary"]))


if __name__ == "__main__":
    main()
