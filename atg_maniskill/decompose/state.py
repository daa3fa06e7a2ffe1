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


def demo_states(arrays: dict, body_states: dict[str, np.ndarray]) -> list[dict[str, np.ndarray]]:
    """States after each action of one demo: ``read_dataset(..., body_states=True)`` arrays
    (body states: p, q, linear and angular velocity: (T+1, 13)) -> a list of T dicts."""
    T = len(arrays["actions"])
    poses = arrays["object_poses"]
    found = sorted((int(m.group(1)), n) for n in body_states if (m := PARTICLE.match(n)))
    particles = np.stack([body_states[n][:, :3] for _, n in found], axis=1) if found else None  # (T+1, N, 3)
    states = []
    for t in range(T):
        s = {"t": np.array(float(t)), "tcp_pose": arrays["tcp_pose"][t + 1],
             "gripper": np.array(arrays["gripper_cmd"][t]), "gripper_opening": np.array(arrays["qpos"][t + 1, -2:].sum())}
        for n, p in poses.items():
            s[f"{n}_pose"] = p[t + 1]
            s[f"{n}_vel"] = body_states[n][t + 1, 7:10]
            s[f"{n}_angvel"] = np.array(np.linalg.norm(body_states[n][t + 1, 10:13]))
        if particles is not None:
            s["particles"] = particles[t + 1]
        states.append(s)
    return states
