"""The moving-sphere type: constant-velocity motion, and the scenario file's NaN-padded slots turned into it."""

import numpy as np
import pytest

from dvi.data.schema import Scenarios
from dvi.world.obstacles import Obstacles


def test_at_and_centres_at_agree_with_constant_velocity():
    obs = Obstacles([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]], [0.05, 0.1], [[0.1, 0.0, 0.0], [0.0, -0.2, 0.0]])
    np.testing.assert_allclose(obs.at(2.0).centres, [[0.2, 0.0, 1.0], [1.0, -0.4, 0.0]])
    track = obs.centres_at(np.array([0.0, 2.0]))
    assert track.shape == (2, 2, 3)
    np.testing.assert_allclose(track[1], obs.at(2.0).centres)
    assert obs.moving and not obs.frozen().moving
    np.testing.assert_allclose(obs.frozen().at(5.0).centres, obs.centres)
    standing, moving = Obstacles([[0.0, 0, 0], [1.0, 0, 0]], [0.1, 0.2], [[0.0, 0, 0], [0.0, 0.5, 0]]).split()
    np.testing.assert_array_equal(standing.radii, [0.1])
    np.testing.assert_array_equal(moving.radii, [0.2])
    np.testing.assert_allclose(obs.inflated(0.01).radii, [0.06, 0.11])
    assert len(obs.subset(np.array([False, True]))) == 1


def test_static_by_default_and_rows():
    obs = Obstacles.from_rows(np.array([[0.5, 0.0, 0.5, 0.05]]))
    np.testing.assert_array_equal(obs.velocities, np.zeros((1, 3)))
    assert len(Obstacles.none()) == 0 and not Obstacles.none().moving
    a, b, r = Obstacles([[0, 0, 0]], [0.1], [[1.0, 0, 0]]).swept(0.5, 0.02)
    np.testing.assert_allclose(b - a, [[0.5, 0, 0]])
    np.testing.assert_allclose(r, [0.12])


def test_mismatched_shapes_are_refused():
    with pytest.raises(ValueError, match="do not match"):
        Obstacles(np.zeros((2, 3)), np.zeros(3))


def test_scenario_slots_become_obstacles():
    n = 2
    radius = np.array([[0.05, np.nan, 0.08], [np.nan, np.nan, np.nan]])
    p0 = np.arange(n * 3 * 3, dtype=float).reshape(n, 3, 3)
    v = -p0
    sc = Scenarios(
        kind=np.zeros(n, np.int8),
        start_q=np.zeros((n, 7)),
        target=np.zeros((n, 3)),
        ball_p0=np.zeros((n, 3)),
        ball_v0=np.zeros((n, 3)),
        obstacle_p0=p0,
        obstacle_v=v,
        obstacle_radius=radius,
        time_limit=np.ones(n),
        seed=np.arange(n),
    )
    first = sc.obstacles(0)
    np.testing.assert_array_equal(first.radii, [0.05, 0.08])
    np.testing.assert_array_equal(first.centres, p0[0, [0, 2]])
    np.testing.assert_array_equal(first.velocities, v[0, [0, 2]])
    assert len(sc.obstacles(1)) == 0
    np.testing.assert_array_equal(sc.occupied, ~np.isnan(radius))


def test_sweep_times_sample_each_sphere_at_most_a_step_apart():
    obs = Obstacles(np.zeros((3, 3)), np.array([0.05, 0.05, 0.1]), np.array([[1.0, 0, 0], [0, 0, 0], [0, 0.25, 0]]))
    times = obs.sweep_times(0.5, np.array([0.1, 0.1, 0.05]))
    assert [t.tolist() for t in times] == [np.linspace(0, 0.5, 6).tolist(), [0.0], np.linspace(0, 0.5, 4).tolist()]
    assert [t.tolist() for t in obs.sweep_times(0.0, 0.1)] == [[0.0], [0.0], [0.0]]
