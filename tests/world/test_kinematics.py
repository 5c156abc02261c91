import numpy as np

from dvi.world import kinematics as K
from dvi.world.limits import Q_MAX, Q_MIN, Q_READY, sample_uniform, within_limits


def test_fk_matches_pybullet_every_link(world, rng):
    qs = sample_uniform(rng, 100)
    frames = K.link_frames(qs)
    quats = K.hand_quaternion(qs)
    for n, q in enumerate(qs):
        world.set_q(q)
        for link in range(K.N_LINKS):
            pos, quat = world.link_pose(link)
            assert np.abs(pos - frames[n, link, :3, 3]).max() < 1e-6
        _, hq = world.link_pose(K.HAND_LINK)
        hq = hq if hq[3] >= 0 else -hq
        assert np.abs(hq - quats[n]).max() < 1e-6


def test_catch_point_is_link_11(world):
    world.set_q(Q_READY)
    pos, _ = world.link_pose(11)
    assert np.allclose(K.catch_point(Q_READY[None])[0], pos, atol=1e-6)


def test_jacobian_matches_finite_differences(rng):
    qs = sample_uniform(rng, 10)
    jac = K.catch_jacobian(qs)
    eps = 1e-6
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = eps
        fd = (K.catch_point(qs + dq) - K.catch_point(qs - dq)) / (2 * eps)
        assert np.abs(jac[:, :, j] - fd).max() < 1e-7


def test_quaternions_are_unit_and_canonical(rng):
    quats = K.hand_quaternion(sample_uniform(rng, 500))
    assert np.allclose(np.linalg.norm(quats, axis=1), 1.0)
    assert np.all(quats[:, 3] >= 0)


def test_ik_reaches_reachable_points(rng):
    q_true = sample_uniform(rng, 20)
    target = K.catch_point(q_true)
    q0 = np.tile(Q_READY, (20, 1))
    q, err = K.solve_ik(q0, target, iterations=200)
    assert np.median(err) < 1e-3
    assert within_limits(q).all()


def test_ik_cannot_reach_far_point():
    _, err = K.solve_ik(Q_READY[None], np.array([[3.0, 0.0, 0.5]]))
    assert err[0] > 1.5


def test_limits_are_the_datasheet_ones():
    assert Q_MIN[3] == -3.0718 and Q_MAX[3] == -0.0698 and Q_MAX[5] == 3.7525
    assert within_limits(Q_READY)
    assert not within_limits(np.zeros(7))  # joint 4 must be negative


def test_ik_alternatives_reach_the_point_distinct_and_nearest_first():
    q0 = Q_READY.copy()
    points = K.catch_point((Q_READY + np.array([0.4, 0.3, 0.0, 0.3, 0.0, -0.2, 0.0]))[None])
    points = np.vstack([points, K.catch_point(Q_READY[None]) + [0.1, -0.15, 0.05]])
    out = K.ik_alternatives(q0, points, count=16, spread=0.5, seed=3)
    assert len(out) == 2
    for p, qs in zip(points, out):
        assert 8 <= len(qs) <= 16
        assert np.linalg.norm(K.catch_point(qs) - p, axis=1).max() <= 5e-3
        assert within_limits(qs).all()
        gaps = np.abs(qs[:, None] - qs[None]).max(axis=2) + np.eye(len(qs))
        assert gaps.min() >= 0.05  # distinct solutions, not one found 16 times
        dist = np.abs(qs - q0).max(axis=1)
        assert np.all(np.diff(dist) >= 0)
    again = K.ik_alternatives(q0, points, count=16, spread=0.5, seed=3)
    assert all(np.array_equal(a, b) for a, b in zip(out, again))  # seeded: the same every call


def test_ik_alternatives_of_an_unreachable_point_are_none():
    far = np.array([[2.0, 0.0, 0.5]])
    assert K.ik_alternatives(Q_READY, far, count=8, spread=0.5)[0].shape == (0, 7)
    assert K.ik_alternatives(Q_READY, far, count=0, spread=0.5)[0].shape == (0, 7)
    assert K.ik_alternatives(Q_READY, np.zeros((0, 3)), count=8, spread=0.5) == []
