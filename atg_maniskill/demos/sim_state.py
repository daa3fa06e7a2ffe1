"""ManiSkill's simulation state of one CPU env, read straight from the SAPIEN components.

Every recorded step stores the state ``env.get_state_dict()`` would give (the trajectory format's
``env_states``). ManiSkill builds it from a few torch tensors per object, about 0.1 ms on button
pressing and more with every object, which is a sixth of a generator step. The same numbers are
on the SAPIEN entities: a pose, the rigid body's velocities, an articulation's joint state. The
tcp pose, recorded beside the state, comes the same way.
``tests/demos/test_sim_state.py`` holds this reader bit-equal to ``get_state_dict`` on every task.
"""

from __future__ import annotations

import numpy as np

_ZERO_VELOCITY = np.zeros(6, dtype=np.float32)


class StateReader:
    """Reads the state of the scene as it is built now (make a new one after a reconfiguring reset)."""

    def __init__(self, env):
        u = env.unwrapped
        if u.num_envs != 1 or u.gpu_sim_enabled:
            raise ValueError("StateReader reads one CPU-simulated env; use env.get_state_dict() otherwise")
        registry = u.scene.state_dict_registry
        # ManiSkill leaves static actors out of the state; kinematic ones are stored with zero velocity.
        self._actors = [
            (a.name, a._objs[0], a._bodies[0] if a.px_body_type == "dynamic" else None)
            for a in registry.actors.values()
            if a.px_body_type != "static"
        ]
        self._articulations = [(a.name, a.root._objs[0], a._objs[0]) for a in registry.articulations.values()]
        self._tcp = u.agent.tcp._objs[0]

    def tcp_pose(self) -> np.ndarray:
        """The agent's tcp pose (7,) p + wxyz, as ``agent.tcp_pose.raw_pose[0]``."""
        pose = self._tcp.entity_pose
        return np.concatenate([pose.p, pose.q])

    def read(self) -> dict[str, dict[str, np.ndarray]]:
        """``{"actors": {name: (13,)}, "articulations": {name: (13 + 2 dof,)}}``, float32, as
        ``get_state_dict`` lays it out: pose (p, wxyz), linear and angular velocity[, qpos, qvel]."""
        state: dict[str, dict[str, np.ndarray]] = {}
        if self._actors:
            state["actors"] = {
                name: np.concatenate(
                    [
                        entity.pose.p,
                        entity.pose.q,
                        _ZERO_VELOCITY
                        if body is None
                        else np.concatenate([body.linear_velocity, body.angular_velocity]),
                    ]
                )
                for name, entity, body in self._actors
            }
        if self._articulations:
            state["articulations"] = {
                name: np.concatenate(
                    [
                        root.entity_pose.p,
                        root.entity_pose.q,
                        root.linear_velocity,
                        root.angular_velocity,
                        art.qpos,
                        art.qvel,
                    ]
                )
                for name, root, art in self._articulations
            }
        return state


def root_pose(state: dict[str, dict[str, np.ndarray]], name: str) -> np.ndarray:
    """Pose (7,) p + wxyz of actor or articulation ``name`` in a recorded state."""
    actors = state.get("actors", {})
    return (actors[name] if name in actors else state["articulations"][name])[:7]


def joint_positions(state: dict[str, dict[str, np.ndarray]], name: str) -> np.ndarray:
    """qpos (dof,) of articulation ``name`` in a recorded state."""
    s = state["articulations"][name]
    return s[13 : 13 + (len(s) - 13) // 2]


def joint_velocities(state: dict[str, dict[str, np.ndarray]], name: str) -> np.ndarray:
    """qvel (dof,) of articulation ``name`` in a recorded state."""
    s = state["articulations"][name]
    return s[13 + (len(s) - 13) // 2 :]
