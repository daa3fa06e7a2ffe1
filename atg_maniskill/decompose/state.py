"""The state dict that discriminators see, one per control step of a demo (paper: d_i(s_t)).

Keys (world frame; poses are p + wxyz; the state at step t is the one *after* action t):

- ``t``: step index; ``tcp_pose`` (7,); ``gripper``: the gripper command of step t (+1 open .. -1
  closed); ``gripper_opening``: distance between the pads (m);
- ``<object>_pose`` (7,), ``<object>_vel`` (3,) linear velocity (m/s) and ``<object>_angvel`` ()
  angular speed (rad/s) for every task object (velocities as the simulator reports them);
- ``particles`` (N, 3): positions of loose particles (the tea), for tasks that have them.
"""

from __future__ import annotations

import re

import numpy as np

PARTICLE = re.compile(r"particle_(\d+)$")


def step_state(
    t: int, tcp_pose: np.ndarray, gripper: float, qpos: np.ndarray, bodies: dict[str, np.ndarray], objects: list[str]
) -> dict[str, np.ndarray]:
    """The state after action ``t``: the tcp pose, the gripper command of step t, the robot's qpos
    (8,) and the simulator states (13,) of the bodies (objects and particles) after the action."""
    s = {
        "t": np.array(float(t)),
        "tcp_pose": np.asarray(tcp_pose),
        "gripper": np.array(gripper),
        "gripper_opening": np.array(qpos[-2:].sum()),
    }
    for n in objects:
        s[f"{n}_pose"] = bodies[n][:7]
        s[f"{n}_vel"] = bodies[n][7:10]
        s[f"{n}_angvel"] = np.array(np.linalg.norm(bodies[n][10:13]))
    found = sorted((int(m.group(1)), n) for n in bodies if (m := PARTICLE.match(n)))
    if found:
        s["particles"] = np.stack([bodies[n][:3] for _, n in found])
    return s


def demo_states(arrays: dict, body_states: dict[str, np.ndarray]) -> list[dict[str, np.ndarray]]:
    """States after each action of one demo: ``read_dataset(..., body_states=True)`` arrays
    (body states: p, q, linear and angular velocity: (T+1, 13)) -> a list of T dicts."""
    objects = list(arrays["object_poses"])
    return [
        step_state(
            t,
            arrays["tcp_pose"][t + 1],
            arrays["gripper_cmd"][t],
            arrays["qpos"][t + 1],
            {n: b[t + 1] for n, b in body_states.items()},
            objects,
        )
        for t in range(len(arrays["actions"]))
    ]


def recording_states(rec, objects: list[str], start: int, stop: int) -> list[dict[str, np.ndarray]]:
    """States after actions ``start .. stop-1`` of a live ``demos.expert.Recording``."""
    out = []
    for t in range(start, stop):
        snap = rec.states[t + 1]
        bodies = dict(snap["actors"])
        bodies.update({n: a[:13] for n, a in snap["articulations"].items()})
        out.append(step_state(t, rec.tcp_pose[t + 1], rec.gripper_cmd[t], rec.qpos[t + 1], bodies, objects))
    return out
