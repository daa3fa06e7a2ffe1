"""MimicGen's segments: contiguous slices of the source demos, cut anew on every attempt.

Where our library keeps only each subtask's object-centric part (``decompose/library.py``), MimicGen
(``mimicgen/datagen/data_generator.py``, ``randomize_subtask_boundaries`` and ``generate``) executes
the source demo whole, cut at the subtask ends: subtask k's segment runs from the previous
segment's end to its own, approach motion included, and the last one runs to the demo's end. Every
attempt moves each non-final end later by a random offset drawn uniformly from
``subtask_term_offset_range`` (inclusive; one draw per source demo and boundary), so a segment
carries on a little past the moment its subtask was done (a lift after a grasp). The first
segment starts with the tcp pose measured before the demo's first action, so that the transition
into it heads for where the source robot started. Each segment is expressed in its reference
object's frame as that object stood when the segment started, like our skills.
"""

from __future__ import annotations

import numpy as np

from atg_maniskill.generate.skills import Skill, SkillLibrary, SourceDemo


def draw_ends(sources: tuple[SourceDemo, ...], offset_range: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """Per source demo and subtask, the segment's last action index for this attempt: (N, K).

    Non-final ends move by an offset in ``offset_range`` (inclusive), clamped so that every segment
    keeps at least one step; the final end is the demo's last action."""
    lo, hi = offset_range
    ends = np.array([s.ends for s in sources], dtype=int)
    lengths = np.array([len(s.tcp_cmd) for s in sources])
    for k in range(ends.shape[1] - 1):
        ends[:, k] += rng.integers(lo, hi + 1, size=len(sources))
        ends[:, k] = np.minimum(ends[:, k], np.array([s.ends[k + 1] for s in sources]) - 1)
    ends[:, -1] = lengths - 1
    return ends


def contiguous_skill(library: SkillLibrary, demo: int, subtask: int, ends: np.ndarray) -> Skill:
    """Subtask ``subtask``'s segment of source demo ``demo`` between this attempt's ``ends`` (N, K)."""
    source = library.sources[demo]
    name = next(s.object for s in library.skills if s.subtask == subtask)
    start = int(ends[demo, subtask - 1]) + 1 if subtask else 0
    stop = int(ends[demo, subtask]) + 1
    T_W_O = source.object_poses[name][start]
    poses, gripper = source.tcp_cmd[start:stop], source.gripper[start:stop]
    if subtask == 0:
        poses = np.concatenate([source.tcp_pose0[None], poses])
        gripper = np.concatenate([gripper[:1], gripper])
    return Skill(f"demo{demo}_sub{subtask}", demo, subtask, name, np.linalg.inv(T_W_O) @ poses, gripper, T_W_O)
