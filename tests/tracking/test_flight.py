from dataclasses import replace

import numpy as np
import pytest

from dvi.errors import InputError
from dvi.tracking.flight import Flight, acceleration, ball_state, shoot, simulate


def test_acceleration_is_gravity_plus_quadratic_drag():
    v = np.array([3.0, -4.0, 0.0])
    a = acceleration(v, 9.81, 0.02)
    np.testing.assert_allclose(a, [-0.02 * 5 * 3, 0.02 * 5 * 4, -9.81])


def test_no_drag_flight_is_a_parabola():
    p0, v0 = np.array([2.0, 0.5, 1.2]), np.array([-4.0, 0.3, 2.0])
    t = np.array([0.0, 0.3, 0.77, 1.4])
    p, v = Flight(p0, v0, 9.81, 0.0).state(t)
    exact = p0 + v0 * t[:, None] + 0.5 * np.array([0, 0, -9.81]) * t[:, None] ** 2
    np.testing.assert_allclose(p, exact, atol=1e-12)
    np.testing.assert_allclose(v, v0 + np.array([0, 0, -9.81]) * t[:, None], atol=1e-10)


def test_gridded_flight_matches_a_fine_reference_and_beyond_its_horizon():
    p0, v0 = np.array([3.0, 0.2, 1.5]), np.array([-4.0, 0.0, 2.5])
    flight = Flight(p0, v0, 9.81, 0.02, horizon=1.0)
    t = np.array([0.0, 0.0123, 0.5, 0.999, 1.7])
    p, v = flight.state(t)
    p_ref, v_ref = simulate(p0, v0, t, 9.81, 0.02, step=1e-4)
    np.testing.assert_allclose(p, p_ref, atol=1e-10)
    np.testing.assert_allclose(v, v_ref, atol=1e-9)
    # drag slows the ball: it falls short of the drag-free parabola
    assert p[3, 0] > p0[0] + v0[0] * t[3]


def test_shoot_hits_its_aim_at_the_given_time():
    p0, aim = np.array([3.0, -0.5, 1.4]), np.array([0.5, 0.1, 0.6])
    v0 = shoot(p0, aim, 0.8, 9.81, 0.02)
    p, _ = simulate(p0, v0, [0.8], 9.81, 0.02, step=1e-4)
    np.testing.assert_allclose(p[0], aim, atol=1e-7)


def test_ball_state_shapes_and_static_tasks(throws):
    p, v = ball_state(throws, 0, 0.0)
    assert p.shape == (3,) and v.shape == (3,)
    np.testing.assert_allclose(p, throws.ball_p0[0])
    p, v = ball_state(throws, 1, np.array([0.1, 0.2]))
    assert p.shape == (2, 3)
    static = replace(throws, kind=np.zeros(len(throws), np.int8))
    with pytest.raises(InputError, match="task 0 is a static task; it has no ball flight"):
        ball_state(static, 0, 0.1)
    with pytest.raises(InputError, match=">= 0 s"):
        ball_state(throws, 0, -1.0)
