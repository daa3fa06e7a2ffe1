"""The analytic UR10 kinematics: self-consistency, singularities and input checking."""

import numpy as np
import pytest
from scipy.optimize import minimize

from atg_maniskill.agents import kinematics as kin

RNG = np.random.default_rng(1234)


def random_q(n: int) -> np.ndarray:
    q = RNG.uniform(-np.pi, np.pi, (n, 6))
    return q


def rotation_angle(R: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)))


def test_fk_is_batched_over_leading_dims():
    q = random_q(12).reshape(3, 4, 6)
    T = kin.fk(q)
    assert T.shape == (3, 4, 4, 4)
    np.testing.assert_allclose(T[1, 2], kin.fk(q[1, 2]))
    assert kin.jacobian(q).shape == (3, 4, 6, 6)
    assert kin.manipulability(q).shape == (3, 4)


def test_ik_returns_every_solution_and_each_reaches_the_pose():
    counts = []
    for q in random_q(200):
        T = kin.fk(q)
        sols = kin.ik(T, q_seed=q)
        counts.append(len(sols))
        assert 1 <= len(sols) <= 8
        np.testing.assert_allclose(sols[0], q, atol=1e-6)  # the seed itself is the nearest solution
        for s in sols:
            np.testing.assert_allclose(kin.fk(s), T, atol=1e-8)
            assert np.all(s >= kin.JOINT_LOWER) and np.all(s <= kin.JOINT_UPPER)
        dist = np.linalg.norm(sols - q, axis=1)
        assert np.all(np.diff(dist) >= 0)
    assert max(counts) == 8  # generic poses have the eight UR solutions


def test_ik_seed_chooses_the_2pi_equivalent_angles():
    q = np.array([0.3, -1.2, 1.1, -1.4, -1.5, 0.2])
    seed = q + np.array([-2 * np.pi, 0, 0, 2 * np.pi, 0, -2 * np.pi])  # still inside the limits
    sols = kin.ik(kin.fk(q), q_seed=seed)
    np.testing.assert_allclose(sols[0], seed, atol=1e-6)


def test_unreachable_pose_gives_empty_solution_set():
    T = np.eye(4)
    T[:3, 3] = [2.0, 0.0, 0.3]  # beyond the 1.3 m reach
    assert kin.ik(T).shape == (0, 6)
    T[:3, 3] = [0.0, 0.0, 0.3]  # inside the cylinder around the base axis that the shoulder offset cuts out
    assert kin.ik(T).shape == (0, 6)


def test_ik_path_picks_what_ik_picks_pose_by_pose():
    for _ in range(20):
        q0, q1 = random_q(2)
        path = kin.fk(q0 + np.linspace(0, 1, 60)[:, None] * 0.3 * np.tanh(q1 - q0))  # a smooth joint path
        q, stop = kin.ik_path(path, q0, max_step=0.3)
        seed, expected = q0, []
        for T in path:
            sols = kin.ik(T, q_seed=seed)
            if not len(sols) or np.abs(sols[0] - seed).max() > 0.3:
                break
            expected.append(seed := sols[0])
        np.testing.assert_array_equal(q, np.array(expected).reshape(-1, 6))
        assert (stop == "") == (len(q) == len(path))


def test_ik_path_stops_where_the_path_leaves_the_workspace_or_needs_a_branch_change():
    q0 = np.array([0.3, -1.2, 1.5, -1.9, -1.6, 0.2])
    line = np.repeat(kin.fk(q0)[None], 30, axis=0)
    line[:, 0, 3] -= np.linspace(0.0, 1.0, 30)  # radially out, past the reach
    q, stop = kin.ik_path(line, q0, max_step=0.3)
    assert stop == "unreachable" and 0 < len(q) < 30
    assert np.allclose(kin.fk(q)[:, :3, 3], line[: len(q), :3, 3])
    q, stop = kin.ik_path(kin.fk(np.stack([q0, -q0])), q0, max_step=0.3)  # a jump to another pose
    assert stop == "jump" and len(q) == 1


@pytest.mark.parametrize(
    "call",
    [
        lambda: kin.fk(np.zeros(5)),
        lambda: kin.fk(np.full(6, np.nan)),
        lambda: kin.jacobian(np.zeros((2, 7))),
        lambda: kin.manipulability(np.array([0, 0, np.inf, 0, 0, 0])),
        lambda: kin.ik(np.eye(3)),
        lambda: kin.ik(np.stack([np.eye(4)] * 2)),
        lambda: kin.ik(np.full((4, 4), np.nan)),
        lambda: kin.ik(np.diag([2.0, 1.0, 1.0, 1.0])),  # not a rotation
        lambda: kin.ik(kin.fk(np.zeros(6)), q_seed=np.zeros(3)),
        lambda: kin.ik_path(np.eye(4), np.zeros(6), 0.3),
    ],
)
def test_bad_input_raises_a_clear_error(call):
    with pytest.raises(ValueError):
        call()


def test_jacobian_matches_finite_differences():
    eps = 1e-6
    for q in random_q(20):
        J = kin.jacobian(q)
        T0 = kin.fk(q)
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = eps
            T1 = kin.fk(q + dq)
            v = (T1[:3, 3] - T0[:3, 3]) / eps
            dR = T1[:3, :3] @ T0[:3, :3].T
            w = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / (2 * eps)
            np.testing.assert_allclose(v, J[:3, i], atol=1e-5)
            np.testing.assert_allclose(w, J[3:, i], atol=1e-5)


def test_manipulability_vanishes_at_the_three_ur_singularities():
    q = np.array([0.4, -1.0, 1.2, -1.3, 1.1, 0.5])
    assert kin.manipulability(q) > 0.05
    wrist, elbow = q.copy(), q.copy()
    wrist[4] = 0.0
    elbow[2] = 0.0
    # Shoulder: the wrist centre in the plane of the base axis, a2 c2 + a3 c23 + d5 s234 = 0.
    a2, a3, d5 = kin.DH_A[1], kin.DH_A[2], kin.DH_D[4]
    shoulder = np.array([0.4, -np.pi / 2, 0.15, 0.0, 1.1, 0.5])
    s234 = -(a2 * np.cos(shoulder[1]) + a3 * np.cos(shoulder[1] + shoulder[2])) / d5
    shoulder[3] = np.arcsin(s234) - shoulder[1] - shoulder[2]
    for singular in (wrist, elbow, shoulder):
        assert kin.manipulability(singular) < 1e-6  # round-off: sqrt of a ~1e-17 determinant
    near_shoulder = shoulder + np.array([0, 0, 0, 0.6, 0, 0])
    assert kin.manipulability(near_shoulder) > 1e-3
    assert np.all(kin.manipulability(random_q(1000)) > 0)


def test_manipulability_depends_on_q2_to_q5_only():
    q = random_q(50)
    q_turned = q.copy()
    q_turned[:, 0] += RNG.uniform(-3, 3, 50)
    q_turned[:, 5] += RNG.uniform(-3, 3, 50)
    np.testing.assert_allclose(kin.manipulability(q), kin.manipulability(q_turned), atol=1e-12)


def test_manipulability_max_bounds_the_index_and_is_attained():
    q = random_q(20000)
    m = kin.manipulability(q)
    assert m.max() <= kin.MANIPULABILITY_MAX
    start = q[np.argmax(m), 1:5]
    res = minimize(
        lambda x: -kin.manipulability(np.r_[0.0, x, 0.0]),
        start,
        method="Nelder-Mead",
        options=dict(xatol=1e-10, fatol=1e-12, maxiter=4000),
    )
    assert -res.fun == pytest.approx(kin.MANIPULABILITY_MAX, abs=2e-5)


def test_reach_bounds_the_tcp_distance_from_the_shoulder_and_is_attained():
    shoulder = np.array([0.0, 0.0, kin.DH_D[0]])
    q = random_q(20000)
    dist = np.linalg.norm(kin.fk(q)[:, :3, 3] - shoulder, axis=1)
    assert dist.max() <= kin.REACH
    res = minimize(
        lambda x: -np.linalg.norm(kin.fk(x)[:3, 3] - shoulder),
        q[np.argmax(dist)],
        method="Nelder-Mead",
        options=dict(xatol=1e-10, fatol=1e-12, maxiter=4000),
    )
    assert -res.fun == pytest.approx(kin.REACH, abs=2e-4)
