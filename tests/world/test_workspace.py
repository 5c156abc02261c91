"""The catch region: membership and moving points into it."""

from __future__ import annotations

import numpy as np
import pytest

from dvi.world.workspace import COLUMN, FLOOR, REACH, SHOULDER, in_reach, into_reach


def test_into_reach_leaves_points_inside_where_they_are():
    inside = np.array([[0.5, 0.0, 0.5], [0.0, -0.5, 0.3], [0.3, 0.3, 0.9]])
    assert in_reach(inside).all()
    np.testing.assert_array_equal(into_reach(inside), inside)


@pytest.mark.parametrize(
    "p, expected",
    [
        ((2.0, 0.0, 0.333), (0.78, 0.0, 0.333)),  # beyond reach: towards the shoulder
        ((0.5, 0.0, -0.2), (0.5, 0.0, FLOOR + 0.02)),  # under the floor: lifted
        ((0.05, 0.0, 0.6), (COLUMN + 0.02, 0.0, 0.6)),  # in the base column: pushed out
    ],
)
def test_into_reach_moves_a_point_outside_to_the_inset_edge(p, expected):
    out = into_reach(np.array([p]))[0]
    np.testing.assert_allclose(out, expected, atol=1e-12)
    assert in_reach(out)


def test_into_reach_brings_every_point_in_and_far_ones_to_the_reach_shell():
    rng = np.random.default_rng(0)
    p = rng.uniform([-2.0, -2.0, -0.5], [2.0, 2.0, 2.0], size=(2000, 3))
    out = into_reach(p, inset=0.03)
    assert in_reach(out).all()
    # beyond reach and clear of the floor and the column: only the move towards the shoulder applies
    far = (np.linalg.norm(p - SHOULDER, axis=1) > REACH) & (p[:, 2] > 0.2) & (np.linalg.norm(p[:, :2], axis=1) > 0.4)
    dist = np.linalg.norm(out[far] - SHOULDER, axis=1)
    assert (dist >= REACH - 0.05).all() and (dist <= REACH).all()
