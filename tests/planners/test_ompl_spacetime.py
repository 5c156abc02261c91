"""rrtconnect-st: its budget is read on the planner's clock."""

from __future__ import annotations

import itertools

import numpy as np

from dvi.planners.base import Goal
from dvi.planners.ompl_planners import OmplOptions
from dvi.planners.ompl_spacetime import OmplSpaceTimeOptions, OmplSpaceTimePlanner
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_READY
from dvi.world.obstacles import Obstacles

Q_GOAL = Q_READY + np.array([1.2, 0, 0, 0, 0, 0, 0])  # base turned 1.2 rad


def _wall() -> Obstacles:
    """A static sphere on the catch point's arc half way to Q_GOAL: the straight segment hits it."""
    q = Q_READY.copy()
    q[0] += 0.6
    return Obstacles(catch_point(q[None]), np.array([0.07]), np.zeros((1, 3)))


def test_the_budget_is_spent_on_the_planners_clock(world):
    goal = Goal(catch_point(Q_GOAL[None])[0])
    options = OmplSpaceTimeOptions(ompl=OmplOptions(algorithm="rrtconnect", time_budget_s=0.5, seed=3))
    ticks = itertools.count()  # a clock that advances 1 s every time it is read
    ticking = OmplSpaceTimePlanner(options, world, clock=lambda: float(next(ticks)))
    r = ticking.plan(Q_READY, goal, _wall())
    assert not r.success and r.reason == "time budget spent before the search"
    # A frozen clock leaves the whole budget to OMPL's own (wall-time) search and times the call at 0 ms.
    r = OmplSpaceTimePlanner(options, world, clock=lambda: 0.0).plan(Q_READY, goal, _wall())
    assert set(r.timings) == {"ik", "straight", "solve"}  # the search ran (and ended by OMPL's own clock)
    assert r.plan_ms == 0.0 and set(r.timings.values()) == {0.0}
