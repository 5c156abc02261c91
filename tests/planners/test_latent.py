"""LatentGraphPlanner: trivial queries, detours, unreachable targets, masking vs exact checks, timing limits."""

import dataclasses
import itertools
import time

import numpy as np
import pytest

from dvi.errors import InputError
from dvi.graph import kernels as K
from dvi.planners.base import Goal
from dvi.planners.latent import LatentGraphOptions, LatentGraphPlanner
from dvi.world.checker import CollisionChecker
from dvi.world.clearance import sphere_gaps
from dvi.world.kinematics import catch_point
from dvi.world.limits import A_MAX, Q_READY, V_MAX
from dvi.world.obstacles import Obstacles
from dvi.world.paths import interpolate
from dvi.world.spheres import panda_spheres
from dvi.world.timing import finite_difference_limits


@pytest.fixture(scope="module")
def planner(world, graph_q):
    return LatentGraphPlanner(graph_q(4000), LatentGraphOptions(), world=world)


def _assert_valid(res, goal, obstacles, margin=0.0):
    assert res.success, res.reason
    assert np.linalg.norm(catch_point(res.q[-1:])[0] - goal.point) <= goal.tolerance
    ch = CollisionChecker(obstacles.centres, obstacles.radii, margin=margin)
    assert ch.path_free(res.q, 0.01)  # the dense trajectory, re-checked independently
    v, a = finite_difference_limits(res.q, res.t)
    assert np.all(v <= V_MAX + 1e-9) and np.all(a <= A_MAX + 1e-6)
    assert np.all(np.diff(res.t) <= 0.01 + 1e-12)


def test_trivial_start_equals_goal(planner):
    goal = Goal(catch_point(Q_READY[None])[0])
    res = planner.plan(Q_READY, goal, Obstacles.none())
    assert res.success and res.q.shape == (1, 7) and res.t.tolist() == [0.0]


def test_plain_query_without_obstacles(planner):
    q_goal = Q_READY + np.array([1.0, 0.3, 0, 0.4, 0, -0.3, 0])
    goal = Goal(catch_point(q_goal[None])[0])
    res = planner.plan(Q_READY, goal, Obstacles.none())
    _assert_valid(res, goal, Obstacles.none())
    assert set(res.timings) >= {"mask", "search", "edges", "goal", "validate", "timing"}


def test_wall_forces_a_detour(planner):
    q_goal = Q_READY + np.array([1.6, 0.4, 0, 0.5, 0, -0.2, 0])
    direct = interpolate(Q_READY, q_goal, 0.01)
    mid = catch_point(direct[len(direct) // 2][None])[0]
    obstacles = Obstacles(mid[None], np.array([0.12]), np.zeros((1, 3)))
    ch = CollisionChecker(obstacles.centres, obstacles.radii, margin=0.01)
    assert ch.config_free(Q_READY) and ch.config_free(q_goal) and not ch.segment_free(Q_READY, q_goal)
    goal = Goal(catch_point(q_goal[None])[0])
    res = planner.plan(Q_READY, goal, obstacles)
    _assert_valid(res, goal, obstacles, margin=0.01)
    # The path detours: some sample keeps clear of the wall that the straight line crosses.
    assert CollisionChecker(obstacles.centres, obstacles.radii).clearance(res.q[len(res.q) // 2]) > 0.01


def test_time_budget_stops_the_search(planner, world):
    q_goal = Q_READY + np.array([1.6, 0.4, 0, 0.5, 0, -0.2, 0])
    direct = interpolate(Q_READY, q_goal, 0.01)
    mid = catch_point(direct[len(direct) // 2][None])[0]
    obstacles = Obstacles(mid[None], np.array([0.12]), np.zeros((1, 3)))
    goal = Goal(catch_point(q_goal[None])[0])
    tight = LatentGraphPlanner(planner.graph, LatentGraphOptions(time_budget_s=1e-6), world=world)
    res = tight.plan(Q_READY, goal, obstacles)
    assert not res.success and res.reason == "time budget of 1e-06 s spent after 0 search rounds"
    assert tight.plan(Q_READY, Goal(catch_point(Q_READY[None])[0]), obstacles).success  # trivial: no search
    with pytest.raises(InputError, match="time_budget_s must be > 0 s"):
        LatentGraphOptions(time_budget_s=0.0)
    # A caller's deadline shortens a roomy budget.
    roomy = LatentGraphPlanner(planner.graph, LatentGraphOptions(time_budget_s=10.0, direct_first=False), world=world)
    assert roomy.route(Q_READY, goal, obstacles).success
    res = roomy.route(Q_READY, goal, obstacles, deadline=time.perf_counter() - 1.0)  # already passed
    assert not res.success and res.reason == "time budget of 0 s spent after 0 search rounds"


def test_a_budgeted_search_round_stops_after_the_expansions_its_budget_allows(planner, world):
    from dvi.planners.latent import EXPANSIONS_PER_S, MIN_EXPANSIONS

    target = catch_point((Q_READY + np.array([1.2, 0.4, 0, 0.4, 0, 0, 0]))[None])[0]
    cage = Obstacles(target[None], np.array([0.12]), np.zeros((1, 3)))  # no route: a search would exhaust the graph
    free = LatentGraphPlanner(planner.graph, LatentGraphOptions(direct_first=False, exact_fallback=False), world=world)
    full = free.route(Q_READY, Goal(target), cage)
    budget = 0.02  # s: the set-up before the first round takes a few ms
    capped = LatentGraphPlanner(
        planner.graph, LatentGraphOptions(direct_first=False, exact_fallback=False, time_budget_s=budget), world=world
    )
    res = capped.route(Q_READY, Goal(target), cage)
    cap = max(MIN_EXPANSIONS, int(budget * EXPANSIONS_PER_S))
    assert full.expansions > cap  # the test graph is big enough for the cap to bite
    assert not res.success and res.reason == "time budget of 0.02 s spent in search round 1"
    assert res.expansions <= cap


def test_unreachable_and_enclosed_targets_fail_with_reason(planner):
    res = planner.plan(Q_READY, Goal(np.array([2.0, 0.0, 0.5])), Obstacles.none())
    assert not res.success and res.reason.startswith("target out of reach")
    target = catch_point((Q_READY + np.array([1.2, 0.4, 0, 0.4, 0, 0, 0]))[None])[0]
    cage = Obstacles(target[None], np.array([0.12]), np.zeros((1, 3)))  # the target sits inside an obstacle
    res = planner.plan(Q_READY, Goal(target), cage)
    assert not res.success and "no" in res.reason and res.q.shape == (1, 7)


def test_start_in_collision_is_refused(planner):
    hand = catch_point(Q_READY[None])[0]
    res = planner.plan(Q_READY, Goal(hand + 0.2), Obstacles(hand[None], np.array([0.05])))
    assert not res.success and "start configuration" in res.reason


def test_masking_agrees_with_exact_checks(planner):
    rng = np.random.default_rng(5)
    centres = rng.uniform([-0.5, -0.5, 0.2], [0.5, 0.5, 0.8], (3, 3))
    radii = np.array([0.06, 0.1, 0.08])
    obstacles = Obstacles(centres, radii)
    states = planner.node_states(obstacles)  # with the planner's margin (0.01 m)
    idx = rng.choice(len(states), 400, replace=False)
    exact = CollisionChecker(centres, radii, margin=planner.options.margin, self_collision=False).configs_free(
        planner.q[idx]
    )
    free = states[idx] == K.FREE
    assert free.sum() > 100 and (~free).sum() > 20
    assert np.all(exact[free])  # a node the mask clears is free on the meshes: never a false "free"
    # The sphere model is conservative: measured, about 55-60% of sphere-masked nodes are free on the meshes
    # (the planner settles those exactly when the search runs dry).
    assert exact[~free].mean() < 0.8
    world = panda_spheres().world_centres(planner.q[idx])
    bound = sphere_gaps(world, centres, radii + planner.options.margin).min(1)
    np.testing.assert_array_equal(free, bound >= 0)  # the compiled kernel matches the numpy sphere model


def test_swept_obstacles_mask_their_path(planner):
    hand = catch_point(Q_READY[None])[0]
    still = Obstacles(hand[None] + [0, 0.6, 0], np.array([0.05]), np.array([[0.0, -1.0, 0.0]]))
    sweeping = LatentGraphPlanner(planner.graph, LatentGraphOptions(sweep_s=1.0), world=planner.world)
    q = Q_READY[None]
    a, b, r = still.swept(0.0, 0.01)
    assert K.states_of(q, a, b, r)[0] == K.FREE
    a, b, r = still.swept(1.0, 0.01)
    assert K.states_of(q, a, b, r)[0] == K.UNSURE  # the ball sweeps through the hand within 1 s
    assert not sweeping.checker(still).config_free(Q_READY)


def test_unseen_static_tasks_claimed_plans_are_valid(planner, static_scenarios):
    sc = static_scenarios(8, seed=21)
    solved = 0
    for i in range(len(sc)):
        goal = Goal(sc.target[i])
        res = planner.plan(sc.start_q[i], goal, sc.obstacles(i))
        if res.success:
            solved += 1
            _assert_valid(res, goal, sc.obstacles(i), margin=0.0)
            assert np.linalg.norm(catch_point(res.q[-1:])[0] - sc.target[i]) <= sc.catch_radius
    assert solved >= 5  # 4000 nodes only; the >= 95% figure is measured on the make-all graph


def _ticking():
    """A clock that advances 1 s every time it is read."""
    ticks = itertools.count()
    return lambda: float(next(ticks))


def test_the_budget_is_spent_on_the_planners_clock(planner, world):
    q_goal = Q_READY + np.array([1.6, 0.4, 0, 0.5, 0, -0.2, 0])
    direct = interpolate(Q_READY, q_goal, 0.01)
    wall = Obstacles(catch_point(direct[len(direct) // 2][None])[0][None], np.array([0.12]), np.zeros((1, 3)))
    goal = Goal(catch_point(q_goal[None])[0])
    options = LatentGraphOptions(time_budget_s=0.5)
    res = LatentGraphPlanner(planner.graph, options, world=world, clock=_ticking()).plan(Q_READY, goal, wall)
    assert not res.success and res.reason == "time budget of 0.5 s spent after 0 search rounds"
    # A frozen clock never spends a budget far below the call's real time, and times the call at 0 ms.
    tiny = dataclasses.replace(options, time_budget_s=1e-6)
    frozen = LatentGraphPlanner(planner.graph, tiny, world=world, clock=lambda: 0.0)
    res = frozen.plan(Q_READY, goal, wall)
    _assert_valid(res, goal, wall, margin=0.01)
    assert res.plan_ms == 0.0 and set(res.timings.values()) == {0.0}
