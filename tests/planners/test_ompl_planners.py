"""OMPL baselines: trivial goal, detour around a sphere, covered goal, determinism, algorithm names."""

from __future__ import annotations

import itertools
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dvi.errors import InputError
from dvi.planners.base import Goal, PlanResult
from dvi.planners.ompl_planners import ALGORITHMS, OmplOptions, OmplPlanner, _bisection_order, motion_free
from dvi.world.checker import CollisionChecker
from dvi.world.kinematics import catch_point
from dvi.world.limits import A_MAX, Q_READY, V_MAX
from dvi.world.obstacles import Obstacles

Q_GOAL = Q_READY + np.array([1.2, 0, 0, 0, 0, 0, 0])  # base turned 1.2 rad
P_START = catch_point(Q_READY[None])[0]
P_GOAL = catch_point(Q_GOAL[None])[0]


def _arc_point(angle: float) -> np.ndarray:
    """The catch point of Q_READY turned `angle` rad about the base axis (on the straight joint-space path)."""
    q = Q_READY.copy()
    q[0] += angle
    return catch_point(q[None])[0]


#: A sphere on the catch point's arc half way to the goal: the direct joint-space motion hits it.
WALL = Obstacles(_arc_point(0.6)[None], np.array([0.07]), np.zeros((1, 3)))


@pytest.fixture(scope="module")
def rrtconnect() -> OmplPlanner:
    return OmplPlanner(OmplOptions(algorithm="rrtconnect", time_budget_s=1.0, seed=3))


def _check_trajectory(r: PlanResult, goal: Goal, obstacles: Obstacles) -> None:
    assert r.success, r.reason
    assert r.q.shape[1] == 7 and r.t.shape == (len(r.q),)
    np.testing.assert_allclose(r.q[0], Q_READY, atol=1e-9)
    assert np.all(np.diff(r.t) > 0)
    # An independent checker (own pybullet client) re-validates the dense trajectory at 0.01 rad.
    independent = CollisionChecker(obstacles.centres, obstacles.radii, margin=0.0)
    assert independent.first_blocked_segment(r.q, 0.01) == -1
    assert np.linalg.norm(catch_point(r.q[-1:])[0] - goal.point) <= goal.tolerance
    if len(r.q) > 2:
        dt = np.diff(r.t)[:, None]
        v = np.diff(r.q, axis=0) / dt
        assert np.all(np.abs(v) <= V_MAX * (1 + 1e-6))
        a = np.diff(v, axis=0) / dt[1:]
        assert np.all(np.abs(a) <= A_MAX * (1 + 1e-3))


def test_goal_at_current_catch_point_is_a_trivial_success(rrtconnect):
    r = rrtconnect.plan(Q_READY, Goal(P_START + [0.003, 0, 0]), Obstacles.none())
    assert r.success and r.reason == ""
    assert len(r.q) == 1 and r.t[0] == 0.0
    np.testing.assert_allclose(r.q[0], Q_READY)
    assert r.plan_ms < 100


def test_sphere_between_start_and_goal_forces_a_detour(rrtconnect):
    # The obstacle really blocks the direct motion.
    assert not CollisionChecker(WALL.centres, WALL.radii).segment_free(Q_READY, Q_GOAL, 0.01)
    goal = Goal(P_GOAL, tolerance=0.01)
    r = rrtconnect.plan(Q_READY, goal, WALL)
    _check_trajectory(r, goal, WALL)
    assert not CollisionChecker(WALL.centres, WALL.radii).segment_free(r.q[0], r.q[-1], 0.01)
    assert {"ik", "solve", "simplify", "validate", "timing"} <= set(r.timings)
    assert r.plan_ms >= sum(r.timings.values()) - 1e-6
    assert r.expansions > 0


def test_goal_inside_an_obstacle_fails_with_reason(rrtconnect):
    covered = Obstacles(P_GOAL[None], np.array([0.05]), np.zeros((1, 3)))
    r = rrtconnect.plan(Q_READY, Goal(P_GOAL), covered)
    assert not r.success
    assert r.reason == "no collision-free IK solution for the goal"
    np.testing.assert_allclose(r.q, Q_READY[None])
    assert "ik" in r.timings and r.plan_ms > 0


def test_start_in_collision_fails_with_reason(rrtconnect):
    on_hand = Obstacles(P_START[None], np.array([0.03]), np.zeros((1, 3)))
    r = rrtconnect.plan(Q_READY, Goal(P_GOAL), on_hand)
    assert not r.success and r.reason == "start configuration is not collision-free"


_DETERMINISM = textwrap.dedent(
    """
    import numpy as np
    from dvi.planners.base import Goal
    from dvi.world.obstacles import Obstacles
    from dvi.planners.ompl_planners import OmplOptions, OmplPlanner
    from tests.planners.test_ompl_planners import P_GOAL, Q_READY, WALL
    # simplify=False and a loose budget: a binding time limit would make the result load-dependent.
    p = OmplPlanner(OmplOptions(algorithm="rrtconnect", time_budget_s=5.0, simplify=False, seed=7))
    r = p.plan(Q_READY, Goal(P_GOAL), WALL)
    assert r.success, r.reason
    print(repr(r.q.round(12).tolist()))
    """
)


def test_fixed_seed_gives_the_same_path_in_separate_processes():
    runs = [
        subprocess.run(
            [sys.executable, "-c", _DETERMINISM],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=Path(__file__).resolve().parents[2],
        )
        for _ in range(2)
    ]
    for run in runs:
        assert run.returncode == 0, run.stderr[-2000:]
    paths = [run.stdout.strip().splitlines()[-1] for run in runs]
    assert paths[0] == paths[1]
    # No nanobind leak report at exit: every OMPL object is freed inside plan().
    assert "leaked" not in runs[0].stderr


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_each_algorithm_builds_and_plans_a_free_query(algorithm):
    goal = Goal(_arc_point(0.4), tolerance=0.01)
    p = OmplPlanner(OmplOptions(algorithm=algorithm, time_budget_s=0.5, stop_at_first=True, seed=1))
    assert p.name == algorithm
    r = p.plan(Q_READY, goal, Obstacles.none())
    _check_trajectory(r, goal, Obstacles.none())
    assert r.plan_ms < 2000


def test_unknown_algorithm_names_the_valid_ones():
    with pytest.raises(InputError) as e:
        OmplOptions(algorithm="prm")
    assert str(e.value) == "unknown OMPL algorithm 'prm'; valid: rrt, rrtstar, rrtconnect, bitstar"


def test_bad_options_are_refused():
    with pytest.raises(InputError, match="time_budget_s must be > 0"):
        OmplOptions(time_budget_s=0)
    with pytest.raises(InputError, match="goal_bias must be in"):
        OmplOptions(goal_bias=1.5)


def test_motion_check_matches_segment_free_and_covers_every_step():
    for n in (1, 2, 3, 7, 64, 100):
        assert sorted(_bisection_order(n).tolist()) == list(range(n))
    checker = CollisionChecker(WALL.centres, WALL.radii)
    assert motion_free(checker, Q_READY, Q_GOAL, 0.01) is False
    q_side = Q_READY + np.array([0, -0.3, 0, 0, 0, 0, 0])
    assert motion_free(checker, Q_READY, q_side, 0.01) == checker.segment_free(Q_READY, q_side, 0.01) is True


def test_the_budget_is_spent_on_the_planners_clock():
    ticks = itertools.count()  # a clock that advances 1 s every time it is read
    ticking = OmplPlanner(OmplOptions(time_budget_s=0.5, seed=3), clock=lambda: float(next(ticks)))
    r = ticking.plan(Q_READY, Goal(P_GOAL), WALL)
    assert not r.success and r.reason == "time budget spent on IK"
    # A frozen clock leaves the whole budget to OMPL's own (wall-time) search and times the call at 0 ms.
    frozen = OmplPlanner(OmplOptions(time_budget_s=1.0, seed=3), clock=lambda: 0.0)
    r = frozen.plan(Q_READY, Goal(P_GOAL), WALL)
    _check_trajectory(r, Goal(P_GOAL), WALL)
    assert r.plan_ms == 0.0 and set(r.timings.values()) == {0.0}
