"""Time-parameterisation: limits by finite differences, rest at both ends, waypoints kept, dense sampling."""

import itertools

import numpy as np
import pytest

from dvi.world.limits import A_MAX, Q_READY, V_MAX
from dvi.world.timing import finite_difference_limits, time_parameterize, trajectory_duration


def _random_path(seed: int, k: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    steps = rng.normal(scale=0.4, size=(k - 1, 7))
    return Q_READY + np.vstack([np.zeros(7), np.cumsum(steps, axis=0)])


@pytest.mark.parametrize("seed", range(5))
def test_limits_hold_by_finite_differences(seed):
    path = _random_path(seed, 6)
    q, t = time_parameterize(path)
    v, a = finite_difference_limits(q, t)
    assert np.all(v <= V_MAX + 1e-9)
    assert np.all(a <= A_MAX + 1e-6)
    # Time-optimal per segment: the limiting joint actually gets close to a limit.
    assert np.max(a / A_MAX) > 0.9


def test_dense_sampling_rest_and_waypoints():
    path = _random_path(7, 4)
    q, t = time_parameterize(path, dt=0.01)
    assert t[0] == 0.0 and np.all(np.diff(t) > 0) and np.all(np.diff(t) <= 0.01 + 1e-12)
    np.testing.assert_allclose(q[0], path[0])
    np.testing.assert_allclose(q[-1], path[-1])
    for w in path:  # the arm stops exactly at every corner
        assert np.min(np.abs(q - w).max(axis=1)) < 1e-12
    assert t[-1] == pytest.approx(trajectory_duration(path))
    # Samples stay on the straight segments: each lies on the segment between two waypoints.
    for qi in q[::7]:
        ok = False
        for a, b in itertools.pairwise(path):
            d = b - a
            s = np.clip(np.dot(qi - a, d) / np.dot(d, d), 0, 1)
            ok |= np.linalg.norm(a + s * d - qi) < 1e-9
        assert ok


def test_short_and_long_segment_durations():
    # A long move on joint 1 is speed-limited (trapezoid): duration = L/v + v/a.
    path = np.vstack([Q_READY, Q_READY + np.array([2.0, 0, 0, 0, 0, 0, 0])])
    v, a = 2.175 * 0.999, 15.0 * 0.999
    assert trajectory_duration(path) == pytest.approx(2.0 / v + v / a)
    # A short one never reaches top speed (triangle): duration = 2 sqrt(L/a).
    path = np.vstack([Q_READY, Q_READY + np.array([0, 0.1, 0, 0, 0, 0, 0])])
    assert trajectory_duration(path) == pytest.approx(2 * np.sqrt(0.1 / (7.5 * 0.999)))


def test_single_waypoint_and_duplicates():
    q, t = time_parameterize(Q_READY[None])
    assert q.shape == (1, 7) and t.tolist() == [0.0]
    q, t = time_parameterize(np.vstack([Q_READY, Q_READY, Q_READY + 0.1, Q_READY + 0.1]))
    v, a = finite_difference_limits(q, t)
    assert np.all(v <= V_MAX) and np.all(a <= A_MAX + 1e-6)
    with pytest.raises(ValueError, match="path must be"):
        time_parameterize(np.zeros((3, 6)))


def test_straight_move_helpers_share_the_trapezoid():
    from dvi.world.timing import move_time, reach_time_bound, straight_at

    rng = np.random.default_rng(11)
    for _ in range(5):
        q_b = Q_READY + rng.normal(scale=0.5, size=7)
        total = move_time(Q_READY, q_b, V_MAX, A_MAX)
        assert total == pytest.approx(trajectory_duration(np.vstack([Q_READY, q_b]), V_MAX, A_MAX))
        tau = np.linspace(0.0, total, 2001)
        q = straight_at(tau, Q_READY, q_b, V_MAX, A_MAX)
        np.testing.assert_allclose(q[[0, -1]], [Q_READY, q_b], atol=1e-12)
        v, a = finite_difference_limits(q, tau)
        assert np.all(v <= V_MAX * (1 + 1e-6)) and np.all(a <= A_MAX * (1 + 1e-2))
        # each joint alone is never slower than all of them on one straight line
        assert reach_time_bound(Q_READY, q_b[None])[0] <= total + 1e-12
        assert move_time(Q_READY, q_b) > total  # the planned limits keep LIMIT_SAFETY below the datasheet
    assert move_time(Q_READY, Q_READY) == 0.0


def test_move_times_is_move_time_for_each_target(rng):
    from dvi.world.timing import move_time, move_times

    q_a = Q_READY.copy()
    targets = np.vstack([q_a + rng.normal(0.0, 0.6, (8, 7)), q_a[None]])  # the last one: no move
    expected = np.array([move_time(q_a, q) for q in targets])
    assert np.allclose(move_times(q_a, targets), expected, rtol=1e-12, atol=0.0)
    assert move_times(q_a, targets)[-1] == 0.0 and expected[:-1].min() > 0.0


def test_sample_trajectory_includes_both_ends():
    from dvi.world.timing import make_ruckig, ruckig_trajectory, sample_trajectory

    otg, inp = make_ruckig()
    inp.current_position, inp.current_velocity, inp.current_acceleration = Q_READY.tolist(), [0.0] * 7, [0.0] * 7
    inp.target_position = (Q_READY + 0.3).tolist()
    inp.target_velocity, inp.target_acceleration = [0.0] * 7, [0.0] * 7
    traj = ruckig_trajectory(otg, inp)
    duration = float(traj.duration)
    ts, qs = sample_trajectory(traj, 0.1)
    assert ts.tolist() == np.append(np.arange(0.0, duration, 0.1), duration).tolist() and qs.shape == (len(ts), 7)
    np.testing.assert_allclose(qs[[0, -1]], [Q_READY, Q_READY + 0.3], atol=1e-9)
    ts, qs = sample_trajectory(traj, 0.1, uniform=True)
    steps = int(np.ceil(duration / 0.1 - 1e-9))
    assert len(ts) == steps + 1 and ts[-1] == pytest.approx(duration) and np.allclose(np.diff(ts), duration / steps)
    assert qs.tolist() == [traj.at_time(float(t))[0] for t in ts]
