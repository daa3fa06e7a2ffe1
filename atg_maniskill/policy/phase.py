"""The subtask in progress, from the task's own discriminators on the observed state (issue 30), for
two of the policy's options:

- the phase cue (``PolicyConfig.phase_cue``): the phase, one-hot, joins every observation step;
- object-frame actions (``PolicyConfig.action_frame == "object"``): each chunk's tcp poses are
  predicted in the frame of the phase's reference object, as observed when the chunk is planned,
  and mapped back to the world frame to be executed.

The phase after a step is the number of subtasks done so far in order: subtask k counts once its
discriminator has fired on a state after subtask k - 1 counted, the rule generation checks subtasks
by and decomposition segments demos by (``demos.expert.subtask_ends``). It depends on the
observations so far only, so a policy may use it at evaluation. The discriminators run in the
sandbox, as everywhere else; a checkpoint carries their code (``PhaseSource``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atg_maniskill.decompose.pipeline import discriminator_names
from atg_maniskill.decompose.sandbox import Sandbox
from atg_maniskill.decompose.state import demo_states, step_state
from atg_maniskill.envs.spec import TaskSpec
from atg_maniskill.geometry import features_to_matrix, matrix_features, pose_to_matrix


@dataclass(frozen=True)
class PhaseSource:
    """The discriminator code phases are computed with, and the library it came from."""

    code: str
    library: str
    """Content hash of the skill library (``SkillLibrary.digest``)."""

    @classmethod
    def from_library(cls, folder: Path, spec: TaskSpec) -> PhaseSource:
        from atg_maniskill.generate.skills import load_library

        library = load_library(folder, spec)
        return cls(library.discriminators, library.digest)

    def sandbox(self, spec: TaskSpec) -> Sandbox:
        return Sandbox(self.code, discriminator_names(spec))


def advance(phase: int, flags: np.ndarray) -> np.ndarray:
    """The phase after each of a run of states, from the phase before them and their discriminator
    flags (T, K): (T,) ints in 0 .. K."""
    out = np.empty(len(flags), dtype=np.int64)
    for t, row in enumerate(flags):
        while phase < len(row) and row[phase]:
            phase += 1
        out[t] = phase
    return out


def observed_phases(flags_after: np.ndarray) -> np.ndarray:
    """An episode's phase at each observation: observation t shows the state after action t - 1, so
    it has the phase after flags row t - 1, and the first observation phase 0. (T, K) -> (T,)."""
    return np.concatenate([[0], advance(0, flags_after)[:-1]]).astype(np.int64)


def episode_phases(sandbox: Sandbox, arrays: dict) -> np.ndarray:
    """The phase at each observation of one dataset episode (``read_dataset(..., body_states=True)``)."""
    return observed_phases(sandbox.evaluate(demo_states(arrays, arrays["body_states"])))


def one_hot(phase: int, subtasks: int) -> np.ndarray:
    """(K + 1,): phase 0 .. K, K meaning every subtask done."""
    out = np.zeros(subtasks + 1)
    out[phase] = 1.0
    return out


def reference_object(spec: TaskSpec, phase: int) -> str:
    """The object whose frame a phase's actions are in: its subtask's reference object, and the last
    subtask's once all are done."""
    return spec.subtasks[min(phase, len(spec.subtasks) - 1)].object


def to_object_frame(actions: np.ndarray, T_W_O: np.ndarray) -> np.ndarray:
    """Actions (..., 10) with world tcp poses -> the same with the poses in the frame ``T_W_O`` (4, 4), or
    in frames (..., 4, 4) that broadcast against the actions' leading axes."""
    return _moved(actions, np.linalg.inv(T_W_O))


def to_world_frame(actions: np.ndarray, T_W_O: np.ndarray) -> np.ndarray:
    """The inverse of ``to_object_frame``."""
    return _moved(actions, T_W_O)


def _moved(actions: np.ndarray, T: np.ndarray) -> np.ndarray:
    out = np.array(actions, dtype=np.float64)
    out[..., :9] = matrix_features(T @ features_to_matrix(actions[..., :9]))
    return out


class PhaseTracker:
    """A rollout's phase: ``observe`` the state after each executed action, in order; ``catch_up``
    then gives the phase after each of them, in one sandbox call."""

    def __init__(self, source: PhaseSource, spec: TaskSpec):
        self.spec, self.sandbox, self.phase = spec, source.sandbox(spec), 0
        self._pending: list[dict] = []

    def reset(self) -> None:
        self.phase, self._pending = 0, []

    def observe(
        self, t: int, tcp_pose: np.ndarray, gripper: float, qpos: np.ndarray, bodies: dict[str, np.ndarray]
    ) -> None:
        """The state after action ``t`` (``decompose.state.step_state``'s arguments)."""
        self._pending.append(step_state(t, tcp_pose, gripper, qpos, bodies, list(self.spec.objects)))

    def catch_up(self) -> list[int]:
        """The phase after each state observed since the last call."""
        if not self._pending:
            return []
        after = advance(self.phase, self.sandbox.evaluate(self._pending))
        self.phase, self._pending = int(after[-1]), []
        return [int(p) for p in after]

    def close(self) -> None:
        self.sandbox.close()


def frame_of(spec: TaskSpec, phase: int, object_poses: dict[str, np.ndarray]) -> np.ndarray:
    """(4, 4) world pose of the phase's reference object, from observed poses (7,) by name."""
    return pose_to_matrix(object_poses[reference_object(spec, phase)])
