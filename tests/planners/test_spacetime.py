"""Space-time timing of routes among moving spheres, and the graph planner built on it."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from dvi.planners.base import Goal, Route
from dvi.planners.latent import LatentGraphOptions, LatentGraphPlanner
from dvi.planners.spacetime import SpaceTimeGraphPlanner, SpaceTimePlannerOptions
from dvi.planners.timed import (
    SpaceTimeOptions,
    TimedRoute,
    departures_clear,
    motion_clear,
    start_caps,
    time_route,
    time_straights,
)
from dvi.world.fast import sphere_world
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_READY
from dvi.world.obstacles import Obstacles
from dvi.world.timing import straight_samples, trajectory_duration

#: A long straight move (0.7 s), so the hand sweeps well away from where it starts.
Q_GOAL = Q_READY + np.array([1.2, 0.3, 0.0, 0.4, 0.0, -0.2, 0.0])

OPTS = SpaceTimeOptions()


def _crossing(delay: float = 0.0, speed: float = 1.5):
    """An obstacle that sweeps fast across the middle of the straight move Q_READY -> Q_GOAL while the arm
    would pass there (delay s later), far from the start and the goal configurations at every instant."""
    u, q = straight_samples(Q_READY, Q_GOAL)
    mid = len(u) // 2
    centre = sphere_world(q[mid][None])[0]
    rng = np.random.default_rng(7)
    ends = (
        (sphere_world(Q_READY[None]), np.arange(0.0, 1.2, 0.01)),
        (sphere_world(Q_GOAL[None]), np.arange(0.3, 2.0, 0.01)),
    )
    moved = np.flatnonzero(
        np.minimum(np.linalg.norm(centre - ends[0][0][0], axis=1), np.linalg.norm(centre - ends[1][0][0], axis=1))
        > 0.12
    )
    for _ in range(400):
        s = int(rng.choice(moved))
        d = rng.normal(size=3)
        v = d / np.linalg.norm(d) * speed
        obs = Obstacles((centre[s] - (u[mid] + delay) * v)[None], np.array([0.04]), v[None])
        if all(departures_clear(w, np.zeros(1), times, obs, OPTS).all() for w, times in ends):
            return obs
    raise AssertionError("no crossing obstacle found")  # pragma: no cover


def test_no_obstacles_takes_the_rest_to_rest_time():
    timed = time_route(np.vstack([Q_READY, Q_GOAL]), Obstacles.none())
    assert timed.waited == 0.0
    assert timed.arrival == pytest.approx(trajectory_duration(np.vstack([Q_READY, Q_GOAL])))
    q, t = timed.trajectory()
    assert np.allclose(q[0], Q_READY) and np.allclose(q[-1], Q_GOAL) and np.all(np.diff(t) > 0)


def test_an_obstacle_crossing_the_path_is_waited_for():
    obs = _crossing()
    route = np.vstack([Q_READY, Q_GOAL])
    u, q = straight_samples(Q_READY, Q_GOAL)
    assert not departures_clear(sphere_world(q), u, np.zeros(1), obs, OPTS)[0]  # going at once hits it
    timed = time_route(route, obs)
    assert timed is not None and timed.waited > 0
    qs, ts = timed.trajectory()
    assert motion_clear(ts, qs, obs, OPTS)
    assert timed.arrival == pytest.approx(timed.depart[0] + u[-1])


def test_hold_until_keeps_the_goal_clear():
    # An obstacle that passes through the goal configuration about 1 s from now.
    centre = sphere_world(Q_GOAL[None])[0, 55]
    v = np.array([0.0, 0.0, -0.3])
    obs = Obstacles((centre - 1.0 * v)[None], np.array([0.04]), v[None])
    route = np.vstack([Q_READY, Q_GOAL])
    quick = time_route(route, obs, hold_until=0.0)
    assert quick is not None
    held = time_route(route, obs, hold_until=2.0)
    assert held is not None and held.arrival >= quick.arrival
    qs, ts = held.trajectory(final_hold=True)
    assert ts[-1] == pytest.approx(2.0) and motion_clear(ts, qs, obs, OPTS)


@pytest.fixture(scope="module")
def planner(graph_q):
    return SpaceTimeGraphPlanner(LatentGraphPlanner(graph_q(), LatentGraphOptions(margin=0.0)))


def test_planner_goes_straight_when_nothing_is_in_the_way(planner):
    goal = Goal(catch_point(Q_GOAL[None])[0], 0.01, Q_GOAL)
    result = planner.plan(Q_READY, goal, Obstacles.none())
    assert result.success and result.reason == Route.DIRECT
    assert np.linalg.norm(catch_point(result.q[-1:])[0] - goal.point) <= goal.tolerance


def test_planner_waits_for_a_crossing_obstacle_and_stays_clear(planner):
    obs = _crossing()
    goal = Goal(catch_point(Q_GOAL[None])[0], 0.01, Q_GOAL)
    result = planner.plan(Q_READY, goal, obs)
    assert result.success and result.reason in (Route.WAIT_DIRECT, Route.OTHER_IK, Route.SPACETIME_SEARCH)
    assert motion_clear(result.t, result.q, obs, OPTS)


def _departures_clear_numpy(world, u, taus, obstacles, options, cap=None):
    """The reference: every (departure, sample, sphere, obstacle) gap in numpy, no pruning."""
    from dvi.world.spheres import panda_spheres

    times = taus[:, None] + u[None, :]  # (J, n)
    centres = obstacles.centres[None, None] + times[..., None, None] * obstacles.velocities[None, None]  # (J, n, M, 3)
    margin = options.margin_at(times)[..., None]  # (J, n, 1)
    if cap is not None:
        margin = np.minimum(margin, cap[None, None] + options.cap_rate * np.maximum(times, 0.0)[..., None])
    d = np.linalg.norm(world[None, :, :, None, :] - centres[:, :, None], axis=-1)  # (J, n, S, M)
    gap = d - panda_spheres().radius[None, None, :, None] - obstacles.radii - margin[:, :, None]
    return (gap >= 0).all(axis=(1, 2, 3))


@pytest.mark.parametrize("seed", range(8))
def test_compiled_departure_check_matches_the_plain_one(seed):
    from dvi.world.fast import sphere_world

    rng = np.random.default_rng(seed)
    u, q = straight_samples(Q_READY, Q_GOAL)
    hand = catch_point(q[len(q) // 2][None])[0]
    m = int(rng.integers(1, 3))
    # spheres that start 0.8 m away and cross the hand's path at 1 m/s: some departures are clear
    direction = rng.normal(size=(m, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    obstacles = Obstacles(hand + 0.8 * direction, rng.uniform(0.03, 0.06, m), -1.0 * direction)
    taus = np.arange(0.0, 1.5, 0.05)
    options = SpaceTimeOptions()
    world = sphere_world(q)
    cap = rng.uniform(-0.005, 0.02, m) if seed % 2 else None
    got = departures_clear(world, u, taus, obstacles, options, cap)
    want = _departures_clear_numpy(world, u, taus, obstacles, options, cap)
    np.testing.assert_array_equal(got, want)
    assert 0 < want.sum() < len(want)  # the case mixes clear and blocked departures


@pytest.mark.parametrize("seed", range(6))
def test_batched_straight_timing_matches_time_route(seed):
    """`time_straights` gives, goal by goal, the answer of `time_route` on the two-waypoint route: the same
    departure, arrival and hold, or None (obstacles crossing the moves, holds, a start inside the margin)."""
    rng = np.random.default_rng(seed)
    goals = np.vstack([Q_READY + rng.uniform(-0.8, 0.8, (10, 7)), Q_READY[None]])  # and one move of no length
    hand = catch_point(Q_READY[None] + 0.5 * (goals[:1] - Q_READY))[0]
    m = int(rng.integers(1, 4))
    direction = rng.normal(size=(m, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    speed = rng.uniform(0.2, 1.0, (m, 1))
    sign = np.where(rng.random((m, 1)) < 0.5, 1.0, -1.0)  # leaving the middle of the moves (a wait helps) or coming
    obstacles = Obstacles(
        hand + np.where(sign > 0, 0.1, 0.5) * direction, rng.uniform(0.03, 0.08, m), sign * speed * direction
    )
    if seed == 5:  # the start inside the margin: its cap applies to the first moves
        near = sphere_world(Q_READY[None])[0, 60]
        obstacles = Obstacles(near[None] + [[0.0, 0.0, 0.065]], np.array([0.04]), np.array([[0.0, 0.0, 0.3]]))
        assert (start_caps(Q_READY, obstacles, OPTS) < OPTS.margin).any()
    holds = rng.uniform(0.0, 2.0, len(goals)) if seed % 2 else np.zeros(len(goals))
    got = time_straights(Q_READY, goals, obstacles, OPTS, holds)
    want = [time_route(np.vstack([Q_READY, g]), obstacles, OPTS, h) for g, h in zip(goals, holds)]
    assert [w is None for w in want] == [g is None for g in got]
    for g, w in zip(got, want):
        if w is not None:
            np.testing.assert_allclose(
                [g.depart[0], g.arrival, g.hold_until], [w.depart[0], w.arrival, w.hold_until], rtol=0, atol=1e-9
            )
            np.testing.assert_array_equal(g.waypoints, w.waypoints)
    # Bounded arrivals: the same answers where they arrive by the bound, None where later.
    arrivals = [w.arrival for w in want if w is not None]
    if arrivals:
        by = float(np.median(arrivals))
        bounded = time_straights(Q_READY, goals, obstacles, OPTS, holds, by)
        assert [b is None for b in bounded] == [w is None or w.arrival > by + 1e-9 for w in want]
        assert all(b is None or b.arrival == g.arrival for b, g in zip(bounded, got))
    if seed == 0:  # the case has waits
        assert any(w is not None and w.waited > 0 for w in want)
    if seed == 5:  # and blocked moves beside clear ones
        assert any(w is None for w in want) and any(w is not None for w in want)


def test_a_blocked_straight_segment_is_passed_by_another_ik_solution(graph_q):
    """An obstacle standing on the straight segment's middle: the segment to another configuration with the
    same catch point passes it (routes through the graph switched off, so nothing else can answer)."""
    from dvi.world.checker import CollisionChecker

    u, q = straight_samples(Q_READY, Q_GOAL)
    mid = sphere_world(q[len(u) // 2][None])[0]
    ends = np.vstack([sphere_world(Q_READY[None])[0], sphere_world(Q_GOAL[None])[0]])
    far = np.linalg.norm(mid[:, None] - ends[None], axis=2).min(axis=1)
    obs = Obstacles(mid[int(np.argmax(far))][None], np.array([0.05]))
    goal = Goal(catch_point(Q_GOAL[None])[0], 0.01, Q_GOAL)
    graph = LatentGraphPlanner(graph_q(), LatentGraphOptions(margin=0.0))
    # (a generous budget: the answer is tested, not the wall-clock deadline)
    only_straight = SpaceTimePlannerOptions(via_nodes=0, route_sweeps=(), exact_fallback=False, time_budget_s=10.0)
    kept = SpaceTimeGraphPlanner(graph, dataclasses.replace(only_straight, goal_alternatives=0)).plan(
        Q_READY, goal, obs
    )
    assert not kept.success
    result = SpaceTimeGraphPlanner(graph, only_straight).plan(Q_READY, goal, obs)
    assert result.success and result.reason == Route.OTHER_IK
    assert np.linalg.norm(catch_point(result.q[-1:])[0] - goal.point) <= goal.tolerance
    assert np.abs(result.q[-1] - Q_GOAL).max() > 0.05  # another configuration
    assert CollisionChecker(obs.centres, obs.radii).path_free(result.q, 0.01)


def test_other_ik_solutions_are_solved_once_per_start(planner, monkeypatch):
    import dvi.planners.spacetime as spacetime

    calls = []
    solve = spacetime.ik_alternatives

    def counted(q_from, points, *args, **kw):
        calls.append(len(points))
        return solve(q_from, points, *args, **kw)

    monkeypatch.setattr(spacetime, "ik_alternatives", counted)
    start = Q_READY + 0.05
    points = catch_point(np.vstack([Q_GOAL, Q_READY + 0.3])[None].reshape(-1, 7))
    first = planner.alternatives(start, points)
    again = planner.alternatives(start, points[:1])  # the selection, then the planner call for its best point
    assert calls == [2] and np.array_equal(again[0], first[0]) and len(first[0]) > 0
    planner.alternatives(start + 0.1, points[:1])
    assert calls == [2, 1]


def _timed_calls(planner, monkeypatch) -> list[tuple[int, float]]:
    """(waypoints, hold s) of every route `planner` times from now on (3 waypoints: a two-segment detour)."""
    calls = []
    inner = planner.timed

    def counted(q_start, route, obstacles, hold_s, *deadline):
        calls.append((len(route), float(hold_s)))
        return inner(q_start, route, obstacles, hold_s, *deadline)

    monkeypatch.setattr(planner, "timed", counted)
    return calls


def test_straight_segments_are_timed_once_per_start_and_obstacles(planner, monkeypatch):
    import dvi.planners.spacetime as spacetime

    calls = []
    inner = spacetime.time_straights

    def counted(q_start, goals, obstacles, options, hold_until, by=np.inf):
        calls.append((len(goals), *sorted(set(np.ravel(hold_until).tolist()))))
        return inner(q_start, goals, obstacles, options, hold_until, by)

    monkeypatch.setattr(spacetime, "time_straights", counted)
    obs = Obstacles(np.array([[0.3, 0.3, 1.2]]), np.array([0.05]), np.array([[0.0, 0.1, 0.0]]))
    first = planner.straight(Q_READY, Q_GOAL, obs, 0.5)
    again = planner.straight(Q_READY.copy(), Q_GOAL.copy(), obs, 0.5)  # the selection, then its planner call
    assert first is not None and again is first and calls == [(1, 0.5)]
    planner.straight(Q_READY, Q_GOAL, obs, 0.7)  # another hold: timed again
    moved = Obstacles(obs.centres + 0.01, obs.radii, obs.velocities)
    assert planner.straight(Q_READY, Q_GOAL, moved, 0.5) is not None  # other obstacles: timed again
    planner.straight(Q_READY + 0.01, Q_GOAL, moved, 0.5)  # another start: timed again
    assert [hold for _, hold in calls] == [0.5, 0.7, 0.5, 0.5]
    others = np.vstack([Q_GOAL + 0.05, Q_GOAL - 0.05, Q_GOAL])
    planner.soonest_straight(Q_READY + 0.01, others, moved, 0.5)  # in one batch, less the one timed already
    assert calls[-1] == (2, 0.5)
    # Timed only for arrivals by a short `before`: nothing arrives, and a question without that bound asks again.
    start = Q_READY + 0.02
    assert planner.soonest_straight(start, Q_GOAL[None], moved, 0.5, before=0.05) is None
    n = len(calls)
    assert planner.straight(start, Q_GOAL, moved, 0.5) is not None and len(calls) == n + 1
    # A timing found is the soonest for any bound: kept.
    assert planner.soonest_straight(start, Q_GOAL[None], moved, 0.5, before=10.0) is not None and len(calls) == n + 1


def test_a_start_inside_the_margin_may_leave_but_not_stay():
    """The conservative spheres of a start may overlap an obstacle that the meshes clear (the start cap), but
    that allowance is no promise elsewhere: it grows back at cap_rate, so standing there is refused soon."""
    from dvi.world.fast import sphere_world

    world = sphere_world(Q_READY[None])
    hand = catch_point(Q_READY[None])[0]
    obstacles = Obstacles(hand[None] + [[0.0, 0.0, 0.07]], np.array([0.05]), np.array([[0.0, 0.0, 0.0]]))
    options = SpaceTimeOptions()
    cap = start_caps(Q_READY, obstacles, options)
    assert cap[0] < options.margin  # the start is inside the margin (on the sphere model)
    times = np.array([0.0, 0.05, 1.0])
    ok = departures_clear(world, np.zeros(1), times, obstacles, options, cap)
    assert ok[0] and ok[1] and not ok[2]  # standing still is allowed for a moment, not for a second


def test_a_timing_from_a_start_inside_the_sphere_margin_is_rechecked_on_the_meshes(planner):
    """Where the conservative spheres already overlap an obstacle that the meshes clear, the timing may only
    leave; the timed motion is re-checked on the meshes, so an obstacle that walks into the link is refused."""
    from dvi.world.clearance import sphere_bound
    from dvi.world.panda import shared_world

    world = shared_world()
    world.set_q(Q_READY)
    hand = catch_point(Q_READY[None])[0]
    side = np.array([0.0, 1.0, 0.0])
    radius, centre = 0.04, None
    for d in np.arange(0.30, 0.0, -0.002):  # the nearest centre beside the hand that the meshes clear by 1 cm
        if world.sphere_distance(hand + d * side, radius) < 0.01:
            break
        centre = hand + d * side
    # inside the spheres' margin
    assert sphere_bound(Q_READY[None], centre[None], np.array([radius]))[0, 0] < OPTS.margin
    route = TimedRoute(np.vstack([Q_READY, Q_READY + 0.01]), np.zeros(1), np.array([0.0, 0.05]), 1.0)
    standing = Obstacles(centre[None], np.array([radius]), np.zeros((1, 3)))
    coming = Obstacles(centre[None], np.array([radius]), -0.05 * side[None])  # 5 cm/s onto the hand
    assert start_caps(Q_READY, coming, OPTS)[0] < OPTS.margin
    assert planner._mesh_clear(route, standing, hold_s=1.0)
    assert not planner._mesh_clear(route, coming, hold_s=1.0)
    # and `timed` asks the meshes for such a start: the obstacle walking in makes the hold impossible
    assert planner.timed(Q_READY, route.waypoints, standing, hold_s=1.0) is not None
    assert planner.timed(Q_READY, route.waypoints, coming, hold_s=1.0) is None


def test_no_detour_is_begun_once_the_budget_is_spent(monkeypatch, graph_q):
    # A (barely) moving obstacle on the middle of the straight move: no wait passes it.
    u, q = straight_samples(Q_READY, Q_GOAL)
    obs = Obstacles(sphere_world(q[len(u) // 2][None])[0][-3][None], np.array([0.05]), np.array([[0.0, 0.0, 1e-3]]))
    goal = Goal(catch_point(Q_GOAL[None])[0], 0.01, Q_GOAL)
    graph = LatentGraphPlanner(graph_q(), LatentGraphOptions(margin=0.0))
    detours = SpaceTimePlannerOptions(goal_alternatives=0, route_sweeps=(), via_nodes=8, time_budget_s=10.0)
    planner = SpaceTimeGraphPlanner(graph, detours)
    calls = _timed_calls(planner, monkeypatch)
    planner.plan(Q_READY, goal, obs)
    assert 3 in [n for n, _ in calls]  # with time left, two-segment detours are timed
    spent = SpaceTimeGraphPlanner(graph, dataclasses.replace(detours, time_budget_s=0.0))
    calls = _timed_calls(spent, monkeypatch)
    result = spent.plan(Q_READY, goal, obs)
    assert 3 not in [n for n, _ in calls] and "via" not in result.timings
    calls = _timed_calls(planner, monkeypatch)  # a caller's deadline ends the roomy budget as well
    result = planner.plan(Q_READY, goal, obs, deadline=0.0)
    assert 3 not in [n for n, _ in calls] and "via" not in result.timings


def test_the_budget_is_spent_on_the_planners_clock(monkeypatch, graph_q):
    u, q = straight_samples(Q_READY, Q_GOAL)
    obs = Obstacles(sphere_world(q[len(u) // 2][None])[0][-3][None], np.array([0.05]), np.array([[0.0, 0.0, 1e-3]]))
    goal = Goal(catch_point(Q_GOAL[None])[0], 0.01, Q_GOAL)
    graph = LatentGraphPlanner(graph_q(), LatentGraphOptions(margin=0.0))
    options = SpaceTimePlannerOptions(goal_alternatives=0, time_budget_s=0.5)
    ticks = itertools.count()  # a clock that advances 1 s every time it is read
    ticking = SpaceTimeGraphPlanner(graph, options, clock=lambda: float(next(ticks)))
    result = ticking.plan(Q_READY, goal, obs)
    assert not result.success
    assert result.reason == "the straight segment is blocked at every wait; time budget of 0.5 s spent"
    # A frozen clock never ends the call, however small its budget: the detours and routes are tried.
    frozen = SpaceTimeGraphPlanner(graph, dataclasses.replace(options, time_budget_s=1e-9), clock=lambda: 0.0)
    calls = _timed_calls(frozen, monkeypatch)
    result = frozen.plan(Q_READY, goal, obs)
    assert 3 in [n for n, _ in calls] and "time budget" not in result.reason
    assert result.plan_ms == 0.0 and set(result.timings.values()) == {0.0}
