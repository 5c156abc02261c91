"""One clock for the loop and its planner: a frozen clock makes the same choices as a timed run whose
calls all fit their budgets, and a clock that runs out spends every budget."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from dvi.control.loop import run_episode
from dvi.control.truth import judge
from dvi.planners.latent import LatentGraphOptions, LatentGraphPlanner
from dvi.planners.spacetime import SpaceTimeGraphPlanner
from dvi.world.kinematics import catch_point
from tests.control.helpers import Q_GOAL, ScriptedEstimator, flying_task_with, frames
from tests.planners.helpers import Q_GOAL as Q_FAR
from tests.planners.helpers import crossing


class Ticking:
    """A clock `step` s later at every read."""

    def __init__(self, step: float) -> None:
        self.step, self.reads = step, itertools.count(1)

    def __call__(self) -> float:
        return next(self.reads) * self.step


def _throw(graph_q, clock):
    """A throw to the catch point of the long move's goal (at 1.0 s), across which an obstacle sweeps fast,
    caught by the space-time graph planner on `clock`: (episode, caught by the judge)."""
    goal = catch_point(Q_FAR[None])[0]
    v = np.array([-0.4, 0.0, 0.0])
    obs = crossing()
    sc = flying_task_with([(obs.centres[0], obs.velocities[0], float(obs.radii[0]))], goal - v, v, limit=2.0)
    planner = SpaceTimeGraphPlanner(
        LatentGraphPlanner(graph_q(), LatentGraphOptions(margin=0.0), clock=clock), clock=clock
    )
    ep = run_episode(sc, 0, planner, ScriptedEstimator(goal - v, v, ready_at=0.05), frames(2.0), clock=clock)
    return ep, judge(sc, 0, ep.t, ep.q).success


def test_a_frozen_clock_makes_the_choices_of_a_run_whose_calls_fit_their_budgets(graph_q):
    frozen, caught = _throw(graph_q, lambda: 0.0)
    # 1 us a read: every call ends far inside its budgets and below one step of simulated time
    timed, timed_caught = _throw(graph_q, Ticking(1e-6))
    assert caught and timed_caught and "wait, then straight" in {c.route for c in frozen.calls if c.success}
    assert len(frozen.calls) >= 3 and all(c.wall_ms < 1.0 for c in timed.calls)
    assert [(c.t, c.reason, c.route, c.success) for c in frozen.calls] == [
        (c.t, c.reason, c.route, c.success) for c in timed.calls
    ]
    np.testing.assert_array_equal(frozen.q, timed.q)


def test_every_budget_reads_the_injected_clock(graph_q):
    """A clock 1 s later at every read spends each budget at its first look: the throw's choice begins no
    further stage, its calls take whole seconds of the loop's clock, and the catch is lost."""
    spent, spent_caught = _throw(graph_q, Ticking(1.0))
    frozen, caught = _throw(graph_q, lambda: 0.0)
    assert caught and not spent_caught  # the budgets spent at once cost the catch
    assert {c.route for c in frozen.calls} != {c.route for c in spent.calls}
    assert all(c.wall_ms >= 1000.0 for c in spent.calls)


def test_a_planner_on_another_clock_is_refused(graph_q):
    planner = SpaceTimeGraphPlanner(LatentGraphPlanner(graph_q(), LatentGraphOptions(margin=0.0)))
    goal = catch_point(Q_GOAL[None])[0]
    v = np.array([-0.4, 0.0, 0.0])
    sc = flying_task_with([], goal - 0.9 * v, v)
    with pytest.raises(ValueError, match=r"^the planner reads another clock than the control loop"):
        run_episode(sc, 0, planner, ScriptedEstimator(goal - 0.9 * v, v), frames(), clock=lambda: 0.0)
