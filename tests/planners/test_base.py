"""The planner protocols: every built planner declares what the control loop calls on it."""

from __future__ import annotations

import time

import numpy as np
import pytest

from dvi.errors import InputError
from dvi.planners.base import Goal, PlanCall, Planner, SpaceTimePlanner
from dvi.planners.direct import DirectPlanner
from dvi.planners.latent import LatentGraphOptions, LatentGraphPlanner
from dvi.planners.ompl_planners import OmplOptions, OmplPlanner
from dvi.planners.ompl_spacetime import OmplSpaceTimePlanner
from dvi.planners.spacetime import SpaceTimeGraphPlanner
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_READY


def test_every_planner_satisfies_its_protocol(world, graph_q):
    graph = LatentGraphPlanner(graph_q(), LatentGraphOptions(margin=0.0), world=world)
    joint_space = [graph, OmplPlanner(OmplOptions(seed=3), world), DirectPlanner()]
    spacetime = [SpaceTimeGraphPlanner(graph), OmplSpaceTimePlanner(world=world)]
    for planner in joint_space:
        assert isinstance(planner, Planner) and not isinstance(planner, SpaceTimePlanner), planner.name
        assert planner.spacetime is False and planner.clock is time.perf_counter
    for planner in spacetime:
        assert isinstance(planner, SpaceTimePlanner), planner.name
        assert planner.spacetime is True and planner.clock is time.perf_counter


def test_a_planner_keeps_the_clock_it_is_given(world, graph_q):
    def clock() -> float:
        return 0.0

    graph = LatentGraphPlanner(graph_q(), LatentGraphOptions(margin=0.0), world=world, clock=clock)
    spacetime = SpaceTimeGraphPlanner(graph, clock=clock)
    assert spacetime.clock is clock and spacetime.router.clock is clock and spacetime.exact_router.clock is clock
    assert OmplPlanner(OmplOptions(seed=3), world, clock).clock is clock
    assert OmplSpaceTimePlanner(world=world, clock=clock)._ik.clock is clock
    assert DirectPlanner(clock).clock is clock


def test_a_call_validates_its_start_and_goal_and_times_itself():
    ticks = iter(range(10))
    call = PlanCall.begin(lambda: float(next(ticks)), Q_READY, Goal(catch_point(Q_READY[None])[0]), ("ik",))
    assert call.at_goal() and call.timings == {"ik": 0.0}
    done = call.already()
    assert done.success and done.q.tolist() == [Q_READY.tolist()] and done.plan_ms == 1000.0
    assert done.reason == "already at the goal"
    failed = call.fail("no way", expansions=3)
    assert not failed.success and failed.plan_ms == 2000.0 and failed.expansions == 3 and failed.reason == "no way"
    with pytest.raises(InputError, match=r"q_start must be 7 finite angles .* got \(6,\), \(3,\)"):
        PlanCall.begin(lambda: 0.0, np.zeros(6), Goal(np.zeros(3)))
    with pytest.raises(InputError, match="3 finite coordinates"):
        PlanCall.begin(lambda: 0.0, Q_READY, Goal(np.array([0.0, np.nan, 0.0])))
