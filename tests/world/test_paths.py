"""The one resampler: step bound, every waypoint kept, times carried linearly."""

import numpy as np
import pytest

from dvi.world.limits import Q_READY
from dvi.world.paths import densify, held, interpolate


def test_densify_keeps_waypoints_and_bounds_steps():
    rng = np.random.default_rng(3)
    qs = Q_READY + np.cumsum(rng.normal(scale=0.2, size=(5, 7)), axis=0)
    dense = densify(qs, 0.01)
    assert np.abs(np.diff(dense, axis=0)).max() <= 0.01 + 1e-12
    for q in qs:  # every waypoint is a sample
        assert np.abs(dense - q).max(axis=1).min() < 1e-12
    np.testing.assert_array_equal(dense[0], qs[0])
    np.testing.assert_array_equal(dense[-1], qs[-1])


def test_densify_carries_times_linearly():
    qs = np.vstack([Q_READY, Q_READY + 0.1, Q_READY + 0.1 + np.eye(7)[0] * 0.3])
    ts, dense = densify(qs, 0.05, np.array([1.0, 2.0, 4.0]))
    assert ts[0] == 1.0 and ts[-1] == 4.0 and np.all(np.diff(ts) > 0)
    s = (ts[ts <= 2.0] - 1.0)[:, None]  # along the first segment
    np.testing.assert_allclose(dense[ts <= 2.0], Q_READY + s * 0.1, atol=1e-12)
    with pytest.raises(ValueError, match="do not match"):
        densify(qs, 0.05, np.zeros(2))


def test_densify_samples_a_wait_every_time_step():
    qs = np.vstack([Q_READY, Q_READY, Q_READY + 0.02])  # a 1 s wait, then a small move over 0.1 s
    ts, dense = densify(qs, 0.05, np.array([0.0, 1.0, 1.1]), time_step=0.02)
    assert np.diff(ts).max() <= 0.02 + 1e-12 and len(ts) == 1 + 50 + 5
    np.testing.assert_array_equal(dense[ts <= 1.0], np.repeat(Q_READY[None], 51, axis=0))
    assert len(densify(qs, 0.05, np.array([0.0, 1.0, 1.1]))[0]) == 3  # no time step: waits are one sample
    with pytest.raises(ValueError, match="time_step > 0 s"):
        densify(qs, 0.05, np.array([0.0, 1.0, 1.1]), time_step=0.0)


def test_interpolate_is_the_two_point_case():
    seg = interpolate(Q_READY, Q_READY + 0.1, 0.01)
    assert len(seg) == 11 or len(seg) == 12  # ceil of 0.1 / 0.01 in floating point
    np.testing.assert_allclose(seg[-1], Q_READY + 0.1)
    assert len(interpolate(Q_READY, Q_READY, 0.01)) == 2


def test_held_adds_one_sample_holding_the_last_configuration():
    ts, qs = np.array([0.0, 0.5]), np.vstack([Q_READY, Q_READY + 0.1])
    t2, q2 = held(ts, qs, 1.2)
    np.testing.assert_array_equal(t2, [0.0, 0.5, 1.2])
    np.testing.assert_array_equal(q2[-1], q2[-2])
    t3, q3 = held(ts, qs, 0.5)  # not later: unchanged
    np.testing.assert_array_equal(t3, ts)
    np.testing.assert_array_equal(q3, qs)
    dense_t, _dense_q = densify(q2, 0.05, t2, time_step=0.02)  # the sampler then samples the hold
    assert np.diff(dense_t[dense_t >= 0.5]).max() <= 0.02 + 1e-12
