"""Choosing the next skill (paper IV-C-2): weighted manipulability selection and MimicGen's strategies.

``weighted`` scores every reachable candidate with eq. 4 and takes the argmin (eq. 5):

    P(s) = lambda_manip * P_manip(s) + lambda_prox * (alpha * d_trans(s) + beta * d_rot(s))

- P_manip (eq. 1), with w the Yoshikawa index at q_s, the IK solution of the candidate's adapted
  initiation pose nearest the current joints, in one of two readings (``MANIP_PENALTIES``):
  ``printed`` = 1 / ((w + EPS) * MANIPULABILITY_MAX), the paper's formula as printed, which runs from
  about 7.8 upwards; ``normalized`` = 1 - w / MANIPULABILITY_MAX, in [0, 1] like the proximity terms,
  as the paper's text says every term is (docs/generation.md says why this definition).
- d_trans (eq. 2) = |p_s - p_now| / D_TRANS_MAX with D_TRANS_MAX = 2 * REACH, the diameter of the
  UR10's workspace sphere (the largest displacement between two reachable tcp positions), so it
  lies in [0, 1].
- d_rot (eq. 3) = angle(R_s^T R_now) / D_ROT_MAX with D_ROT_MAX = pi, the largest rotation angle.

``random`` is MimicGen's baseline (uniform, no screening). ``nearest_object`` and ``nearest_robot``
are MimicGen's other two: cost = |dp| + angle(dR) between the source and current object poses, or
between the current tcp and the adapted initiation pose; uniform among the ``TOP_K`` cheapest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from atg_maniskill.agents import kinematics as kin
from atg_maniskill.generate.config import MANIP_PENALTIES, STRATEGIES, ManipPenalty, Weights
from atg_maniskill.generate.skills import Skill
from atg_maniskill.geometry import rotation_angle

EPS = 1e-3
"""epsilon of eq. 1: bounds the penalty at a singularity."""
D_TRANS_MAX = 2 * kin.REACH
D_ROT_MAX = np.pi
TOP_K = 3
"""MimicGen's ``nn_k``: the nearest-neighbour strategies pick uniformly among this many."""


@dataclass
class Candidate:
    """A skill adapted to the current scene."""

    skill: Skill
    T_W_start: np.ndarray  # (4, 4) adapted initiation pose in the world
    q_start: np.ndarray | None = None  # (6,) nearest IK solution; None: unreachable (weighted only)
    penalty: dict[str, float] | None = None


def manipulability_penalty(w: float | np.ndarray, reading: ManipPenalty) -> float | np.ndarray:
    """Eq. 1 of the Yoshikawa index ``w``, in the given reading."""
    if reading == "printed":
        return 1.0 / ((w + EPS) * kin.MANIPULABILITY_MAX)
    if reading == "normalized":
        return np.clip(1.0 - w / kin.MANIPULABILITY_MAX, 0.0, 1.0)
    raise ValueError(f"unknown manipulability penalty {reading!r}; use one of {', '.join(MANIP_PENALTIES)}")


def index_from_printed(manip: float | np.ndarray) -> float | np.ndarray:
    """The Yoshikawa index behind a printed eq. 1 value (runs recorded before ``w`` was stored)."""
    return 1.0 / (np.asarray(manip) * kin.MANIPULABILITY_MAX) - EPS


def weighted_penalty(q_start: np.ndarray, T_start: np.ndarray, T_now: np.ndarray, w: Weights) -> dict[str, float]:
    """Eq. 1-4 for one candidate: the index ``w``, its terms and the total ``P``."""
    index = float(kin.manipulability(q_start))
    manip = float(manipulability_penalty(index, w.manip_penalty))
    d_trans = float(np.linalg.norm(T_start[:3, 3] - T_now[:3, 3]) / D_TRANS_MAX)
    d_rot = rotation_angle(T_start[:3, :3], T_now[:3, :3]) / D_ROT_MAX
    total = w.lambda_manip * manip + w.lambda_prox * (w.alpha * d_trans + w.beta * d_rot)
    return dict(w=index, manip=manip, d_trans=d_trans, d_rot=d_rot, P=total)


def pose_cost(T_a: np.ndarray, T_b: np.ndarray) -> float:
    """MimicGen's nearest-neighbour cost: position distance (m) + rotation angle (rad)."""
    return float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]) + rotation_angle(T_a[:3, :3], T_b[:3, :3]))


def adapt(skill: Skill, T_W_O_now: np.ndarray) -> np.ndarray:
    """The skill's tcp poses in the world for the object's current pose: T_W_E' = T_W_O' T_O_E, (K, 4, 4)."""
    return T_W_O_now @ skill.T_O_E


def select(
    strategy: str,
    skills: list[Skill],
    T_W_O_now: np.ndarray,
    T_W_tcp: np.ndarray,
    q_now: np.ndarray,
    T_base_world: np.ndarray,
    rng: np.random.Generator,
    weights: Weights = Weights(),
) -> tuple[Candidate | None, list[Candidate]]:
    """The chosen candidate (None when ``weighted`` finds none reachable) and all candidates scored.

    T_W_O_now: the reference object's world pose now; T_W_tcp: the tcp's; q_now: (6,) arm joints;
    T_base_world: world -> robot base, for IK."""
    candidates = [Candidate(s, T_W_O_now @ s.initiation) for s in skills]
    if strategy == "random":
        return candidates[int(rng.integers(len(candidates)))], candidates
    if strategy == "weighted":
        for c in candidates:
            sols = kin.ik(T_base_world @ c.T_W_start, q_seed=q_now)
            if len(sols):
                c.q_start = sols[0]
                c.penalty = weighted_penalty(c.q_start, c.T_W_start, T_W_tcp, weights)
        reachable = [c for c in candidates if c.q_start is not None]
        if not reachable:
            return None, candidates
        return min(reachable, key=lambda c: c.penalty["P"]), candidates
    if strategy == "nearest_object":
        costs = [pose_cost(c.skill.T_W_O, T_W_O_now) for c in candidates]
    elif strategy == "nearest_robot":
        costs = [pose_cost(c.T_W_start, T_W_tcp) for c in candidates]
    else:
        raise ValueError(f"unknown strategy {strategy!r}; use one of {', '.join(STRATEGIES)}")
    for c, cost in zip(candidates, costs):
        c.penalty = dict(cost=cost)
    top = np.argsort(costs, kind="stable")[:TOP_K]
    return candidates[int(top[rng.integers(len(top))])], candidates
