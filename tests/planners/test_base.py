"""The planner protocols: every built planner declares what the control loop calls on it."""

from __future__ import annotations

import time

from dvi.planners.base import Planner, SpaceTimePlanner
from dvi.planners.direct import DirectPlanner
from dvi.planners.latent import LatentGraphOptions, LatentGraphPlanner
from dvi.planners.ompl_planners import OmplOptions, OmplPlanner
from dvi.planners.ompl_spacetime import OmplSpaceTimePlanner
from dvi.planners.spacetime import SpaceTimeGraphPlanner
from tests.graph.fixtures import graph_q


def test_every_planner_satisfies_its_protocol(world):
    graph = LatentGraphPlanner(graph_q(), LatentGraphOptions(margin=0.0), world=world)
    joint_space = [graph, OmplPlanner(OmplOptions(seed=3), world), DirectPlanner()]
    spacetime = [SpaceTimeGraphPlanner(graph), OmplSpaceTimePlanner(world=world)]
    for planner in joint_space:
        assert isinstance(planner, Planner) and not isinstance(planner, SpaceTimePlanner), planner.name
        assert planner.spacetime is False and planner.clock is time.perf_counter
    for planner in spacetime:
        assert isinstance(planner, SpaceTimePlanner), planner.name
        assert planner.spacetime is True and planner.clock is time.perf_counter


def test_a_planner_keeps_the_clock_it_is_given(world):
    def clock() -> float:
        return 0.0

    graph = LatentGraphPlanner(graph_q(), LatentGraphOptions(margin=0.0), world=world, clock=clock)
    spacetime = SpaceTimeGraphPlanner(graph, clock=clock)
    assert spacetime.clock is clock and spacetime.router.clock is clock and spacetime.exact_router.clock is clock
    assert OmplPlanner(OmplOptions(seed=3), world, clock).clock is clock
    assert OmplSpaceTimePlanner(world=world, clock=clock)._ik.clock is clock
    assert DirectPlanner(clock).clock is clock
