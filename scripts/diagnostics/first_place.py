"""Where a policy's first place fails: what becomes of the object it carries between the step its first
grasp holds and the gripper's first opening after it, against where the training demos let go (issue
30's storage box T0 diagnosis after the first grasp, docs/policy.md).

This plays the evaluation's first episodes (the same seeds as ``atg evaluate CKPT --seed 0``) for
``--steps`` steps each and records, per episode, for the place subtask ``--subtask`` (default: the
first place) and the grasp just before it:

- ``hold_step``: the first step the grasp's flag is up (none: ``outcome`` "never held");
- ``dropped_step``: the first step after it whose flag is down while the gripper still commands
  closed: the object slipped out on the way ("dropped");
- ``release_step``: the first step after the hold whose gripper command opens ("never released"
  without one);
- ``release_in_frame_mm``: the carried object's position in the place object's frame at the
  release, and ``nearest_demo_mm``, its distance to the nearest demo's at the demo's own release;
  ``tcp_in_frame_mm``, the tcp's there;
- ``final_in_frame_mm``: the carried object's position in that frame at the last step played;
- ``placed_step``: the first step the place subtask's flag is up ("placed"; else "released, not
  placed");
- for a policy that reads the subtask in progress (phase cue, object-frame actions):
  ``phase_at_release``, and ``phase_from_step``, the first step of each subtask as its discriminators
  saw it.

    python scripts/diagnostics/first_place.py CKPT --episodes 20 --out R.json [--subtask K] [--dataset D]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from first_grasp import close_steps, opened, options, play, play_episodes, write_report

from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.envs.objects import meta
from atg_maniskill.envs.spec import TaskSpec
from atg_maniskill.geometry import pose_in_frame
from atg_maniskill.inputs import InputError
from atg_maniskill.policy.rollout import Rollout
from atg_maniskill.report import save_figure

OUTCOMES = ("never held", "dropped", "never released", "released, not placed", "placed")


def place_subtask(spec: TaskSpec, index: int | None) -> int:
    """The place subtask to diagnose (default: the first), checked to follow a grasp."""
    if index is None:
        index = next((i for i, s in enumerate(spec.subtasks) if s.kind == "place"), -1)
    if not 0 < index < len(spec.subtasks):
        raise InputError(f"{spec.name}: no place subtask {index} after a grasp")
    if spec.subtasks[index].kind != "place" or spec.subtasks[index - 1].kind != "grasp":
        raise InputError(
            f"{spec.name}: subtask {index} is a {spec.subtasks[index].kind} after a "
            f"{spec.subtasks[index - 1].kind}, not a place after a grasp"
        )
    return index


def in_frame_mm(pose: np.ndarray, frame: np.ndarray) -> np.ndarray:
    return 1000 * pose_in_frame(pose, frame)[:3, 3]


def release_step(gripper_cmd: np.ndarray, nth: int) -> int | None:
    """The first step the gripper command opens (>= 0) after its ``nth`` close (1-based), or None."""
    closes = close_steps(gripper_cmd)
    if len(closes) < nth:
        return None
    opens = np.flatnonzero(np.asarray(gripper_cmd)[closes[nth - 1] :] >= 0)
    return int(closes[nth - 1] + opens[0]) if len(opens) else None


def demo_releases(dataset: Path, spec: TaskSpec, place: int) -> list[dict]:
    """Per demo: the step its gripper opens after the grasp before subtask ``place`` (the n-th close,
    n the grasps up to it), and the carried object's and tcp's positions (mm) in the place frame there."""
    carried, frame = spec.subtasks[place - 1].object, spec.subtasks[place].object
    nth = sum(s.kind == "grasp" for s in spec.subtasks[:place])
    _, episodes = read_dataset(dataset)
    releases = []
    for e in episodes:
        t = release_step(e["gripper_cmd"], nth)
        if t is None:
            continue  # a demo that never lets go of it (none should)
        box = e["object_poses"][frame][t]
        releases.append(
            dict(
                release_step=t,
                object_mm=in_frame_mm(e["object_poses"][carried][t], box),
                tcp_mm=in_frame_mm(e["tcp_pose"][t], box),
            )
        )
    if not releases:
        raise InputError(f"{dataset}: no demo lets go after its grasp of {carried}")
    return releases


def episode(ro: Rollout, index: int, seed: int, place: int, demos: list[dict]) -> dict:
    """Play evaluation episode ``index`` and follow the carried object from the hold to the release."""
    u, spec = ro.env.unwrapped, ro.spec
    carried, frame = spec.subtasks[place - 1].object, spec.subtasks[place].object
    grasp_flag = f"subtask_{place - 1}_{spec.subtasks[place - 1].name}"
    place_flag = f"subtask_{place}_{spec.subtasks[place].name}"

    def before() -> dict:
        box = u.objects[frame].pose.raw_pose[0].numpy()
        return dict(
            object_mm=in_frame_mm(u.objects[carried].pose.raw_pose[0].numpy(), box),
            tcp_mm=in_frame_mm(u.agent.tcp_pose.raw_pose[0].numpy(), box),
            phase=ro.tracker.phase if ro.tracker else None,
        )

    log = play(ro, index, seed, before)
    row = dict(episode=index, seed=seed, steps=len(log))
    held = [t for t, s in enumerate(log) if s["info"][grasp_flag]]
    placed = [t for t, s in enumerate(log) if s["info"][place_flag]]
    row["final_in_frame_mm"] = np.round(log[-1]["object_mm"], 1).tolist()
    if not held:
        return dict(row, outcome="never held")
    hold = held[0]
    release = next((t for t in range(hold, len(log)) if log[t]["gripper"] > 0), None)
    dropped = next(
        (t for t in range(hold, release or len(log)) if not log[t]["info"][grasp_flag] and log[t]["gripper"] < 0), None
    )
    row.update(hold_step=hold, dropped_step=dropped, release_step=release)
    if release is not None:
        points = np.array([d["object_mm"] for d in demos])
        at = log[release]["object_mm"]
        row.update(
            release_in_frame_mm=np.round(at, 1).tolist(),
            tcp_in_frame_mm=np.round(log[release]["tcp_mm"], 1).tolist(),
            nearest_demo_mm=round(float(np.linalg.norm(points - at, axis=1).min()), 1),
            phase_at_release=log[release]["phase"],
        )
    if ro.tracker:  # the first step each subtask was the one in progress, by the policy's own discriminators
        phases = [s["phase"] for s in log]
        row["phase_from_step"] = {p: phases.index(p) for p in sorted(set(phases))}
    row["placed_step"] = placed[0] if placed else None
    if placed:
        row["outcome"] = "placed"
    elif dropped is not None:
        row["outcome"] = "dropped"
    elif release is None:
        row["outcome"] = "never released"
    else:
        row["outcome"] = "released, not placed"
    return row


def summary(rows: list[dict], demos: list[dict]) -> dict:
    def median(values: list[float]) -> float | None:
        return round(float(np.median(values)), 1) if values else None

    released = [r for r in rows if r.get("release_step") is not None]
    points = np.array([d["object_mm"] for d in demos])
    return dict(
        episodes=len(rows),
        outcomes={o: sum(r["outcome"] == o for r in rows) for o in OUTCOMES},
        carry_steps_median=median([r["release_step"] - r["hold_step"] for r in released]),
        nearest_demo_mm_median={
            "placed": median([r["nearest_demo_mm"] for r in released if r["outcome"] == "placed"]),
            "not placed": median([r["nearest_demo_mm"] for r in released if r["outcome"] != "placed"]),
        },
        release_height_mm_median=median([r["release_in_frame_mm"][2] for r in released]),
        demos=len(demos),
        demo_carry_release_step_median=median([d["release_step"] for d in demos]),
        demo_release_height_mm_median=median([float(p[2]) for p in points]),
        demo_release_spread_mm=round(float(np.sqrt(((points - points.mean(0)) ** 2).sum(1).mean())), 1),
        demo_release_points=len(np.unique(np.round(points), axis=0)),
    )


def plot(result: dict, path: Path) -> None:
    """Top and side views in the place object's frame: the demos' releases and the policy's, by outcome."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"dropped": "tab:orange", "released, not placed": "tab:red", "placed": "tab:green"}
    demos = np.array(result["demo_releases_mm"])
    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
    for ax, (i, j) in zip(axes, ((0, 1), (0, 2))):
        ax.scatter(demos[:, i], demos[:, j], c="lightgray", s=12, label="demos' releases")
        for outcome, colour in colours.items():
            rows = [r for r in result["episodes"] if r["outcome"] == outcome and "release_in_frame_mm" in r]
            at = [r["release_in_frame_mm"] for r in rows]
            if at:
                at = np.array(at)
                ax.scatter(at[:, i], at[:, j], c=colour, s=20, label=outcome)
        ax.set(xlabel=f"{'xyz'[i]} in the {result['place_object']}'s frame (mm)", ylabel=f"{'xyz'[j]} (mm)")
    if result.get("place_object_inside_mm"):  # a container: its inside, seen from above
        x, y = (v / 2 for v in result["place_object_inside_mm"][:2])
        axes[0].add_patch(plt.Rectangle((-x, -y), 2 * x, 2 * y, fill=False, ec="tab:blue", label="inside"))
    axes[0].set_aspect("equal", adjustable="datalim")
    axes[0].legend(fontsize=8)
    counts = ", ".join(f"{k} {v}" for k, v in result["summary"]["outcomes"].items() if v)
    fig.suptitle(f"{result['task']}: the {result['carried_object']} at the release ({counts})", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def main() -> None:
    args = options(
        __doc__,
        (None, "the place subtask's index (default: the first place)"),
        "steps per episode (default: twice the demos' latest release)",
        plot,
    )

    def release_demos(ro: Rollout, dataset: Path) -> tuple[int, list[dict]]:
        place = place_subtask(ro.spec, args.subtask)
        return place, demo_releases(dataset, ro.spec, place)

    ro, (place, demos) = opened(args, release_demos)
    ro.max_steps = args.steps or 2 * max(d["release_step"] for d in demos)
    rows = play_episodes(ro, args, lambda i, seed: episode(ro, i, seed, place, demos))
    result = dict(
        checkpoint=str(args.checkpoint),
        task=ro.summary["task"],
        subtask=place,
        carried_object=ro.spec.subtasks[place - 1].object,
        place_object=ro.spec.subtasks[place].object,
        place_object_inside_mm=[1000 * v for v in meta(ro.spec.subtasks[place].object).get("inner", [])],
        steps=ro.max_steps,
        summary=summary(rows, demos),
        demo_releases_mm=np.round([d["object_mm"] for d in demos], 1).tolist(),
        episodes=rows,
    )
    write_report(args.out, result, plot)


if __name__ == "__main__":
    main()
