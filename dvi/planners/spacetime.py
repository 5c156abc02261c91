"""Space-time planners on the timing of `dvi.planners.timed`: `SpaceTimeBase` (what every space-time planner
shares: static obstacles on the meshes, moving ones in time, kept straight-segment answers) and
`SpaceTimeGraphPlanner` (straight segments, other IK solutions, detours and graph routes, each timed among
the moving obstacles; the soonest arrival wins).
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from dvi.planners.base import Goal, PlanCall, PlanResult, Route
from dvi.planners.timed import (
    SpaceTimeOptions,
    TimedRoute,
    departures_clear,
    start_caps,
    time_route,
    time_samples,
    time_straights,
)
from dvi.world.checker import CollisionChecker
from dvi.world.clearance import first_contact, sphere_gaps
from dvi.world.fast import sphere_world
from dvi.world.ik import ik_alternatives
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_READY
from dvi.world.obstacles import Obstacles
from dvi.world.paths import densify, held
from dvi.world.timing import blend_waypoints, move_times, trajectory_duration

#: Clearance (m) every space-time planner keeps from the obstacles that do not move, by default.
STATIC_MARGIN = 0.015


@dataclass(frozen=True)
class SpaceTimePlannerOptions:
    """Options of `SpaceTimeGraphPlanner` (m, s).

    timing: how timed motions are checked. static_margin: clearance (exact meshes) from obstacles that do
    not move. route_sweeps: the graph is asked for a route around the moving obstacles swept over each of
    these horizons (0 = as they are now), after the straight segment; each route is then timed with waits.
    exact_fallback: when every route above failed and no ball is to be met, one more graph route with exact
    mesh checks (the sphere model is conservative in narrow passages) around the obstacles as they are,
    within `exact_budget_s` (None: the graph planner's own budget, `LatentGraphOptions.time_budget_s`, none by
    default). Off by default: the control loop asks again as the obstacles move on, so in the loop a last
    resort only lengthens calls that find nothing (docs/evaluation.md); `benchmarks/ceiling.py` turns it on.
    time_budget_s: no further route (other IK solution, detour, graph route) is begun once a call has taken
    this long (s); the best so far is returned.
    via_nodes: graph nodes near the straight segment tried as single via points of a two-segment detour.
    route_budget_s: wall time each route search may take (its checks use the conservative sphere model).
    enough_s: a route that arrives within this much of the straight segment's rest-to-rest time is taken at
    once (no quicker one can exist by much).
    goal_alternatives / alternative_spread: when the straight segment to the goal configuration is blocked
    or slow, the straight segments to up to this many other IK solutions of the goal point (seeded around
    the start, normal with these spreads in rad per joint in turn: near solutions for quick moves, far ones
    that go round a blocking obstacle) are timed too, before any detour.
    """

    timing: SpaceTimeOptions = SpaceTimeOptions()
    static_margin: float = STATIC_MARGIN
    route_sweeps: tuple[float, ...] = (1.0, 0.0)
    enough_s: float = 0.05
    ik_iterations: int = 100
    route_budget_s: float = 0.02
    via_nodes: int = 8
    time_budget_s: float = 0.014
    exact_fallback: bool = False
    exact_budget_s: float | None = 0.05
    goal_alternatives: int = 32
    alternative_spread: float | tuple[float, ...] = (0.5, 1.0)


class SpaceTimeBase:
    """What every space-time planner shares: the obstacles that do not move are checked on the meshes
    (`static_margin`), the moving ones in time (`time_route`); `straight()` is the loop's candidate screen."""

    spacetime = True

    def __init__(
        self,
        timing: SpaceTimeOptions,
        static_margin: float,
        world,
        goal_alternatives: int = 0,
        alternative_spread: float | tuple[float, ...] = SpaceTimePlannerOptions.alternative_spread,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.clock = clock
        self._timing = timing
        self._static_margin = float(static_margin)
        self.world = world
        self._checker = CollisionChecker
        self.goal_alternatives = int(goal_alternatives)
        self.alternative_spread = alternative_spread
        self._alternatives_from: bytes = b""  # q_start of the solutions kept in _alternatives
        self._alternatives: dict[bytes, np.ndarray] = {}
        self._straight_scope: bytes = b""  # q_start and obstacles of the answers kept in _straight and _moving
        self._straight: dict[tuple, TimedRoute | None] = {}  # (goal, hold) -> checked answer
        self._moving: dict[tuple, tuple] = {}  # (goal, hold) -> (timing among the moving obstacles or None, its `by`)

    def alternatives(self, q_start: np.ndarray, points: np.ndarray) -> list[np.ndarray]:
        """Per point of `points` (P, 3) m, other IK solutions (K, 7) rad near q_start (`ik_alternatives`,
        `goal_alternatives` seeds); empty when the planner keeps to the goal configuration it is given.

        Kept for the last q_start: the loop's selection and the planner call it makes in the same planning
        call ask for the same points."""
        start = np.asarray(q_start, float).reshape(7)
        points = np.asarray(points, float).reshape(-1, 3)
        if start.tobytes() != self._alternatives_from:
            self._alternatives_from, self._alternatives = start.tobytes(), {}
        new = [p for p in points if p.tobytes() not in self._alternatives]
        if new:
            solved = ik_alternatives(start, np.array(new), self.goal_alternatives, self.alternative_spread)
            self._alternatives.update((p.tobytes(), qs) for p, qs in zip(new, solved))
        return [self._alternatives[p.tobytes()] for p in points]

    def soonest_straight(
        self,
        q_start: np.ndarray,
        configs: np.ndarray,
        obstacles: Obstacles,
        hold_s: float,
        before: float = np.inf,
        checker=None,
        deadline: float = np.inf,
    ) -> TimedRoute | None:
        """The straight segment (timed with waits, as `straight`) to whichever of `configs` (K, 7) rad it
        reaches soonest, arriving before `before` s; None when every one is blocked or later. Those whose
        rest-to-rest time is shorter than `before` are timed among the moving obstacles at once
        (`time_straights`); the checks on the meshes then go in the order of arrival and end at the first that
        passes, or at the `self.clock` value `deadline`."""
        configs = np.atleast_2d(np.asarray(configs, float))
        configs = configs[move_times(q_start, configs) < before]  # even at once, these arrive too late
        timed = self._moving_timings(q_start, configs, obstacles, hold_s, before)
        arrivals = np.array([t.arrival if t is not None else np.inf for t in timed])
        if checker is None and (arrivals < before).any():
            checker, _ = self._static_checker(obstacles)  # once for all the mesh checks below
        for j in np.argsort(arrivals, kind="stable"):
            if not arrivals[j] < before or self.clock() > deadline:
                break
            found = self.straight(q_start, configs[j], obstacles, hold_s, checker)
            if found is not None:
                return found
        return None

    def _static_checker(self, obstacles: Obstacles):
        still = obstacles.still
        standing = obstacles.subset(still)
        return self._checker(standing.centres, standing.radii, margin=self._static_margin, world=self.world), ~still

    def timed(
        self, q_start: np.ndarray, route: np.ndarray, obstacles: Obstacles, hold_s: float, deadline: float = np.inf
    ):
        """The sooner of `time_route` (rest at every waypoint, waits anywhere) and, for routes with corners,
        the corner-blended jerk-limited trajectory with a wait at the start (`time_samples`; not begun after
        the `self.clock` value `deadline`), for a route already checked against the static
        obstacles; among the moving ones. None if neither keeps clear."""
        standing, mov = obstacles.split()
        inside = self._starts_inside(route[0], mov)

        def clear(timed) -> bool:
            return not inside or self._mesh_clear(timed, mov, hold_s)

        best = time_route(route, mov, self._timing, hold_s)
        if best is not None and not clear(best):
            best = None
        if len(route) >= 3 and self.clock() <= deadline:
            blended = blend_waypoints(route)
            if blended is not None:
                checker = self._checker(
                    standing.centres, standing.radii, margin=self._static_margin, world=self.world, exact=False
                )
                if checker.configs_free(blended[0]).all():
                    smooth = time_samples(blended[0], blended[1], mov, self._timing, hold_s)
                    if smooth is not None and (best is None or smooth.arrival < best.arrival) and clear(smooth):
                        best = smooth
        return best

    def _starts_inside(self, q_start: np.ndarray, moving: Obstacles) -> bool:
        """Whether the conservative spheres put q_start inside the margin of a moving obstacle. Such a start may
        leave (`start_caps`), but the spheres' slack there is no promise elsewhere: a timing from it is refused
        unless the meshes clear it too (`_mesh_clear`)."""
        return bool(len(moving)) and bool((start_caps(q_start, moving, self._timing) < self._timing.margin).any())

    def _mesh_clear(self, timed, moving: Obstacles, hold_s: float) -> bool:
        """Whether a timed motion (`TimedRoute` or `TimedSamples`) keeps the margin of look-ahead 0 from the
        moving obstacles on the meshes: every sample, and every `rest_dt` of its waits and of its hold to hold_s."""
        o = self._timing
        q, t = timed.trajectory(options=o)
        t, q = held(t, q, hold_s)
        t, q = densify(q, o.resolution, t, o.rest_dt)
        return first_contact(q, moving.centres_at(t), moving.radii + o.margin, self.world) is None

    def _scope(self, q_start: np.ndarray, obstacles: Obstacles) -> None:
        """Forget the kept straight-segment answers unless they are for this q_start and these obstacles."""
        scope = b"".join(
            np.asarray(a, float).tobytes() for a in (q_start, obstacles.centres, obstacles.radii, obstacles.velocities)
        )
        if scope != self._straight_scope:
            self._straight_scope, self._straight, self._moving = scope, {}, {}

    def _moving_timings(
        self,
        q_start: np.ndarray,
        configs: np.ndarray,
        obstacles: Obstacles,
        hold_s: float | np.ndarray,
        by: float = np.inf,
    ) -> list[TimedRoute | None]:
        """`time_straights` of the straight segments q_start -> configs (K, 7) among the moving obstacles only
        (goals held to hold_s, one or (K,) s), arriving by `by` s; kept like the answers of `straight`, and
        those not kept yet are timed in one batch. A timing found is the soonest whatever `by` was; a None
        kept for an earlier `by` is timed again for a later one."""
        q_start = np.asarray(q_start, float).reshape(7)
        configs = np.asarray(configs, float).reshape(-1, 7)
        holds = np.broadcast_to(np.asarray(hold_s, float).reshape(-1), (len(configs),))
        self._scope(q_start, obstacles)
        keys = [(q.tobytes(), float(h)) for q, h in zip(configs, holds)]

        def known(key) -> bool:
            kept = self._moving.get(key)
            return kept is not None and (kept[0] is not None or kept[1] >= by)

        new = [k for k, key in enumerate(keys) if not known(key)]
        if new:
            answers = time_straights(q_start, configs[new], obstacles.split()[1], self._timing, holds[new], by)
            self._moving.update((keys[k], (a, by)) for k, a in zip(new, answers))
        out = [self._moving[key][0] for key in keys]
        return [a if a is not None and a.arrival <= by + 1e-9 else None for a in out]

    def time_ahead(
        self, q_start: np.ndarray, configs: np.ndarray, obstacles: Obstacles, hold_s: float | np.ndarray
    ) -> None:
        """Time the straight segments to configs (K, 7) among the moving obstacles in one batch now, for the
        `straight` calls that follow (a caller that will ask about several)."""
        self._moving_timings(q_start, configs, obstacles, hold_s)

    def straight(
        self, q_start: np.ndarray, q_goal: np.ndarray, obstacles: Obstacles, hold_s: float = 0.0, checker=None
    ) -> TimedRoute | None:
        """The straight segment q_start -> q_goal, timed with a wait where needed; None when blocked.
        `checker`: the static obstacles' checker when the caller has built it already.

        Answers are kept for the last (q_start, obstacles): the loop's selection and the planner call it
        makes time the same segments (the other IK solutions of the same point, for the same hold)."""
        q_start, q_goal = np.asarray(q_start, float).reshape(7), np.asarray(q_goal, float).reshape(7)
        self._scope(q_start, obstacles)
        key = (q_goal.tobytes(), float(hold_s))
        if key not in self._straight:
            timed = self._moving_timings(q_start, q_goal[None], obstacles, hold_s)[0]
            self._straight[key] = None if timed is None else self._checked(timed, obstacles, hold_s, checker)
        return self._straight[key]

    def _checked(self, timed: TimedRoute, obstacles: Obstacles, hold_s: float, checker) -> TimedRoute | None:
        """A straight segment timed among the moving obstacles, or None when the meshes refuse it: from a start
        inside the margin (`_starts_inside`), or against the obstacles that do not move (a check that asks
        pybullet, so it comes after the compiled timing)."""
        q_start, q_goal = timed.waypoints
        moving = obstacles.split()[1]
        if self._starts_inside(q_start, moving) and not self._mesh_clear(timed, moving, hold_s):
            return None
        if checker is None:
            checker, _ = self._static_checker(obstacles)
        return timed if checker.segment_free(q_start, q_goal, 0.01) else None

    def occupied(self, q_goal: np.ndarray, obstacles: Obstacles, earliest: float, hold_s: float) -> bool:
        """The goal configuration is never clear (at rest) of the moving obstacles from the earliest arrival
        to the horizon."""
        o = self._timing
        times = np.arange(earliest, max(o.horizon, hold_s) + 1e-9, o.rest_dt)
        clear = departures_clear(sphere_world(q_goal[None]), np.zeros(1), times, obstacles.split()[1], o)
        return bool(len(times)) and not clear.any()

    def result(self, timed, route: str, t_all: float, timings: dict) -> PlanResult:
        q, t = timed.trajectory(options=self._timing)
        return PlanResult(True, q, t, (self.clock() - t_all) * 1e3, 0, str(route), timings)


@dataclass
class _Search:
    """The state of one `SpaceTimeGraphPlanner.plan` call: its set-up, the obstacles, the `deadline` (a clock
    value), the static obstacles' checker, the goal configuration (None: IK missed), the straight motion's
    rest-to-rest time `floor` (s), the best timed route so far with its `Route`, and why routes failed."""

    call: PlanCall
    obstacles: Obstacles
    deadline: float
    checker: CollisionChecker
    q_goal: np.ndarray | None
    floor: float = float("inf")
    best: tuple[TimedRoute, str] | None = None
    reasons: list[str] = field(default_factory=list)

    def keep(self, timed: TimedRoute | None, route: str = Route.SPACETIME_SEARCH) -> None:
        """Keep `timed` when it arrives sooner than the best so far."""
        if timed is not None and (self.best is None or timed.arrival < self.best[0].arrival - 1e-9):
            self.best = (timed, route)


class SpaceTimeGraphPlanner(SpaceTimeBase):
    """`Planner` among moving obstacles on a latent graph: the soonest timed motion within the limits.

    Candidate routes: the straight segment to the goal configuration, then graph routes
    (`LatentGraphPlanner.route`) around the moving obstacles swept over `route_sweeps` horizons. Each
    route is checked exactly against the obstacles that do not move and timed with waits among the
    moving ones (`time_route`: where each obstacle will be when the arm is there); the route arriving
    soonest wins. `Obstacles` must carry velocities (positions at the plan's start time).

    `clock` (s) times every call and its budgets, the route searches' included (they get the same clock);
    a `deadline` is a value of it.
    """

    def __init__(
        self,
        graph_planner,
        options: SpaceTimePlannerOptions = SpaceTimePlannerOptions(),
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        super().__init__(
            options.timing,
            options.static_margin,
            graph_planner.world,
            options.goal_alternatives,
            options.alternative_spread,
            clock,
        )
        self.graph = graph_planner
        self.name = graph_planner.name
        self.options = options
        # Route searches see the obstacles sampled along their sweep, already inflated and trimmed around
        # the start (`route_obstacles`), and check on the sphere model within a budget.
        self.router = copy.copy(graph_planner)
        self.router.clock = clock  # one clock for the whole call, the route searches' budgets included
        self.router.options = dataclasses.replace(
            graph_planner.options, sweep_s=0.0, margin=0.0, exact_checks=False, time_budget_s=options.route_budget_s
        )
        # The last resort gets its own budget: a call that finds nothing should end, so the loop asks again
        # once the obstacles have moved (its value: docs/evaluation.md).
        self.exact_router = copy.copy(graph_planner)
        self.exact_router.clock = clock
        self.exact_router.options = dataclasses.replace(graph_planner.options, sweep_s=0.0, margin=0.0)
        if options.exact_budget_s is not None:
            self.exact_router.options = dataclasses.replace(
                self.exact_router.options, time_budget_s=options.exact_budget_s
            )
        self._warm_up()

    def _warm_up(self) -> None:
        """Compile and load every kernel a query uses now, not during the first timed planning call."""
        q_goal = Q_READY + np.array([0.3, 0.2, 0.0, 0.2, 0.0, 0.0, 0.0])
        obstacles = Obstacles(np.array([[0.4, 0.0, 0.9]]), np.array([0.05]), np.array([[0.0, 0.1, 0.0]]))
        self.plan(Q_READY, Goal(catch_point(q_goal[None])[0], 0.01, q_goal), obstacles)

    def route_obstacles(self, q_start: np.ndarray, obstacles: Obstacles, sweep: float) -> Obstacles:
        """Spheres for a route search: the obstacles that do not move, and each moving one sampled every half
        radius along its motion over `sweep` s; all inflated by `static_margin`, less where that would swallow
        the start configuration (a sample that reaches the start is left out; one there now is kept at its
        radius, and the route search then says the start is blocked)."""
        c, v, r = obstacles.centres, obstacles.velocities, obstacles.radii
        m = self.options.static_margin
        world = sphere_world(np.asarray(q_start, float).reshape(1, 7))[0]
        centres, radii = [], []
        for k, taus in enumerate(obstacles.sweep_times(sweep, np.maximum(0.5 * r, 1e-3))):
            for j, tau in enumerate(taus):
                centre = c[k] + tau * v[k]
                gap = float(sphere_gaps(world, centre[None], r[k : k + 1])[0])
                grown = min(r[k] + m, r[k] + gap - 0.005)
                if grown < r[k]:
                    if j > 0:
                        continue
                    # Clear on the meshes (the caller checked) but inside the conservative spheres: shrink
                    # the obstacle so the sphere-model search can leave; the loop's mesh checks still apply.
                    grown = max(grown, 0.5 * r[k])
                centres.append(centre)
                radii.append(grown)
        return Obstacles(np.array(centres).reshape(-1, 3), np.array(radii))

    def plan(self, q_start: np.ndarray, goal: Goal, obstacles: Obstacles, deadline: float = np.inf) -> PlanResult:
        """`Planner.plan`; `deadline` (a `self.clock` value) ends the call sooner than `time_budget_s`
        would (a caller with a budget of its own, such as the loop's interception choice).

        The route families in turn (`_straight_route`, `_other_ik`, `_detours`, `_graph_routes`), each kept
        when it arrives sooner than the best so far, until one arrives soon enough (`_good_enough`)."""
        call = PlanCall.begin(self.clock, q_start, goal, ("goal", "straight", "routes", "timing"))
        o = self.options
        deadline = min(call.t0 + o.time_budget_s, deadline)
        checker, _ = self._static_checker(obstacles)
        if not checker.config_free(call.q_start):
            return call.fail("the start configuration is outside the joint limits or touches a static obstacle")
        if call.at_goal():
            return call.already()
        t0 = self.clock()
        seed = call.q_start if goal.q is None else np.asarray(goal.q, float).reshape(7)
        q_goal = call.goal_ik(seed, o.ik_iterations)
        call.timings["goal"] = call.ms(t0)
        search = _Search(call, obstacles, deadline, checker, q_goal)
        for family in (self._straight_route, self._other_ik, self._detours, self._graph_routes):
            family(search)
            if self._good_enough(search):
                break
        if search.best is not None:
            return self.result(*search.best, call.t0, call.timings)
        if q_goal is not None and self.occupied(q_goal, obstacles, search.floor, goal.hold_s):
            return call.fail("the goal configuration is occupied by a moving obstacle whenever the arm could be there")
        why = "IK missed the goal; " if q_goal is None else "the straight segment is blocked at every wait; "
        reasons = search.reasons
        return call.fail(why + "; ".join(dict.fromkeys(reasons)) if reasons else why.rstrip("; "))

    def _good_enough(self, search: _Search) -> bool:
        """The best so far is soon enough: near the straight motion's own time, or (with a ball to meet)
        before it arrives."""
        if search.best is None:
            return False
        return search.best[0].arrival <= max(search.floor + self.options.enough_s, search.call.goal.hold_s - 0.05)

    def _straight_route(self, search: _Search) -> None:
        """The straight segment to the goal configuration, with a wait where one helps."""
        if search.q_goal is None:
            return
        call = search.call
        t0 = self.clock()
        search.floor = trajectory_duration(np.vstack([call.q_start, search.q_goal]))
        timed = self.straight(call.q_start, search.q_goal, search.obstacles, call.goal.hold_s, search.checker)
        call.timings["straight"] = call.ms(t0)
        if timed is not None:
            search.best = (timed, Route.DIRECT if timed.waited == 0 else Route.WAIT_DIRECT)

    def _other_ik(self, search: _Search) -> None:
        """The catch point is a position: another IK solution's straight segment may pass the obstacle."""
        if search.q_goal is None or self.goal_alternatives <= 0:
            return
        call = search.call
        t0 = self.clock()
        others = self.alternatives(call.q_start, call.point[None])[0]
        before = search.best[0].arrival if search.best is not None else np.inf
        timed = self.soonest_straight(
            call.q_start, others, search.obstacles, call.goal.hold_s, before, search.checker, deadline=search.deadline
        )
        search.keep(timed, Route.OTHER_IK)
        call.timings["alternatives"] = call.ms(t0)

    def _detours(self, search: _Search) -> None:
        """Two straight segments through one graph node (`_via_routes`), while the budget lasts."""
        call = search.call
        if search.q_goal is None or self.options.via_nodes <= 0 or not self.clock() < search.deadline:
            return
        t0 = self.clock()
        for timed in self._via_routes(call.q_start, search.q_goal, search.obstacles, call.goal.hold_s, search.deadline):
            search.keep(timed, Route.SPACETIME_DETOUR)
            if self._good_enough(search):
                break
        call.timings["via"] = call.ms(t0)

    def _graph_routes(self, search: _Search) -> None:
        """Graph routes around the obstacles swept over each horizon; then, with no ball to meet, one with exact
        checks (the sphere model is conservative in narrow passages), only when nothing else was found."""
        o, call = self.options, search.call
        routers = [(self.router, sweep) for sweep in o.route_sweeps]
        if o.exact_fallback and call.goal.hold_s <= 0:
            routers.append((self.exact_router, 0.0))
        sub_goal = Goal(call.point, call.goal.tolerance, search.q_goal, call.goal.hold_s)
        for router, sweep in routers:
            if self._good_enough(search):
                break
            last_resort = router is self.exact_router
            if last_resort and search.best is not None:
                break
            if not last_resort and self.clock() > search.deadline:
                search.reasons.append(f"time budget of {o.time_budget_s:g} s spent")
                continue
            t0 = self.clock()
            deadline = np.inf if last_resort else search.deadline
            search.keep(
                self._timed_route(router, call.q_start, sub_goal, search.obstacles, sweep, search.reasons, deadline)
            )
            key = "exact" if last_resort else "routes"
            call.timings[key] = call.timings.get(key, 0.0) + call.ms(t0)

    def _timed_route(
        self,
        router,
        q_start: np.ndarray,
        goal,
        obstacles: Obstacles,
        sweep: float,
        reasons: list[str],
        deadline: float = np.inf,
    ) -> TimedRoute | None:
        """A graph route (`router`, among `route_obstacles` of `sweep` s, its search ended by the
        `self.clock` value `deadline` if sooner than its own budget), re-checked on the meshes against
        the obstacles that do not move (the route search may have seen them shrunk near the start) and timed
        among the moving ones; None, with the reason appended, when there is none."""
        found = router.route(q_start, goal, self.route_obstacles(q_start, obstacles, sweep), deadline=deadline)
        what = (
            "the exactly checked route"
            if router is self.exact_router
            else f"the route around the obstacles swept {sweep:g} s"
        )
        if not found.success or len(found.q) < 2:
            reasons.append(found.reason)
            return None
        standing = obstacles.split()[0]
        if not self._checker(standing.centres, standing.radii, world=self.world).path_free(found.q, 0.01):
            reasons.append(f"{what} touches an obstacle that does not move")
            return None
        timed = self.timed(q_start, found.q, obstacles, goal.hold_s, deadline)
        if timed is None:
            reasons.append(f"{what} meets the moving obstacles when timed")
        return timed

    def _via_routes(
        self, q_start: np.ndarray, q_goal: np.ndarray, obstacles: Obstacles, hold_s: float, deadline: float = np.inf
    ):
        """Timed two-segment detours through the graph nodes nearest the straight segment's midpoint (shortest
        detour first), each checked on the sphere model against the obstacles that do not move; none is
        begun after the `self.clock` value `deadline`."""
        g = self.graph
        mid = 0.5 * (q_start + q_goal)
        k = min(4 * self.options.via_nodes, g.graph.n_nodes)
        _, idx = g.q_tree.query(mid, k)
        nodes = g.q[np.atleast_1d(idx)]
        length = np.linalg.norm(nodes - q_start, axis=1) + np.linalg.norm(q_goal - nodes, axis=1)
        standing = obstacles.split()[0]
        checker = self._checker(
            standing.centres, standing.radii, margin=self.options.static_margin, world=self.world, exact=False
        )
        tried = 0
        for j in np.argsort(length):
            if tried >= self.options.via_nodes or self.clock() > deadline:
                return
            via = nodes[j]
            if not (checker.segment_free(q_start, via, 0.02) and checker.segment_free(via, q_goal, 0.02)):
                continue
            tried += 1
            yield self.timed(q_start, np.vstack([q_start, via, q_goal]), obstacles, hold_s, deadline)
