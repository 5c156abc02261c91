import numpy as np

from dvi.world import kinematics as K
from dvi.world.ik import ik_alternatives, solve_ik
from dvi.world.limits import Q_MAX, Q_MIN, Q_READY, sample_uniform, within_limits


def reference_ik(q0, target, iterations=50, tolerance=1e-4, damping=1e-2):
    """The same damped least squares in numpy on `dvi.world.kinematics` (FK and Jacobian), row by row."""
    q = np.atleast_2d(np.array(q0, dtype=float))
    for n in range(len(q)):
        for _ in range(iterations):
            err = target[n] - K.catch_point(q[n][None])[0]
            if np.linalg.norm(err) < tolerance:
                break
            jac = K.catch_jacobian(q[n][None])[0]
            dq = jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(3), err)
            dq *= min(1.0, 0.5 / max(np.linalg.norm(dq), 1e-12))
            q[n] = np.clip(q[n] + dq, Q_MIN, Q_MAX)
    return q, np.linalg.norm(target - K.catch_point(q), axis=1)


def test_compiled_ik_is_the_numpy_damped_least_squares(rng):
    q0 = sample_uniform(rng, 12)
    target = K.catch_point(sample_uniform(rng, 12))
    target[-1] = [3.0, 0.0, 0.5]  # unreachable: every step taken, clamped at the limits
    before = q0.copy()
    for iterations in (1, 5, 40):
        q, err = solve_ik(q0, target, iterations=iterations)
        assert np.array_equal(q0, before)  # the start is not solved in place
        q_ref, err_ref = reference_ik(q0, target, iterations=iterations)
        assert np.abs(q - q_ref).max() < 1e-9 and np.abs(err - err_ref).max() < 1e-9


def test_ik_reaches_reachable_points(rng):
    q_true = sample_uniform(rng, 20)
    target = K.catch_point(q_true)
    q0 = np.tile(Q_READY, (20, 1))
    q, err = solve_ik(q0, target, iterations=200)
    assert np.median(err) < 1e-3
    assert within_limits(q).all()


def test_ik_cannot_reach_far_point():
    _, err = solve_ik(Q_READY[None], np.array([[3.0, 0.0, 0.5]]))
    assert err[0] > 1.5


def test_ik_alternatives_reach_the_point_distinct_and_nearest_first():
    q0 = Q_READY.copy()
    points = K.catch_point((Q_READY + np.array([0.4, 0.3, 0.0, 0.3, 0.0, -0.2, 0.0]))[None])
    points = np.vstack([points, K.catch_point(Q_READY[None]) + [0.1, -0.15, 0.05]])
    out = ik_alternatives(q0, points, count=16, spread=0.5, seed=3)
    assert len(out) == 2
    for p, qs in zip(points, out):
        assert 8 <= len(qs) <= 16
        assert np.linalg.norm(K.catch_point(qs) - p, axis=1).max() <= 5e-3
        assert within_limits(qs).all()
        gaps = np.abs(qs[:, None] - qs[None]).max(axis=2) + np.eye(len(qs))
        assert gaps.min() >= 0.05  # distinct solutions, not one found 16 times
        dist = np.abs(qs - q0).max(axis=1)
        assert np.all(np.diff(dist) >= 0)
    again = ik_alternatives(q0, points, count=16, spread=0.5, seed=3)
    assert all(np.array_equal(a, b) for a, b in zip(out, again))  # seeded: the same every call


def test_ik_alternatives_of_an_unreachable_point_are_none():
    far = np.array([[2.0, 0.0, 0.5]])
    assert ik_alternatives(Q_READY, far, count=8, spread=0.5)[0].shape == (0, 7)
    assert ik_alternatives(Q_READY, far, count=0, spread=0.5)[0].shape == (0, 7)
    assert ik_alternatives(Q_READY, np.zeros((0, 3)), count=8, spread=0.5) == []


def test_ik_alternatives_take_several_spreads_in_turn():
    """A tuple of spreads draws near and far seeds together: a 1-tuple is the scalar, a wider scale finds
    solutions farther from the start."""
    q0 = Q_READY.copy()
    point = K.catch_point((Q_READY + np.array([0.4, 0.3, 0.0, 0.3, 0.0, -0.2, 0.0]))[None])
    one = ik_alternatives(q0, point, count=16, spread=0.5, seed=3)[0]
    assert np.allclose(ik_alternatives(q0, point, count=16, spread=(0.5,), seed=3)[0], one)
    both = ik_alternatives(q0, point, count=16, spread=(0.5, 1.5), seed=3)[0]
    assert np.linalg.norm(K.catch_point(both) - point, axis=1).max() <= 5e-3
    assert np.abs(both - q0).max(axis=1).max() > np.abs(one - q0).max(axis=1).max()
