"""Offline discriminator synthesis (``--backend synth``): readable NumPy code written from the
source demos themselves, with thresholds fitted to them (never to the recorded boundaries).

Per subtask kind, the evidence used:
- grasp(obj): the gripper is closed and the object has risen above its resting height;
- place(target) / hang(target): the carried object (the previous grasp's) sits, in the target's
  frame, inside the region where the demos let go of it, the gripper has opened past its grip on
  the object, and the object is still. A target that takes several objects is a container: there an
  object counts as placed within its own footprint radius of where the demos placed any of them,
  since an object held off its centre pivots in the grasp, and a round one rolls, and lands off the
  demos' spot;
- press(obj): the tcp, in the object's frame, is as low as the demos pushed it, over its axis;
- pour(target): the fraction of particles inside the region where the demos' tea ended, in the
  target's frame, reaches the fraction the task states.
"""

from __future__ import annotations

import numpy as np

from atg_maniskill.decompose.state import demo_states
from atg_maniskill.envs.spec import TaskSpec

CLOSED = -0.9
"""Gripper commands at or below this are 'closed' (partial openings like -0.15 are not)."""

HELPERS = '''
def rotate_into(quat, vector):
    """Rotate ``vector`` by the inverse of the unit quaternion ``quat`` (w, x, y, z)."""
    w, x, y, z = quat
    u = np.array([-x, -y, -z])
    t = 2.0 * np.cross(u, vector)
    return vector + w * t + np.cross(u, t)


def in_frame(frame_pose, point):
    """``point`` (world) expressed in the frame of ``frame_pose`` (p + wxyz, world)."""
    return rotate_into(frame_pose[3:], np.asarray(point) - frame_pose[:3])
'''


def _rotate_into(quat: np.ndarray, vector: np.ndarray) -> np.ndarray:
    w, x, y, z = quat
    u = np.array([-x, -y, -z])
    t = 2.0 * np.cross(u, vector)
    return vector + w * t + np.cross(u, t)


def _local(frame_pose: np.ndarray, point: np.ndarray) -> np.ndarray:
    return _rotate_into(frame_pose[3:], np.asarray(point) - frame_pose[:3])


def _fmt(v) -> str:
    return f"{float(v):.4f}"


def _vec(v) -> str:
    return "np.array([" + ", ".join(_fmt(x) for x in v) + "])"


def _release_steps(states: list[dict], after: int) -> int | None:
    """First step after ``after`` at which a closed gripper is commanded open."""
    for t in range(after + 1, len(states)):
        if states[t]["gripper"] > CLOSED and states[t - 1]["gripper"] <= CLOSED:
            return t
    return None


def _close_step(states: list[dict], after: int) -> int | None:
    for t in range(after + 1, len(states)):
        if states[t]["gripper"] <= CLOSED and (t == 0 or states[t - 1]["gripper"] > CLOSED):
            return t
    return None


def _landing_regions(spec: TaskSpec, demos: list[list[dict]]) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per place/hang subtask: the box (lo, hi), in its target's frame, where the demos' carried object
    went after the fingers let go of it (until the next grasp, or 2 s, or the end), widened by 2 cm
    across and 1.5 cm up and down."""
    regions, cursor, carried = {}, [0] * len(demos), None
    for k, sub in enumerate(spec.subtasks):
        if sub.kind == "grasp":
            carried = sub.object
            cursor = [_close_step(d, c) or c for d, c in zip(demos, cursor)]
        elif sub.kind in ("place", "hang"):
            if carried is None:
                raise ValueError(f"{spec.name}: {sub.kind} subtask {sub.name!r} has no grasp before it")
            points = []
            for i, d in enumerate(demos):
                release = _release_steps(d, cursor[i])
                if release is None:
                    raise ValueError(f"{spec.name}: demo {i} never lets go of the {carried} for {sub.name!r}")
                stop = min(_close_step(d, release) or len(d), release + 40, len(d))
                points += [_local(s[f"{sub.object}_pose"], s[f"{carried}_pose"][:3]) for s in d[release:stop]]
                cursor[i] = release
            margin = np.array([0.02, 0.02, 0.015])
            regions[k] = (np.min(points, axis=0) - margin, np.max(points, axis=0) + margin)
            carried = None
    return regions


def synthesize(spec: TaskSpec, demos: list[list[dict]]) -> str:
    """Python source with one ``subtask_<k>_<name>(state) -> bool`` per subtask."""
    out = [
        f'"""Subtask discriminators for {spec.name}, written by `atg decompose --backend synth` from '
        f'{len(demos)} source demos.\n\n{_state_doc()}"""\n',
        HELPERS,
    ]
    cursor = [0] * len(demos)  # per demo: where the previous subtask's evidence was found
    regions = _landing_regions(spec, demos)
    carried: str | None = None
    for k, sub in enumerate(spec.subtasks):
        name = f"subtask_{k}_{sub.name}"
        obj, ref = f'state["{sub.object}_pose"]', sub.object
        if sub.kind == "grasp":
            rest = np.median([d[0][f"{sub.object}_pose"][2] for d in demos])
            lifts = []
            for i, d in enumerate(demos):
                close = _close_step(d, cursor[i]) or cursor[i]
                release = _release_steps(d, close) or len(d) - 1
                z = np.array([s[f"{sub.object}_pose"][2] for s in d[close : release + 1]])
                lifts.append(z.max() - rest)
                cursor[i] = close
            lift = float(np.clip(0.1 * min(lifts), 0.005, 0.02))
            body = (
                f'    """grasp({ref}): the gripper is closed and the {ref} has risen {lift * 100:.1f} cm above its\n'
                f'    resting height ({rest:.3f} m; 10 % of the smallest lift in the demos)."""\n'
                f'    return bool(state["gripper"] <= {CLOSED} and {obj}[2] > {_fmt(rest + lift)})\n'
            )
            carried = sub.object
        elif sub.kind in ("place", "hang"):
            if carried is None:
                raise ValueError(f"{spec.name}: {sub.kind} subtask {sub.name!r} has no grasp before it")
            grips, spins = [], []
            for i, d in enumerate(demos):
                release = _release_steps(d, cursor[i])
                grips.append(
                    float(np.median([s["gripper_opening"] for s in d[max(cursor[i], release - 10) : release]]))
                )
                spins.append(float(d[-1][f"{carried}_angvel"]))
                cursor[i] = release
            lo, hi = regions[k]
            where = "where the demos let go of it"
            pooled = [regions[j] for j, other in enumerate(spec.subtasks) if other.object == ref and j in regions]
            if len(pooled) > 1:  # a container
                pivot = np.array([1, 1, 0]) * max(0.0, spec.objects[carried].footprint - 0.02)
                lo, hi = np.min([r[0] for r in pooled], axis=0) - pivot, np.max([r[1] for r in pooled], axis=0) + pivot
                where = "within its footprint radius of anywhere\n    the demos put an object"
            opening = max(grips) + 0.003
            vmax = 0.05  # settled, not frozen (contact jitter and small bounces stay under it)
            still = f'np.linalg.norm(state["{carried}_vel"]) < {_fmt(vmax)}'
            # a dropped object bounces and a hanging one swings: its spin must settle too
            spin = np.clip(2 * max(spins) + 0.05, 0.1, 0.3) if sub.kind == "hang" else 0.5
            still += f' and state["{carried}_angvel"] < {_fmt(spin)}'
            body = (
                f'    """{sub.kind}({ref}): the {carried} is {where} in the {ref}\'s frame,\n'
                f'    the fingers have opened past their grip on it ({max(grips) * 1000:.0f} mm) and it is still."""\n'
                f'    local = in_frame(state["{ref}_pose"], state["{carried}_pose"][:3])\n'
                f"    inside = bool(np.all(local >= {_vec(lo)}) and np.all(local <= {_vec(hi)}))\n"
                f'    released = bool(state["gripper"] > {CLOSED} and state["gripper_opening"] > {_fmt(opening)})\n'
                f"    return inside and released and bool({still})\n"
            )
            carried = None
        elif sub.kind == "press":
            lows, radial = [], []
            for d in demos:
                local = np.array([_local(s[f"{ref}_pose"], s["tcp_pose"][:3]) for s in d])
                lows.append(local[:, 2].min())
                radial.append(np.linalg.norm(local[np.argmin(local[:, 2]), :2]))
            z_press = max(lows) + 0.001
            body = (
                f'    """press({ref}): the tcp is over the {ref}\'s axis (within 2 cm) and as low in its frame as\n'
                f'    the demos pushed ({z_press * 1000:.1f} mm)."""\n'
                f'    local = in_frame(state["{ref}_pose"], state["tcp_pose"][:3])\n'
                f"    return bool(local[2] <= {_fmt(z_press)} and np.linalg.norm(local[:2]) < 0.02)\n"
            )
        elif sub.kind == "pour":
            if sub.threshold is None:
                raise ValueError(f"{spec.name}: pour subtask {sub.name!r} needs a threshold (fraction) in the spec")
            ends = []
            for d in demos:
                if "particles" not in d[-1]:
                    raise ValueError(f"{spec.name}: pour subtask {sub.name!r} but the demos record no particles")
                local = np.array([_local(d[-1][f"{ref}_pose"], p) for p in d[-1]["particles"]])
                ends.append(local[np.linalg.norm(local[:, :2], axis=1) < 0.15])
            local = np.concatenate(ends)
            radius = float(np.percentile(np.linalg.norm(local[:, :2], axis=1), 95)) + 0.003
            top = float(local[:, 2].max()) + 0.01
            body = (
                f'    """pour({ref}): at least {sub.threshold:.0%} of the particles are inside the {ref}: within\n'
                f"    {radius * 100:.1f} cm of its axis and {top * 100:.1f} cm of its base, "
                f'where the demos\' tea ended."""\n'
                f"    inside = 0\n"
                f'    for particle in state["particles"]:\n'
                f'        local = in_frame(state["{ref}_pose"], particle)\n'
                f"        inside += int(np.linalg.norm(local[:2]) <= {_fmt(radius)} "
                f"and -0.005 <= local[2] <= {_fmt(top)})\n"
                f'    return inside >= {sub.threshold} * len(state["particles"])\n'
            )
        else:
            raise ValueError(f"{spec.name}: no synthesis rule for subtask kind {sub.kind!r}")
        out.append(f"\ndef {name}(state):\n{body}")
    return "\n".join(out)


def _state_doc() -> str:
    from atg_maniskill.decompose import state

    return state.__doc__.strip()


def load_demo_states(folder) -> list[list[dict]]:
    """State dicts of every demo in a dataset folder."""
    from atg_maniskill.demos.dataset_reader import read_dataset

    _, episodes = read_dataset(folder, body_states=True)
    return [demo_states(ep, ep["body_states"]) for ep in episodes]
