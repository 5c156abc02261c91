"""`DirectPlanner`: IK to the goal and one straight joint-space segment, blind to obstacles.

A sanity baseline (and the stand-in planner of the control-loop tests): it shows what the
loop achieves with no obstacle avoidance at all.
"""

from __future__ import annotations

import time

import numpy as np

from dvi.planners.base import Goal, PlanResult
from dvi.world.ik import solve_ik
from dvi.world.obstacles import Obstacles
from dvi.world.timing import time_parameterize


class DirectPlanner:
    """`Planner`: straight joint-space line to an IK solution of the goal (from Goal.q, else from q_start)."""

    name = "direct"

    def plan(self, q_start: np.ndarray, goal: Goal, obstacles: Obstacles) -> PlanResult:
        t0 = time.perf_counter()
        q_start = np.asarray(q_start, dtype=float).reshape(7)
        seed = q_start if goal.q is None else np.asarray(goal.q, dtype=float).reshape(7)
        q_goal, err = solve_ik(seed[None], np.asarray(goal.point, dtype=float)[None], iterations=100)
        if err[0] > goal.tolerance:
            return PlanResult.failure(
                q_start, (time.perf_counter() - t0) * 1e3, f"IK missed the goal by {err[0]:.3f} m"
            )
        q, t = time_parameterize(np.vstack([q_start, q_goal[0]]))
        return PlanResult(True, q, t, (time.perf_counter() - t0) * 1e3, 1)
