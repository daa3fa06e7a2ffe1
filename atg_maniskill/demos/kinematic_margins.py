"""How close a demo's arm comes to a singularity or a joint limit (issue 35): per episode of a
dataset, the Yoshikawa manipulability along the measured joints (``agents.kinematics``) and the
smallest distance of any arm joint from its limit. Selection by manipulability (eq. 1) can only
matter where the candidates differ in these."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from atg_maniskill.agents import kinematics as kin
from atg_maniskill.demos.dataset_reader import read_dataset


def demo_margins(folder: Path) -> list[dict]:
    """Per episode: its expert variant (``atg/variant``, where recorded), the manipulability at every
    step (and its minimum, also as a fraction of ``MANIPULABILITY_MAX``, and the step of it), and
    the smallest joint-limit margin (rad) with the joint that has it."""
    info, episodes = read_dataset(Path(folder))
    out = []
    for meta, ep in zip(info["episodes"], episodes):
        q = np.asarray(ep["qpos"])[:, :6].astype(np.float64)
        w = kin.manipulability(q)
        margin = np.minimum(q - kin.JOINT_LOWER, kin.JOINT_UPPER - q)  # (T, 6)
        t, j = np.unravel_index(np.argmin(margin), margin.shape)
        out.append(
            dict(
                episode=meta["episode_id"],
                variant=meta.get("variant"),
                manipulability=w.round(5).tolist(),
                min_manipulability=float(w.min()),
                min_manipulability_fraction=float(w.min() / kin.MANIPULABILITY_MAX),
                min_manipulability_step=int(np.argmin(w)),
                joint_limit_margin_rad=float(margin[t, j]),
                joint_limit_margin_joint=kin.JOINT_NAMES[j],
            )
        )
    return out
