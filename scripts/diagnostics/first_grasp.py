"""Where a policy's first grasp fails: the tcp against the grasped object when the gripper first closes,
beside where the training demos close (issue 30's storage box T0 diagnosis, docs/policy.md).

A long task's policy that never completes its first grasp learns nothing after it. This plays the
evaluation's first episodes (the same seeds as ``atg evaluate CKPT --seed 0``) for ``--steps`` steps
each, long enough for the demos' first grasp, and records per episode:

- ``close_step``: the first step whose gripper command closes (below 0), or none;
- ``close_offset_mm``: the tcp's position in the first subtask's object frame at that step;
- ``nearest_demo_mm``: its distance to the nearest demo's tcp in that frame at the demo's own first
  close (the demos' grasp points), and ``yaw_to_nearest_deg``, the tool's heading against that demo's;
- ``object_moved_mm``: how far the object was pushed before the close;
- ``close_xy_world_mm`` and ``object_xy_world_mm``: both in the world at the close; over the episodes,
  the slope of the one on the other (``close_follows_object_slope_xy``) is 1 for a policy that goes
  where the object is and 0 for one that goes to the same place whatever the layout;
- ``grasped``: the first subtask's flag within the steps played.

The demos' grasp points are few (``demo_grasp_points``, distinct to the millimetre): each replays a
source segment in the object's frame, so a close far from all of them is a close away from the object.

A later grasp (``--subtask K``, e.g. T0's tea box after the soap's place) is read the same way from
the first close once subtask K - 1 is done (``previous_done_step``; ``reached`` counts the episodes
that get there), against each demo's n-th close, n the grasps up to K.

    python scripts/diagnostics/first_grasp.py CKPT --episodes 20 --out R.json [--subtask K] [--dataset D] [--replot]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np

from atg_maniskill.demos.dataset_reader import read_dataset
from atg_maniskill.envs.spec import TaskSpec
from atg_maniskill.files import write_json
from atg_maniskill.geometry import pose_in_frame
from atg_maniskill.inputs import EXIT_BAD_INPUT, InputError
from atg_maniskill.policy.config import EvaluateConfig
from atg_maniskill.policy.rollout import Rollout, episode_seed
from atg_maniskill.report import save_figure

Prepared = TypeVar("Prepared")


def heading_deg(T: np.ndarray) -> float:
    """The tool x axis's heading about the object's z axis."""
    return float(np.degrees(np.arctan2(T[1, 0], T[0, 0])))


def close_steps(gripper_cmd: np.ndarray) -> np.ndarray:
    """The steps at which the gripper command turns to closing (below 0), the first step included."""
    closed = np.asarray(gripper_cmd) < 0
    return np.flatnonzero(closed & ~np.r_[False, closed[:-1]])


def demo_grasps(dataset: Path, spec: TaskSpec, subtask: int) -> list[dict]:
    """Per demo: the step of its close for grasp subtask ``subtask`` (its n-th close, n counting the
    grasps up to it), and the tcp's position (mm) and heading in the grasped object's frame there."""
    grasped, nth = spec.subtasks[subtask].object, sum(s.kind == "grasp" for s in spec.subtasks[: subtask + 1])
    _, episodes = read_dataset(dataset)
    grasps = []
    for e in episodes:
        closes = close_steps(e["gripper_cmd"])
        if len(closes) < nth:
            continue  # a demo that never makes this grasp (none should)
        t = int(closes[nth - 1])
        T = pose_in_frame(e["tcp_pose"][t], e["object_poses"][grasped][t])
        grasps.append(dict(close_step=t, offset_mm=1000 * T[:3, 3], heading_deg=heading_deg(T)))
    if not grasps:
        raise InputError(f"{dataset}: no demo closes the gripper {nth} times")
    return grasps


def angle_between(a: float, b: float) -> float:
    return float(abs((a - b + 180) % 360 - 180))


def play(ro: Rollout, index: int, seed: int, before: Callable[[], dict]) -> list[dict]:
    """Play evaluation episode ``index``: per step, ``before()``'s reading of the state the command is
    given in, with the command's ``gripper`` and the step's success and subtask flags (``info``) added."""
    step, log = ro.env.step, []

    def logged_step(action):
        row = before()
        out = step(action)
        flags = {k: bool(v[0]) for k, v in out[-1].items() if k.startswith(("subtask_", "success"))}
        log.append(dict(row, gripper=float(action[-1]), info=flags))
        return out

    ro.env.step = logged_step
    try:
        ro.run(index, seed)
    finally:
        ro.env.step = step
    return log


def episode(ro: Rollout, index: int, seed: int, subtask: int, demos: list[dict]) -> dict:
    """Play evaluation episode ``index`` and read the tcp against the object at the grasp's first
    close: the first close of the episode for the first subtask, else the first once the subtask
    before it is done (``previous_done_step``)."""
    u, spec = ro.env.unwrapped, ro.spec
    grasped = spec.subtasks[subtask].object
    flag = f"subtask_{subtask}_{spec.subtasks[subtask].name}"

    def before() -> dict:
        obj, tcp = u.objects[grasped].pose.raw_pose[0].numpy(), u.agent.tcp_pose.raw_pose[0].numpy()
        return dict(T=pose_in_frame(tcp, obj), obj=obj[:3].copy(), tcp=tcp[:3].copy())

    log = [dict(s, held=s["info"][flag]) for s in play(ro, index, seed, before)]
    row = dict(episode=index, seed=seed, steps=len(log))
    start = 0
    if subtask:
        previous = f"subtask_{subtask - 1}_{spec.subtasks[subtask - 1].name}"
        start = next((t for t, s in enumerate(log) if s["info"][previous]), None)
        row["previous_done_step"] = start
        if start is None:
            return dict(row, grasped=False)
    row["grasped"] = any(s["held"] for s in log[start:])
    closes = [t for t, s in enumerate(log) if s["gripper"] < 0 and t >= start]
    points = np.array([d["offset_mm"] for d in demos])
    if closes:
        t = closes[0]
        offset = 1000 * log[t]["T"][:3, 3]
        distances = np.linalg.norm(points - offset, axis=1)
        nearest = int(np.argmin(distances))
        row.update(
            close_step=t,
            close_offset_mm=np.round(offset, 1).tolist(),
            nearest_demo_mm=round(float(distances[nearest]), 1),
            yaw_to_nearest_deg=round(angle_between(heading_deg(log[t]["T"]), demos[nearest]["heading_deg"]), 1),
            object_moved_mm=round(float(1000 * np.linalg.norm(log[t]["obj"] - log[start]["obj"])), 1),
            close_xy_world_mm=np.round(1000 * log[t]["tcp"][:2], 1).tolist(),
            object_xy_world_mm=np.round(1000 * log[t]["obj"][:2], 1).tolist(),
        )
    approach = log[start : closes[0] + 1] if closes else log[start:]  # up to the first close
    row["closest_to_a_demo_grasp_mm"] = round(
        float(min(np.linalg.norm(points - 1000 * s["T"][:3, 3], axis=1).min() for s in approach)), 1
    )
    return row


def summary(rows: list[dict], demos: list[dict]) -> dict:
    points = np.array([d["offset_mm"] for d in demos])
    closed = [r for r in rows if "close_step" in r]

    def median(values: list[float]) -> float | None:
        return round(float(np.median(values)), 1) if values else None

    reached = sum(r.get("previous_done_step", 0) is not None for r in rows)
    where = {}
    if len(closed) >= 3:  # does the close follow the object? slope 1 if it does, 0 if it ignores it
        tcp, obj = (np.array([r[k] for r in closed]) for k in ("close_xy_world_mm", "object_xy_world_mm"))
        where = dict(
            close_follows_object_slope_xy=[round(float(np.polyfit(obj[:, i], tcp[:, i], 1)[0]), 2) for i in (0, 1)],
            close_xy_world_spread_mm=np.round(tcp.std(0), 1).tolist(),
            object_xy_world_spread_mm=np.round(obj.std(0), 1).tolist(),
        )
    return dict(
        episodes=len(rows),
        reached=reached,
        grasped=sum(r["grasped"] for r in rows),
        closed=len(closed),
        never_closed=reached - len(closed),
        close_step_median=median([r["close_step"] for r in closed]),
        nearest_demo_mm_median={
            "grasped": median([r["nearest_demo_mm"] for r in closed if r["grasped"]]),
            "missed": median([r["nearest_demo_mm"] for r in closed if not r["grasped"]]),
        },
        object_moved_mm_median=median([r["object_moved_mm"] for r in closed]),
        **where,
        demos=len(demos),
        demo_close_step_median=median([d["close_step"] for d in demos]),
        demo_grasp_points=len(np.unique(np.round(points), axis=0)),
        demo_grasp_spread_mm=round(float(np.sqrt(((points - points.mean(0)) ** 2).sum(1).mean())), 1),
    )


def plot(result: dict, path: Path) -> None:
    """Per world axis, where the first close was against where the object was: on the diagonal, the
    policy went to the object; flat, it went to the same place whatever the layout."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    closed = [r for r in result["episodes"] if "close_step" in r]
    fig, axes = plt.subplots(1, 2, figsize=(8, 4))
    for i, (ax, name) in enumerate(zip(axes, "xy")):
        obj = [r["object_xy_world_mm"][i] for r in closed]
        for grasped, style in (
            (False, dict(c="tab:red", marker="x", label="missed")),
            (True, dict(c="tab:green", marker="o", label="grasped")),
        ):
            ax.scatter(
                [o for o, r in zip(obj, closed) if r["grasped"] == grasped],
                [r["close_xy_world_mm"][i] for r in closed if r["grasped"] == grasped],
                **style,
            )
        ax.axline((obj[0], obj[0]), slope=1, c="gray", lw=1, ls="--", label="at the object")
        ax.set(
            xlabel=f"{result['grasped_object']} {name} (mm, world)",
            ylabel=f"tcp {name} at the first close (mm)",
            title=f"slope {result['summary']['close_follows_object_slope_xy'][i]}",
        )
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{result['task']}: the first close against the {result['grasped_object']}, {len(closed)} episodes")
    fig.tight_layout()
    save_figure(fig, path)


def options(doc: str, subtask: tuple[int | None, str], steps_help: str, plot: Callable[[dict, Path], None]):
    """The options both diagnostics take (``subtask``: its default and help); with ``--replot``, draw the
    figure from the existing report and exit."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed, as atg evaluate's")
    parser.add_argument("--subtask", type=int, default=subtask[0], help=subtask[1])
    parser.add_argument("--steps", type=int, help=steps_help)
    parser.add_argument("--dataset", type=Path, help="the training demos (default: the checkpoint's own)")
    parser.add_argument("--out", type=Path, required=True, help="JSON report; its figure goes beside it (.png)")
    parser.add_argument("--replot", action="store_true", help="draw the figure from an existing --out, play nothing")
    args = parser.parse_args()
    if args.replot:
        plot(json.loads(args.out.read_text()), args.out.with_suffix(".png"))
        sys.exit(0)
    return args


def opened(args: argparse.Namespace, prepare: Callable[[Rollout, Path], Prepared]) -> tuple[Rollout, Prepared]:
    """The checkpoint's rollout and what ``prepare`` reads from it and the training demos; a missing,
    damaged or foreign checkpoint or dataset is one line and exit status 2, no traceback."""
    try:
        ro = Rollout(EvaluateConfig(args.checkpoint, episodes=args.episodes, seed=args.seed, workers=1), threads=1)
        return ro, prepare(ro, args.dataset or Path(ro.summary["dataset"]))
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)


def play_episodes(ro: Rollout, args: argparse.Namespace, one: Callable[[int, int], dict]) -> list[dict]:
    """``one(index, seed)`` for each of the evaluation's first episodes, each row printed as it comes."""
    rows = []
    for i in range(args.episodes):
        rows.append(one(i, episode_seed(args.seed, i)))
        print(json.dumps(rows[-1]), flush=True)
    ro.close()
    return rows


def write_report(out: Path, result: dict, plot: Callable[[dict, Path], None]) -> None:
    write_json(out, result)
    plot(result, out.with_suffix(".png"))
    print(json.dumps(result["summary"]))


def main() -> None:
    args = options(
        __doc__,
        (0, "the grasp subtask's index (default: the first)"),
        "steps played per episode (default: twice the demos' latest close)",
        plot,
    )

    def grasp_demos(ro: Rollout, dataset: Path) -> list[dict]:
        subtasks = ro.spec.subtasks
        if not 0 <= args.subtask < len(subtasks) or subtasks[args.subtask].kind != "grasp":
            raise InputError(f"{args.checkpoint}: {ro.summary['task']} has no grasp subtask {args.subtask}")
        return demo_grasps(dataset, ro.spec, args.subtask)

    ro, demos = opened(args, grasp_demos)
    ro.max_steps = args.steps or 2 * max(d["close_step"] for d in demos)
    rows = play_episodes(ro, args, lambda i, seed: episode(ro, i, seed, args.subtask, demos))
    result = dict(
        checkpoint=str(args.checkpoint),
        task=ro.summary["task"],
        subtask=args.subtask,
        grasped_object=ro.spec.subtasks[args.subtask].object,
        steps=ro.max_steps,
        summary=summary(rows, demos),
        episodes=rows,
    )
    write_report(args.out, result, plot)


if __name__ == "__main__":
    main()
