"""Hand-built throws for the tracking tests (and the tuning tests): no generator, seeded."""

from __future__ import annotations

import numpy as np

from dvi.data.schema import Scenarios
from dvi.tracking.flight import shoot


def throw_scenarios(n: int = 4, seed: int = 0, **overrides) -> Scenarios:
    """n flying tasks with no obstacles, aimed through the catch region (built directly, no generator),
    seen by the task camera (`Scenarios`' default)."""
    rng = np.random.default_rng(seed)
    p0, v0 = np.zeros((n, 3)), np.zeros((n, 3))
    for i in range(n):
        d, az = rng.uniform(2, 3.5), np.radians(rng.uniform(-20, 20))
        p0[i] = [d * np.cos(az), d * np.sin(az), rng.uniform(1.0, 1.6)]
        aim = np.array([rng.uniform(0.4, 0.6), rng.uniform(-0.3, 0.3), rng.uniform(0.4, 0.8)])
        v0[i] = shoot(p0[i], aim, rng.uniform(0.6, 0.9), 9.81, 0.02)
    kw = {
        "kind": np.ones(n, np.int8),
        "start_q": np.zeros((n, 7)),
        "target": np.full((n, 3), np.nan),
        "ball_p0": p0,
        "ball_v0": v0,
        "obstacle_p0": np.zeros((n, 1, 3)),
        "obstacle_v": np.zeros((n, 1, 3)),
        "obstacle_radius": np.full((n, 1), np.nan),
        "time_limit": np.full(n, 0.9),
        "seed": np.arange(n, dtype=np.int64) + 100,
    }
    kw.update(overrides)
    return Scenarios(**kw)
