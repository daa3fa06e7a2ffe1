"""Segmentation and the skill library (paper IV-A).

Each subtask's segment ends where its discriminator first fires (after the previous one). Its
object-centric part starts once the tcp stays within reach of the reference object until the end;
before that is free-space motion, which generation replaces by its own transitions. The skill
library keeps, per demo and subtask, the object-centric part's end-effector poses in the reference
object's frame, ``T_O_E = (T_W_O)^-1 T_W_E``, with the object pose observed when the segment
starts (A3), the gripper commands, and the initiation (first) and termination (last) poses.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atg_maniskill.demos.expert import subtask_ends
from atg_maniskill.envs.spec import TaskSpec
from atg_maniskill.files import replacing, write_json, write_text
from atg_maniskill.geometry import pose_to_matrix

MAX_FLICKER = 2
"""Steps a fired discriminator may drop out for (contact jitter) before validation calls it a lapse."""
APPROACH_MARGIN = 0.08
"""The object-centric part starts within (tcp distance at the segment's end + this) of the object (m)."""


class ValidationError(ValueError):
    """Discriminators that do not segment the source demos as the paper requires."""


@dataclass
class Segmentation:
    ends: list[int]  # per subtask: the step (action index) where it ends
    starts: list[int]  # per subtask: first step of its object-centric part


def segment(flags: np.ndarray, states: list[dict], spec: TaskSpec, demo: int) -> Segmentation:
    """Boundaries and object-centric starts of one demo from its discriminator flags (T, K).

    Raises ``ValidationError`` unless every discriminator fires, in subtask order, and, once it has
    fired, stays true until the next subtask's object-centric part starts."""
    ends = subtask_ends(flags)
    for k, sub in enumerate(spec.subtasks):
        if ends[k] < 0:
            raise ValidationError(
                f"demo {demo}: subtask {k} ({sub.name}) never fires"
                + (f" after subtask {k - 1} ended at step {ends[k - 1]}" if k else "")
            )
    starts, prev = [], 0
    for k, sub in enumerate(spec.subtasks):
        ref = f"{sub.object}_pose"
        dist = np.array([np.linalg.norm(s["tcp_pose"][:3] - s[ref][:3]) for s in states[prev : ends[k] + 1]])
        outside = np.flatnonzero(dist > dist[-1] + APPROACH_MARGIN)
        starts.append(prev + (int(outside[-1]) + 1 if len(outside) else 0))
        prev = ends[k] + 1
    for k in range(len(ends) - 1):
        held = flags[ends[k] : starts[k + 1], k]
        # a flicker of a step or two (contact jitter as an object settles) is not a lapse
        lapses = [i for i in range(len(held) - MAX_FLICKER) if not held[i : i + MAX_FLICKER + 1].any()]
        if lapses:
            raise ValidationError(
                f"demo {demo}: subtask {k} ({spec.subtasks[k].name}) fires at step {ends[k]} but "
                f"is false again from step {ends[k] + lapses[0]}, before subtask {k + 1} starts "
                f"(step {starts[k + 1]})"
            )
    return Segmentation(ends, starts)


def build_library(
    spec: TaskSpec, demos_arrays: list[dict], segmentations: list[Segmentation]
) -> tuple[list[dict], dict]:
    """Skill entries (json-able) and their arrays (name -> array) for ``library.json`` / ``library.npz``."""
    entries, arrays = [], {}
    for i, (ep, seg) in enumerate(zip(demos_arrays, segmentations)):
        for k, sub in enumerate(spec.subtasks):
            start, end = seg.starts[k], seg.ends[k]
            # object pose observed when the skill starts (state before action `start`)
            T_W_O = pose_to_matrix(ep["object_poses"][sub.object][start])
            T_W_E = pose_to_matrix(ep["tcp_cmd"][start : end + 1])
            T_O_E = np.linalg.inv(T_W_O) @ T_W_E
            key = f"demo{i}_sub{k}"
            arrays[f"{key}_T_O_E"] = T_O_E
            arrays[f"{key}_gripper"] = ep["gripper_cmd"][start : end + 1]
            arrays[f"{key}_T_W_O"] = T_W_O
            entries.append(
                dict(
                    demo=i,
                    subtask=k,
                    name=sub.name,
                    object=sub.object,
                    start=start,
                    end=end,
                    steps=end - start + 1,
                    arrays=key,
                    initiation=T_O_E[0].round(6).tolist(),
                    termination=T_O_E[-1].round(6).tolist(),
                )
            )
    return entries, arrays


def build_source_demos(spec: TaskSpec, demos_arrays: list[dict], segmentations: list[Segmentation]) -> dict:
    """The whole source demos for ``source_demos.npz`` (name -> array), per demo ``i``:
    ``demo<i>_tcp_cmd`` (T, 4, 4) world poses commanded, ``demo<i>_tcp_pose0`` (4, 4) the tcp measured
    before the first action, ``demo<i>_gripper`` (T,), ``demo<i>_ends`` (K,) each subtask's end (action
    index), and ``demo<i>_object_<name>`` (T+1, 4, 4) for every reference object."""
    arrays = {}
    for i, (ep, seg) in enumerate(zip(demos_arrays, segmentations)):
        arrays[f"demo{i}_tcp_cmd"] = pose_to_matrix(ep["tcp_cmd"])
        arrays[f"demo{i}_tcp_pose0"] = pose_to_matrix(ep["tcp_pose"][0])
        arrays[f"demo{i}_gripper"] = np.asarray(ep["gripper_cmd"], dtype=np.float64)
        arrays[f"demo{i}_ends"] = np.asarray(seg.ends, dtype=np.int64)
        for name in dict.fromkeys(sub.object for sub in spec.subtasks):
            arrays[f"demo{i}_object_{name}"] = pose_to_matrix(ep["object_poses"][name])
    return arrays


def write_skills(
    out: Path,
    *,
    prompt: str,
    code: str,
    segmentation: dict,
    entries: list[dict],
    arrays: dict,
    source_arrays: dict,
    backend: str,
) -> None:
    """All outputs of `atg decompose`, each written atomically (``files.py``)."""
    for name, content in (("library.npz", arrays), ("source_demos.npz", source_arrays)):
        with replacing(out / name, ".tmp.npz") as tmp:
            np.savez(tmp, **content)
    write_text(out / "prompt.txt", prompt)
    write_text(out / "discriminators.py", code)
    write_json(out / "segmentation.json", dict(backend=backend, demos=segmentation))
    write_json(out / "library.json", dict(arrays="library.npz", skills=entries))
