"""Timing joint-space routes among moving spheres: when to wait, when to go.

A route (K waypoints joined by straight joint-space segments) is run rest-to-rest, segment by
segment, each with the synchronised trapezoid of `dvi.world.timing` (within the datasheet
speed and acceleration limits); before each segment the arm may wait at rest at its waypoint.
`time_route` finds the departure times that bring the arm to the last waypoint soonest while
every sample of the motion, and every wait, stays clear of where each obstacle will be at that
instant (constant velocity, as the arm sees it now) by a margin that grows with the look-ahead:
a search over (waypoint, departure time) on a `wait_step` grid, the classic path-velocity
decomposition (Kant & Zucker 1986) with waits as the velocity choice.

Clearance is the conservative sphere model (`dvi.world.spheres`: sphere gap <= mesh distance), so a
timed route that passes here is clear of the meshes too. Only robot spheres and obstacles that come
near at all (closer than the largest margin to the obstacle's swept segment) are evaluated per
departure time, which keeps a timing call at a few milliseconds.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dvi.errors import InputError
from dvi.planners.base import PlanResult, Route
from dvi.world.fast import moving_clear, sphere_world
from dvi.world.obstacles import Obstacles
from dvi.world.spheres import panda_spheres
from dvi.world.timing import straight_samples


@dataclass(frozen=True)
class SpaceTimeOptions:
    """How timed routes are checked (m, s, rad).

    margin: clearance demanded (sphere model) at look-ahead 0, growing by margin_rate per second of
    look-ahead up to margin_max (a constant-velocity prediction is less sure the further it reaches).
    cap_rate: a start already closer than the margin (`start_caps`) must leave: its allowance grows back by
    this much per second (m/s), since the sphere model's slack near the start is no promise elsewhere.
    wait_step: grid of departure times; horizon: latest time a plan may reach (s after its start);
    resolution / sample_dt: largest joint step and time step between checked samples of a motion;
    rest_dt: time step at which a wait is checked.
    """

    margin: float = 0.005
    margin_rate: float = 0.02
    margin_max: float = 0.02
    cap_rate: float = 0.1
    wait_step: float = 0.05
    horizon: float = 3.0
    resolution: float = 0.02
    sample_dt: float = 0.01
    rest_dt: float = 0.01

    def __post_init__(self) -> None:
        for name in ("wait_step", "horizon", "resolution", "sample_dt", "rest_dt"):
            if not getattr(self, name) > 0:
                raise InputError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.margin <= self.margin_max or self.margin_rate < 0:
            raise InputError("need 0 <= margin <= margin_max and margin_rate >= 0")

    def margin_at(self, t: np.ndarray) -> np.ndarray:
        """Margin (m) demanded at look-ahead t (s)."""
        return np.minimum(self.margin + self.margin_rate * np.maximum(t, 0.0), self.margin_max)


def departures_clear(
    world: np.ndarray,
    u: np.ndarray,
    taus: np.ndarray,
    obstacles: Obstacles,
    options: SpaceTimeOptions,
    cap: np.ndarray | None = None,
) -> np.ndarray:
    """For each departure time taus[j] (J,) s: does the motion whose sample i has its robot spheres at
    world[i] (n, S, 3) at time taus[j] + u[i] keep `options.margin_at` clear of every obstacle (moving at
    constant velocity from its position at time 0)? `cap` (M,) m bounds each obstacle's margin at time 0 (a
    start that is already closer than the margin), growing by `options.cap_rate` per second. Returns (J,)
    bool (compiled: `dvi.world.fast.moving_clear`)."""
    taus = np.ascontiguousarray(np.asarray(taus, float).reshape(-1))
    if not len(obstacles) or not len(taus):
        return np.ones(len(taus), bool)
    caps = np.full(len(obstacles), np.inf) if cap is None else np.asarray(cap, float).reshape(-1)
    return moving_clear(
        np.ascontiguousarray(world, dtype=np.float64),
        panda_spheres().radius,
        np.ascontiguousarray(np.asarray(u, float).reshape(-1)),
        taus,
        obstacles.centres,
        obstacles.velocities,
        obstacles.radii,
        float(options.margin),
        float(options.margin_rate),
        float(options.margin_max),
        np.ascontiguousarray(caps),
        float(options.cap_rate),
    )


def start_caps(q_start: np.ndarray, obstacles: Obstacles, options: SpaceTimeOptions) -> np.ndarray:
    """Per obstacle, the margin (m) the start configuration allows now: at most options.margin_max, and
    5 mm less than the start's sphere gap when that is smaller, negative where the conservative spheres of a
    start that is clear on the meshes already overlap (a start inside the margin may still leave, and must:
    the allowance grows back at `options.cap_rate`)."""
    c, r = obstacles.centres, obstacles.radii
    if not len(r):
        return np.zeros(0)
    world = sphere_world(np.asarray(q_start, float).reshape(1, 7))[0]
    gap = (np.linalg.norm(world[:, None] - c[None], axis=-1) - panda_spheres().radius[:, None]).min(axis=0) - r
    return np.minimum(gap - 0.005, options.margin_max)


@dataclass
class TimedRoute:
    """A route timed with waits: waypoints (K, 7), departure times (K-1,) s and arrival times (K,) s."""

    waypoints: np.ndarray
    depart: np.ndarray
    arrive: np.ndarray
    hold_until: float

    @property
    def arrival(self) -> float:
        return float(self.arrive[-1])

    @property
    def waited(self) -> float:
        """Total time (s) spent waiting before departures."""
        return float(np.sum(self.depart - self.arrive[:-1])) if len(self.depart) else 0.0

    def trajectory(
        self, hold_step: float = 0.05, options: SpaceTimeOptions = SpaceTimeOptions(), final_hold: bool = False
    ):
        """Samples (q (T, 7) rad, t (T,) s) of the timed motion to its arrival (and, with `final_hold`, on
        to hold_until); waits are runs of equal samples."""
        qs, ts = [self.waypoints[:1]], [np.zeros(1)]
        for k in range(len(self.depart)):
            _append_hold(qs, ts, self.waypoints[k], self.arrive[k], self.depart[k], hold_step)
            u, q = straight_samples(self.waypoints[k], self.waypoints[k + 1], options.resolution, options.sample_dt)
            qs.append(q[1:])
            ts.append(self.depart[k] + u[1:])
        if final_hold:
            _append_hold(qs, ts, self.waypoints[-1], self.arrive[-1], self.hold_until, hold_step)
        return np.vstack(qs), np.concatenate(ts)


def _append_hold(qs: list, ts: list, q: np.ndarray, t0: float, t1: float, step: float) -> None:
    if t1 <= t0 + 1e-9:
        return
    n = max(1, int(np.ceil((t1 - t0) / step - 1e-9)))
    ts.append(t0 + (t1 - t0) * np.arange(1, n + 1) / n)
    qs.append(np.repeat(q[None], n, axis=0))


def time_route(
    route: np.ndarray,
    obstacles: Obstacles,
    options: SpaceTimeOptions = SpaceTimeOptions(),
    hold_until: float = 0.0,
    deadline: float | None = None,
) -> TimedRoute | None:
    """The soonest timing of `route` (K, 7) among the moving `obstacles` (positions at time 0 = the plan's
    start), or None when no departure schedule on the grid keeps clear.

    The arm starts at rest at route[0] at time 0, may wait at any waypoint, runs each segment rest-to-rest,
    and must then stay clear at the last waypoint until `hold_until` (s). `deadline` (s, default the
    horizon) bounds the arrival. The route's own geometry (limits, self-collision, static obstacles) is
    the caller's to have checked.
    """
    o = options
    route = np.atleast_2d(np.asarray(route, float))
    horizon = o.horizon if deadline is None else min(o.horizon, deadline)
    cap = start_caps(route[0], obstacles, o)
    grid = np.arange(0.0, horizon + 1e-9, o.wait_step)
    fine = np.arange(0.0, max(horizon, hold_until) + o.rest_dt, o.rest_dt)
    k_last = len(route) - 1
    arrivals = np.zeros(1)  # arrival times at the current waypoint, sorted
    parents: list[dict[float, tuple[float, float]]] = []  # per segment: arrival at k+1 -> (departure, arrival at k)
    for k in range(k_last + 1):
        world_k = sphere_world(route[k][None])
        rest_ok = departures_clear(world_k, np.zeros(1), fine, obstacles, o, cap if k == 0 else None)
        blocked = np.flatnonzero(~rest_ok)
        # First blocked rest instant at or after each arrival: a wait there must end before it.
        nxt = np.searchsorted(blocked, np.floor(arrivals / o.rest_dt + 1e-9).astype(int))
        until = np.full(len(arrivals), np.inf)
        has = nxt < len(blocked)
        until[has] = fine[blocked[nxt[has]]]
        if k == k_last:
            ok = until > np.maximum(hold_until, arrivals) + 1e-9
            if not ok.any():
                return None
            a = float(arrivals[np.argmax(ok)])
            return _backtrack(route, parents, a, max(hold_until, a))
        u, q = straight_samples(route[k], route[k + 1], o.resolution, o.sample_dt)
        duration = float(u[-1])
        # Departures: at each arrival (no wait), or at grid times reached by a wait that stays clear.
        now = arrivals[until > arrivals + 1e-9]
        reach = (arrivals[None] < grid[:, None] - 1e-9) & (until[None] > grid[:, None] + 1e-9)  # (grid, arrivals)
        waits = reach.any(axis=1)
        dep = np.concatenate([now, grid[waits]])
        par = np.concatenate([now, arrivals[np.argmax(reach[waits], axis=1)]])  # the earliest arrival that waits
        fits = dep + duration <= horizon + 1e-9
        dep, par = dep[fits], par[fits]
        if not len(dep):
            return None
        free = departures_clear(sphere_world(q), u, dep, obstacles, o, cap if k == 0 else None)
        if not free.any():
            return None
        dep, par = dep[free], par[free]
        parents.append({round(float(d + duration), 9): (float(d), float(p)) for d, p in zip(dep[::-1], par[::-1])})
        arrivals = np.unique(np.round(dep + duration, 9))
    return None  # pragma: no cover (the loop returns at the last waypoint)


def time_straights(
    q_start: np.ndarray,
    goals: np.ndarray,
    obstacles: Obstacles,
    options: SpaceTimeOptions = SpaceTimeOptions(),
    hold_until: float | np.ndarray = 0.0,
    by: float = np.inf,
) -> list[TimedRoute | None]:
    """`time_route` of each straight route [q_start, goals[k]] (goals (K, 7) rad), the same answers in one
    compiled pass (`dvi.world.fast.straight_departures`): the start's caps and its rest check are shared, and
    each goal's rest is checked only at the instants an arrival asks about. hold_until: s, one or (K,).
    by: s, no departure that arrives later is tried (None then means none by `by`; the horizon bounds it)."""
    from dvi.world.fast import robot_tables, straight_departures
    from dvi.world.timing import move_profiles

    o = options
    q0 = np.asarray(q_start, float).reshape(7)
    goals = np.ascontiguousarray(np.asarray(goals, float).reshape(-1, 7))
    holds = np.ascontiguousarray(np.broadcast_to(np.asarray(hold_until, float).reshape(-1), (len(goals),)))
    if not len(goals):
        return []
    cap = start_caps(q0, obstacles, o)
    fine = np.arange(0.0, max(o.horizon, float(holds.max())) + o.rest_dt, o.rest_dt)
    rest = departures_clear(sphere_world(q0[None]), np.zeros(1), fine, obstacles, o, cap)
    until = fine[np.argmin(rest)] if not rest.all() else np.inf
    if until <= 1e-9:
        return [None] * len(goals)
    # Departures: at once, or after a wait at the start that stays clear (as `time_route`).
    grid = np.arange(0.0, o.horizon + 1e-9, o.wait_step)
    deps = np.concatenate([[0.0], grid[(grid > 1e-9) & (grid < until - 1e-9)]])
    vs, acc, duration = move_profiles(q0, goals)
    depart, arrive = straight_departures(
        q0,
        goals,
        vs,
        acc,
        duration,
        float(o.resolution),
        float(o.sample_dt),
        deps,
        fine,
        float(o.rest_dt),
        holds,
        float(min(o.horizon, by)),
        obstacles.centres,
        obstacles.velocities,
        obstacles.radii,
        float(o.margin),
        float(o.margin_rate),
        float(o.margin_max),
        np.ascontiguousarray(cap, dtype=float),
        float(o.cap_rate),
        robot_tables(),
    )
    out: list[TimedRoute | None] = []
    for k, (d, a) in enumerate(zip(depart, arrive)):
        arrival = round(float(a), 9)  # as `time_route` keys its arrivals
        out.append(
            None
            if d < 0
            else TimedRoute(
                np.vstack([q0, goals[k]]), np.array([float(d)]), np.array([0.0, arrival]), max(float(holds[k]), arrival)
            )
        )
    return out


@dataclass
class TimedSamples:
    """A sampled motion (q (T, 7), t (T,) s from its departure) that departs after a wait of `depart` s."""

    q: np.ndarray
    t: np.ndarray
    depart: float

    @property
    def arrival(self) -> float:
        return self.depart + float(self.t[-1])

    @property
    def waited(self) -> float:
        return self.depart

    def trajectory(self, hold_step: float = 0.05, options: SpaceTimeOptions | None = None):
        if self.depart <= 0:
            return self.q, self.t
        n = max(1, int(np.ceil(self.depart / hold_step)))
        hold_t = self.depart * np.arange(0, n) / n
        return np.vstack([np.repeat(self.q[:1], n, axis=0), self.q]), np.concatenate([hold_t, self.depart + self.t])


def time_samples(
    q: np.ndarray,
    t: np.ndarray,
    obstacles: Obstacles,
    options: SpaceTimeOptions = SpaceTimeOptions(),
    hold_until: float = 0.0,
) -> TimedSamples | None:
    """The earliest departure (a wait at q[0] on the `wait_step` grid) of a fixed sampled motion q (T, 7) at
    t (T,) s that keeps clear of the moving obstacles, the goal held until `hold_until`; None if none."""
    o = options
    cap = start_caps(q[0], obstacles, o)
    fine = np.arange(0.0, max(o.horizon, hold_until) + o.rest_dt, o.rest_dt)
    rest = departures_clear(sphere_world(q[:1]), np.zeros(1), fine, obstacles, o, cap)
    first_block = fine[np.argmin(rest)] if not rest.all() else np.inf
    grid = np.arange(0.0, min(o.horizon - t[-1], first_block) + 1e-9, o.wait_step)
    if not len(grid):
        return None
    free = departures_clear(sphere_world(q), t, grid, obstacles, o, cap)
    goal = departures_clear(sphere_world(q[-1:]), np.zeros(1), fine, obstacles, o)
    for d in grid[free]:
        k0 = int(np.floor((d + t[-1]) / o.rest_dt))
        k1 = int(np.ceil(max(hold_until, d + t[-1]) / o.rest_dt)) + 1
        if goal[k0:k1].all():
            return TimedSamples(q, t, float(d))
    return None


def _backtrack(route: np.ndarray, parents: list, arrival: float, hold_until: float) -> TimedRoute:
    k_last = len(route) - 1
    arrive = np.zeros(k_last + 1)
    depart = np.zeros(k_last)
    arrive[k_last] = arrival
    for k in range(k_last - 1, -1, -1):
        depart[k], arrive[k] = parents[k][round(arrive[k + 1], 9)]
    return TimedRoute(route.copy(), depart, arrive, float(hold_until))


def motion_clear(
    ts: np.ndarray, qs: np.ndarray, obstacles: Obstacles, options: SpaceTimeOptions, cap: np.ndarray | None = None
) -> bool:
    """Whether configurations qs (N, 7) at times ts (N,) s (from the obstacles' time 0) keep the margin."""
    world = sphere_world(np.asarray(qs, float).reshape(-1, 7))
    return bool(departures_clear(world, np.asarray(ts, float).reshape(-1), np.zeros(1), obstacles, options, cap)[0])


# --------------------------------------------------------------------------- the planner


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
    static_margin: float = 0.015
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
        from dvi.world.checker import CollisionChecker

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
        from dvi.world.ik import ik_alternatives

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
        from dvi.world.timing import move_times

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
        from dvi.world.timing import blend_waypoints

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
        from dvi.world.clearance import first_contact
        from dvi.world.paths import densify, held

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
        import copy
        import dataclasses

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
        # once the obstacles have moved (how it was chosen: docs/evaluation.md).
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
        from dvi.world.limits import Q_READY

        q_goal = Q_READY + np.array([0.3, 0.2, 0.0, 0.2, 0.0, 0.0, 0.0])
        obstacles = Obstacles(np.array([[0.4, 0.0, 0.9]]), np.array([0.05]), np.array([[0.0, 0.1, 0.0]]))
        from dvi.planners.base import Goal
        from dvi.world.kinematics import catch_point

        self.plan(Q_READY, Goal(catch_point(q_goal[None])[0], 0.01, q_goal), obstacles)

    def route_obstacles(self, q_start: np.ndarray, obstacles: Obstacles, sweep: float) -> Obstacles:
        """Spheres for a route search: the obstacles that do not move, and each moving one sampled every half
        radius along its motion over `sweep` s; all inflated by `static_margin`, less where that would swallow
        the start configuration (a sample that reaches the start is left out; one there now is kept at its
        radius, and the route search then says the start is blocked)."""
        c, v, r = obstacles.centres, obstacles.velocities, obstacles.radii
        m = self.options.static_margin
        world = sphere_world(np.asarray(q_start, float).reshape(1, 7))[0]
        radius = panda_spheres().radius
        centres, radii = [], []
        for k in range(len(r)):
            speed = float(np.linalg.norm(v[k]))
            n = 1 + (int(np.ceil(speed * sweep / max(0.5 * r[k], 1e-3))) if sweep > 0 and speed > 0 else 0)
            for j, tau in enumerate(np.linspace(0.0, sweep, n) if n > 1 else [0.0]):
                centre = c[k] + tau * v[k]
                gap = float((np.linalg.norm(world - centre, axis=1) - radius).min()) - r[k]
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

    def plan(self, q_start: np.ndarray, goal, obstacles: Obstacles, deadline: float = np.inf) -> PlanResult:
        """`Planner.plan`; `deadline` (a `self.clock` value) ends the call sooner than `time_budget_s`
        would (a caller with a budget of its own, such as the loop's interception choice)."""
        from dvi.world.ik import solve_ik
        from dvi.world.kinematics import catch_point
        from dvi.world.timing import trajectory_duration

        t_all = self.clock()
        o = self.options
        q_start = np.asarray(q_start, float).reshape(7)
        point = np.asarray(goal.point, float).reshape(3)
        timings = {"goal": 0.0, "straight": 0.0, "routes": 0.0, "timing": 0.0}

        def ms(t0: float) -> float:
            return (self.clock() - t0) * 1e3

        def fail(reason: str) -> PlanResult:
            return PlanResult.failure(q_start, ms(t_all), reason, timings=timings)

        deadline = min(t_all + o.time_budget_s, deadline)
        checker, _ = self._static_checker(obstacles)
        if not checker.config_free(q_start):
            return fail("the start configuration is outside the joint limits or touches a static obstacle")
        if np.linalg.norm(catch_point(q_start[None])[0] - point) <= goal.tolerance:
            return PlanResult(True, q_start[None].copy(), np.zeros(1), ms(t_all), 0, Route.ALREADY, timings)
        t0 = self.clock()
        seed = q_start if goal.q is None else np.asarray(goal.q, float).reshape(7)
        q_ik, err = solve_ik(
            seed[None], point[None], iterations=o.ik_iterations, tolerance=min(1e-4, goal.tolerance / 10)
        )
        q_goal = q_ik[0] if err[0] <= 0.5 * goal.tolerance else None
        timings["goal"] = ms(t0)
        best: tuple[TimedRoute, str] | None = None
        floor = float("inf")
        if q_goal is not None:
            t0 = self.clock()
            floor = trajectory_duration(np.vstack([q_start, q_goal]))
            timed = self.straight(q_start, q_goal, obstacles, goal.hold_s, checker)
            timings["straight"] = ms(t0)
            if timed is not None:
                best = (timed, Route.DIRECT if timed.waited == 0 else Route.WAIT_DIRECT)

        def good_enough(timed: TimedRoute) -> bool:
            # Soon enough: near the straight motion's own time, or (with a ball to meet) before it arrives.
            return timed.arrival <= max(floor + o.enough_s, goal.hold_s - 0.05)

        def keep(timed, route: str = Route.SPACETIME_SEARCH) -> None:
            nonlocal best
            if timed is not None and (best is None or timed.arrival < best[0].arrival - 1e-9):
                best = (timed, route)

        if best is not None and good_enough(best[0]):
            return self.result(*best, t_all, timings)
        if q_goal is not None and self.goal_alternatives > 0:
            # The catch point is a position: another IK solution's straight segment may pass the obstacle.
            t0 = self.clock()
            others = self.alternatives(q_start, point[None])[0]
            keep(
                self.soonest_straight(
                    q_start,
                    others,
                    obstacles,
                    goal.hold_s,
                    best[0].arrival if best is not None else np.inf,
                    checker,
                    deadline=deadline,
                ),
                Route.OTHER_IK,
            )
            timings["alternatives"] = ms(t0)
            if best is not None and good_enough(best[0]):
                return self.result(*best, t_all, timings)
        reasons: list[str] = []
        if q_goal is not None and o.via_nodes > 0 and self.clock() < deadline:
            t0 = self.clock()
            for timed in self._via_routes(q_start, q_goal, obstacles, goal.hold_s, deadline):
                keep(timed, Route.SPACETIME_DETOUR)
                if best is not None and good_enough(best[0]):
                    break
            timings["via"] = ms(t0)
        # Graph routes around the obstacles swept over each horizon; then, with no ball to meet, one with exact
        # checks (the sphere model is conservative in narrow passages).
        routers = [(self.router, sweep) for sweep in o.route_sweeps]
        if o.exact_fallback and goal.hold_s <= 0:
            routers.append((self.exact_router, 0.0))
        sub_goal = type(goal)(point, goal.tolerance, q_goal, goal.hold_s)
        for router, sweep in routers:
            if best is not None and good_enough(best[0]):
                break
            last_resort = router is self.exact_router
            if last_resort and best is not None:
                break
            if not last_resort and self.clock() > deadline:
                reasons.append(f"time budget of {o.time_budget_s:g} s spent")
                continue
            t0 = self.clock()
            keep(
                self._timed_route(
                    router, q_start, sub_goal, obstacles, sweep, reasons, np.inf if last_resort else deadline
                )
            )
            key = "exact" if last_resort else "routes"
            timings[key] = timings.get(key, 0.0) + ms(t0)
        if best is None and q_goal is not None and self.occupied(q_goal, obstacles, floor, goal.hold_s):
            return fail("the goal configuration is occupied by a moving obstacle whenever the arm could be there")
        if best is None:
            why = "IK missed the goal; " if q_goal is None else "the straight segment is blocked at every wait; "
            return fail(why + "; ".join(dict.fromkeys(reasons)) if reasons else why.rstrip("; "))
        return self.result(*best, t_all, timings)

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
