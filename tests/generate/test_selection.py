"""Skill selection on constructed candidates: eq. 1-5 by hand, the lambda extremes, MimicGen's strategies."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from atg_maniskill.agents import kinematics as kin
from atg_maniskill.agents.ur10_robotiq import REST_QPOS
from atg_maniskill.envs.table_top import ROBOT_MOUNT
from atg_maniskill.generate.config import Weights
from atg_maniskill.generate.selection import TOP_K, select
from atg_maniskill.generate.skills import Skill

Q_NOW = REST_QPOS.copy()
T_WORLD_BASE = np.eye(4)
T_WORLD_BASE[:3, 3] = ROBOT_MOUNT.p
T_BASE_WORLD = np.linalg.inv(T_WORLD_BASE)
T_W_TCP = T_WORLD_BASE @ kin.fk(Q_NOW)
DOWN = Rotation.from_euler("xyz", [180, 0, 0], degrees=True)


def pose(xyz, rot: Rotation = DOWN) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rot.as_matrix(), xyz
    return T


def skill(i: int, T_O_start: np.ndarray, T_W_O_source: np.ndarray | None = None) -> Skill:
    source = np.eye(4) if T_W_O_source is None else T_W_O_source
    return Skill(f"demo{i}_sub0", i, 0, "obj", T_O_start[None], np.ones(1), source)


# The object sits in front of the robot; the candidates' initiation poses, in its frame.
T_W_O = pose([-0.2, 0.05, 0.0], Rotation.identity())
CANDIDATES = [
    skill(0, pose([0.0, 0.0, 0.15])),
    skill(1, pose([0.1, -0.2, 0.30], DOWN * Rotation.from_euler("z", 70, degrees=True))),
    skill(2, pose([-0.25, 0.3, 0.05], DOWN * Rotation.from_euler("y", 30, degrees=True))),
    skill(3, pose([0.35, 0.1, 0.45], DOWN * Rotation.from_euler("x", -40, degrees=True))),
]


def by_hand(s: Skill, w: Weights) -> float:
    """Eq. 4 written out from the paper's definitions, eq. 1 in ``w``'s reading."""
    T = T_W_O @ s.initiation
    q = kin.ik(T_BASE_WORLD @ T, q_seed=Q_NOW)[0]
    J = kin.jacobian(q)
    yoshikawa = np.sqrt(np.linalg.det(J @ J.T))
    if w.manip_penalty == "printed":
        p_manip = 1.0 / ((yoshikawa + 1e-3) * kin.MANIPULABILITY_MAX)
    else:
        p_manip = 1.0 - yoshikawa / kin.MANIPULABILITY_MAX
    d_trans = np.linalg.norm(T[:3, 3] - T_W_TCP[:3, 3]) / (2 * kin.REACH)
    d_rot = np.arccos(np.clip((np.trace(T[:3, :3].T @ T_W_TCP[:3, :3]) - 1) / 2, -1, 1)) / np.pi
    return w.lambda_manip * p_manip + w.lambda_prox * (w.alpha * d_trans + w.beta * d_rot)


def choose(strategy, skills=CANDIDATES, w=None, rng=None):
    rng = rng or np.random.default_rng(0)
    return select(strategy, skills, T_W_O, T_W_TCP, Q_NOW, T_BASE_WORLD, rng, w or Weights())


@pytest.mark.parametrize(
    "w",
    [
        Weights(manip_penalty="printed"),
        Weights(1, 2, 1, 1, "printed"),
        Weights(5, 1, 2, 0.5, "printed"),
        Weights(),
        Weights(5, 1, 2, 0.5, "normalized"),
    ],
)
def test_weighted_picks_the_argmin_of_the_hand_computed_penalty(w):
    chosen, scored = choose("weighted", w=w)
    expected = [by_hand(s, w) for s in CANDIDATES]
    np.testing.assert_allclose([c.penalty["P"] for c in scored], expected, rtol=1e-9)
    assert chosen.skill is CANDIDATES[int(np.argmin(expected))]
    np.testing.assert_allclose(chosen.T_W_start, T_W_O @ chosen.skill.initiation)
    assert chosen.q_start is not None and np.allclose(T_WORLD_BASE @ kin.fk(chosen.q_start), chosen.T_W_start)


def test_lambda_extremes_reduce_to_pure_manipulability_and_pure_proximity():
    _, scored = choose("weighted")
    manip = [c.penalty["manip"] for c in scored]
    prox = [c.penalty["d_trans"] + c.penalty["d_rot"] for c in scored]
    assert np.argmin(manip) != np.argmin(prox), "the constructed case must make the two terms disagree"
    assert choose("weighted", w=Weights(1, 0))[0].skill is CANDIDATES[int(np.argmin(manip))]
    assert choose("weighted", w=Weights(0, 1))[0].skill is CANDIDATES[int(np.argmin(prox))]
    # the manipulability term alone is the most manipulable start
    yoshikawa = [kin.manipulability(c.q_start) for c in scored]
    assert int(np.argmax(yoshikawa)) == int(np.argmin(manip))


def test_the_normalized_reading_lies_in_0_1_and_ranks_like_the_printed_one():
    _, printed = choose("weighted", w=Weights(manip_penalty="printed"))
    _, normalized = choose("weighted", w=Weights(manip_penalty="normalized"))
    a, b = (np.array([c.penalty["manip"] for c in scored]) for scored in (printed, normalized))
    assert (a > 7.8).all() and ((b >= 0) & (b <= 1)).all()
    assert list(np.argsort(a)) == list(np.argsort(b))  # both fall as the index w rises
    assert [c.penalty["w"] for c in printed] == [c.penalty["w"] for c in normalized]
    # so with manipulability alone, both readings pick the same candidate
    assert (
        choose("weighted", w=Weights(1, 0, manip_penalty="printed"))[0].skill
        is choose("weighted", w=Weights(1, 0, manip_penalty="normalized"))[0].skill
    )


def test_a_tool_roll_leaves_the_manipulability_penalty_unchanged():
    """The UR's index ignores q6: two grasps 180 deg apart about the tool differ only in proximity."""
    a = skill(0, pose([0.0, 0.0, 0.15]))
    b = skill(1, pose([0.0, 0.0, 0.15], DOWN * Rotation.from_euler("z", 180, degrees=True)))
    _, (ca, cb) = choose("weighted", skills=[a, b])
    assert ca.penalty["manip"] == pytest.approx(cb.penalty["manip"], rel=1e-9)
    assert ca.penalty["d_rot"] != pytest.approx(cb.penalty["d_rot"])


def test_unreachable_candidates_drop_out_and_none_left_means_no_choice():
    far = skill(9, pose([3.0, 0.0, 0.2]))
    chosen, scored = choose("weighted", skills=[far, CANDIDATES[0]])
    assert chosen.skill is CANDIDATES[0] and scored[0].q_start is None and scored[0].penalty is None
    assert choose("weighted", skills=[far])[0] is None


def test_random_is_uniform_and_the_nearest_strategies_keep_to_the_top_k():
    rngs = [np.random.default_rng(i) for i in range(400)]
    picks = {s: [choose(s, rng=r)[0].skill.demo for r in rngs] for s in ("random", "nearest_robot")}
    counts = np.bincount(picks["random"], minlength=4)
    assert counts.min() > 60  # 100 expected each
    _, scored = choose("nearest_robot")
    worst = int(np.argmax([c.penalty["cost"] for c in scored]))
    assert len(set(picks["nearest_robot"])) == TOP_K and worst not in picks["nearest_robot"]


def test_nearest_object_compares_the_source_object_pose_with_the_current_one():
    near = [skill(i, pose([0.0, 0.0, 0.15]), T_W_O) for i in range(3)]
    away = skill(3, pose([0.0, 0.0, 0.15]), pose([0.4, -0.3, 0.0], Rotation.from_euler("z", 90, degrees=True)))
    picks = {
        choose("nearest_object", skills=near + [away], rng=np.random.default_rng(i))[0].skill.demo for i in range(100)
    }
    assert picks == {0, 1, 2}


def test_an_unknown_strategy_is_refused():
    with pytest.raises(ValueError, match="unknown strategy 'best'"):
        choose("best")
