"""`DirectPlanner`: IK to the goal and one straight joint-space segment, blind to obstacles.

A sanity baseline (and the stand-in planner of the control-loop tests): it shows what the
loop achieves with no obstacle avoidance at all.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from dvi.planners.base import Goal, PlanResult
from dvi.world.ik import solve_ik
from dvi.world.obstacles import Obstacles
from dvi.world.timing import time_parameterize


class DirectPlanner:
    """`Planner`: straight joint-space line to an IK solution of the goal (from Goal.q, else from q_start).
    `clock` (s) times the call."""

    name = "direct"
    spacetime = False  # a joint-space `Planner`: blind to the obstacles

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self.clock = clock

    def plan(self, q_start: np.ndarray, goal: Goal, obstacles: Obstacles) -> PlanResult:
        t0 = self.clock()
        q_start = np.asarray(q_start, dtype=float).reshape(7)
        seed = q_start if goal.q is None else np.asarray(goal.q, dtype=float).reshape(7)
        q_goal, err = solve_ik(seed[None], np.asarray(goal.point, dtype=float)[None], iterations=100)
        if err[0] > goal.tolerance:
            return PlanResult.failure(q_start, (self.clock() - t0) * 1e3, f"IK missed the goal by {err[0]:.3f} m")
        q, t = time_parameterize(np.vstack([q_start, q_goal[0]]))
        return PlanResult(True, q, t, (self.clock() - t0) * 1e3, 1)
