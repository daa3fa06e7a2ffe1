"""Which of the rack's slots a beverage-placement dataset puts the can in, whether the layout tells
which, and how the demos hold the can as it comes down (docs/policy.md, "Beverage placement, diagnosed").

The two source demos place into diagonally opposite slots, so generated demos are a mixture of two
place targets 17 cm apart. A policy that cannot tell from its observation which target a demo went
for must pick one itself; if it blended them, its descents would come down between the slots. This
reads, per demo, the slot the can ends in (rack frame, last step), the skills it was stitched from,
and how well the initial layout predicts the slot: the leave-one-out accuracy of a nearest-neighbour
guess on the can's position in the rack's frame, and on every pose together, against always guessing
the commonest slot. At each demo's descent (the held can first below ``DESCENT_MM`` above the rack floor
after having been carried higher) it reads the can's offset from its slot and the can's position in the
tcp's frame: how far the grasp leaves the can from where the gripper is, which a policy commanding
tcp poses must allow for. ``beverage_failures.py`` reads the same at a policy's descents.

    python scripts/diagnostics/beverage_slots.py DATASET [DATASET ...] --out R.json
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.envs.objects import meta
from atg_maniskill.files import write_json
from atg_maniskill.geometry import pose_in_frame, pose_to_matrix
from atg_maniskill.inputs import EXIT_BAD_INPUT, InputError

DESCENT_MM = 75.0
"""Can origin above the rack floor at which a descent is read (the walls stand 60 mm above the floor)."""


def descent_step(heights_mm: np.ndarray, held: np.ndarray) -> int | None:
    """The first step at which the held can is below ``DESCENT_MM`` after having been carried above
    it, or None."""
    peak = -np.inf
    for t in np.flatnonzero(held):
        peak = max(peak, heights_mm[t])
        if heights_mm[t] < DESCENT_MM < peak:
            return int(t)
    return None


def can_in_tcp_mm(can: np.ndarray, tcp: np.ndarray) -> np.ndarray:
    """The can's origin in the tcp's frame, in mm (both poses (7,): xyz + wxyz)."""
    return pose_in_frame(can, tcp)[:3, 3] * 1000


def slot_index(xy: np.ndarray, slots: np.ndarray) -> int:
    """Index of the slot centre nearest ``xy`` (both in the rack's frame)."""
    return int(np.argmin(np.linalg.norm(slots - xy, axis=1)))


def nearest_neighbour_accuracy(features: np.ndarray, labels: np.ndarray) -> float:
    """Leave-one-out accuracy of guessing each label as its nearest other sample's (features
    standardized per column)."""
    z = (features - features.mean(0)) / np.where(features.std(0) > 0, features.std(0), 1.0)
    d = np.linalg.norm(z[:, None] - z[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return float((labels[d.argmin(1)] == labels).mean())


def profile(folder: Path) -> dict:
    info, episodes = read_dataset(folder)
    if info["env_info"]["env_id"] != "ATG-BeveragePlacement-v1":
        raise InputError(f"{folder}: a dataset of {info['env_info']['env_id']}, not of beverage placement")
    slots, floor = np.asarray(meta("rack")["slots"]), meta("rack")["base_height"]
    rows, layouts, in_rack, offsets, in_hand = [], [], [], [], []
    for ep, arrays in zip(info["episodes"], episodes):
        can, rack = arrays["object_poses"]["can"], arrays["object_poses"]["rack"]
        local = np.array([pose_in_frame(c, r)[:3, 3] for c, r in zip(can, rack)])  # the can in the rack frame
        start, end = local[0, :2], local[-1, :2]
        # the state after action t is pose t + 1, with the flags of step t
        t = descent_step((local[1:, 2] - floor) * 1000, arrays["subtask_flags"][:, 0])
        if t is not None:
            offsets.append((local[t + 1, :2] - slots[slot_index(local[t + 1, :2], slots)]) * 1000)
            in_hand.append(can_in_tcp_mm(can[t + 1], arrays["tcp_pose"][t + 1]))
        rack_start = pose_to_matrix(rack[0])
        yaw = np.arctan2(rack_start[1, 0], rack_start[0, 0])
        rows.append(dict(episode=ep["episode_id"], skills=ep.get("skills"), slot=slot_index(end, slots)))
        layouts.append([*can[0, :2], *rack[0, :2], yaw, *start])
        in_rack.append(start)
    labels = np.array([r["slot"] for r in rows])
    counts = Counter(labels.tolist())
    by_grasp = Counter((r["skills"][0], r["slot"]) for r in rows if r["skills"])
    return dict(
        dataset=folder.name,
        demos=len(rows),
        slot_centres_mm=(slots * 1000).round(1).tolist(),
        demos_per_slot={str(k): v for k, v in sorted(counts.items())},
        slot_after_grasp_skill={f"{g} -> slot {s}": n for (g, s), n in sorted(by_grasp.items())},
        guess_commonest_slot=max(counts.values()) / len(rows),
        nearest_neighbour_can_in_rack_frame=nearest_neighbour_accuracy(np.array(in_rack), labels),
        nearest_neighbour_all_poses=nearest_neighbour_accuracy(np.array(layouts), labels),
        descents=len(offsets),
        descent_off_mm=spread(np.abs(np.array(offsets)).max(axis=1)) if offsets else None,
        descent_can_in_tcp_mm=spread(np.array(in_hand)) if in_hand else None,
    )


def spread(values: np.ndarray) -> dict:
    """Median, mean, standard deviation and range of ``values`` (per column), rounded to 0.1."""
    stats = dict(median=np.median(values, 0), mean=values.mean(0), std=values.std(0))
    stats |= dict(min=values.min(0), max=values.max(0))
    return {k: np.round(v, 1).tolist() for k, v in stats.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", type=Path, nargs="+")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    try:
        results = [profile(folder) for folder in args.datasets]
    except InputError as e:  # a missing, damaged or foreign dataset: one line, no traceback
        print(f"error: {e}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    write_json(args.out, results)
    for result in results:
        print(json.dumps({k: v for k, v in result.items() if k != "slot_centres_mm"}))


if __name__ == "__main__":
    main()
