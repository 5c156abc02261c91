"""A long straight move and an obstacle that crosses it, for the space-time planner and loop tests."""

from __future__ import annotations

import numpy as np

from dvi.planners.timed import SpaceTimeOptions, departures_clear
from dvi.world.fast import sphere_world
from dvi.world.limits import Q_READY
from dvi.world.obstacles import Obstacles
from dvi.world.timing import straight_samples

#: A long straight move (0.7 s), so the hand sweeps well away from where it starts.
Q_GOAL = Q_READY + np.array([1.2, 0.3, 0.0, 0.4, 0.0, -0.2, 0.0])


def crossing(delay: float = 0.0, speed: float = 1.5):
    """An obstacle that sweeps fast across the middle of the straight move Q_READY -> Q_GOAL while the arm
    would pass there (delay s later), far from the start and the goal configurations at every instant."""
    u, q = straight_samples(Q_READY, Q_GOAL)
    mid = len(u) // 2
    centre = sphere_world(q[mid][None])[0]
    rng = np.random.default_rng(7)
    ends = (
        (sphere_world(Q_READY[None]), np.arange(0.0, 1.2, 0.01)),
        (sphere_world(Q_GOAL[None]), np.arange(0.3, 2.0, 0.01)),
    )
    moved = np.flatnonzero(
        np.minimum(np.linalg.norm(centre - ends[0][0][0], axis=1), np.linalg.norm(centre - ends[1][0][0], axis=1))
        > 0.12
    )
    for _ in range(400):
        s = int(rng.choice(moved))
        d = rng.normal(size=3)
        v = d / np.linalg.norm(d) * speed
        obs = Obstacles((centre[s] - (u[mid] + delay) * v)[None], np.array([0.04]), v[None])
        if all(departures_clear(w, np.zeros(1), times, obs, SpaceTimeOptions()).all() for w, times in ends):
            return obs
    raise AssertionError("no crossing obstacle found")  # pragma: no cover
