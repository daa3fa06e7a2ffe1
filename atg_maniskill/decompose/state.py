"""The state dict that discriminators see, one per control step of a demo (paper: d_i(s_t)).

Keys (world frame; poses are p + wxyz; the state at step t is the one *after* action t):

- ``t``: step index; ``tcp_pose`` (7,); ``gripper``: the gripper command of step t (+1 open .. -1
  closed); ``gripper_opening``: distance between the pads (m);
- ``<object>_pose`` (7,) and ``<object>_vel`` (3,) linear velocity (m/s) for every task object,
  ``<object>_angvel`` () angular speed (rad/s);
- ``particles`` (N, 3): positions of loose particles (the tea), for tasks that have them.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

PARTICLE_PREFIX = "tea_"


def demo_states(arrays: dict, env_states_actors: dict[str, np.ndarray] | None, dt: float) -> list[dict[str, np.ndarray]]:
    """States after each action of one demo (``read_dataset`` arrays): a list of T dicts."""
    T = len(arrays["actions"])
    poses = arrays["object_poses"]
    particles = None
    if env_states_actors:
        names = sorted((n for n in env_states_actors if n.startswith(PARTICLE_PREFIX)), key=lambda n: int(n[len(PARTICLE_PREFIX):]))
        if names:
            particles = np.stack([env_states_actors[n][:, :3] for n in names], axis=1)  # (T+1, N, 3)
    vel = {n: np.diff(p[:, :3], axis=0) / dt for n, p in poses.items()}  # (T, 3): motion during step t
    angvel = {}
    for n, p in poses.items():
        r = Rotation.from_quat(p[:, 3:], scalar_first=True)
        angvel[n] = (r[:-1].inv() * r[1:]).magnitude() / dt
    states = []
    for t in range(T):
        s = {"t": np.array(float(t)), "tcp_pose": arrays["tcp_pose"][t + 1],
             "gripper": np.array(arrays["gripper_cmd"][t]), "gripper_opening": np.array(arrays["qpos"][t + 1, -2:].sum())}
        for n, p in poses.items():
            s[f"{n}_pose"] = p[t + 1]
            s[f"{n}_vel"] = vel[n][t]
            s[f"{n}_angvel"] = np.array(angvel[n][t])
        if particles is not None:
            s["particles"] = particles[t + 1]
        states.append(s)
    return states
