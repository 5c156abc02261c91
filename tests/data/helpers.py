"""Valid hand-built data for the data tests (and the command tests that need a samples file or tasks)."""

from __future__ import annotations

import numpy as np

from dvi.data import schema as S
from dvi.world.limits import Q_MAX, Q_MIN, Q_READY


def valid_samples(n: int = 50, seed: int = 0) -> np.ndarray:
    """(n, 18) float32 rows a samples file may hold: joints inside the limits, flags 0 or 1."""
    rng = np.random.default_rng(seed)
    data = rng.normal(size=(n, 18)).astype(np.float32)
    data[:, :7] = Q_MIN + (Q_MAX - Q_MIN) * rng.random((n, 7))
    data[:, 17] = rng.random(n) < 0.5
    return data


def small_scenarios(s=3, m=2) -> S.Scenarios:
    """s (<= 3) tasks, static then flying, with m obstacle slots, some empty; seeded."""
    rng = np.random.default_rng(0)
    return S.Scenarios(
        kind=np.array([0, 1, 1], np.int8)[:s],
        start_q=Q_READY + 0.1 * rng.normal(size=(s, 7)),
        target=np.array([[0.5, 0, 0.5], [np.nan] * 3, [np.nan] * 3])[:s],
        ball_p0=np.array([[np.nan] * 3, [3, 0, 1], [3, 1, 1]])[:s],
        ball_v0=np.array([[np.nan] * 3, [-4, 0, 2], [-4, -1, 2]])[:s],
        obstacle_p0=rng.normal(size=(s, m, 3)),
        obstacle_v=rng.normal(size=(s, m, 3)),
        obstacle_radius=np.array([[0.1, np.nan], [0.05, 0.08], [np.nan, np.nan]])[:s],
        time_limit=np.array([5.0, 1.0, 1.1])[:s],
        seed=np.arange(s, dtype=np.int64),
        camera_pose=np.diag([1.0, -1.0, -1.0, 1.0]),
    )
