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

from dataclasses import dataclass

import numpy as np

from dvi.errors import InputError
from dvi.world.clearance import sphere_gaps
from dvi.world.fast import moving_clear, robot_tables, sphere_world, straight_departures
from dvi.world.obstacles import Obstacles
from dvi.world.spheres import panda_spheres
from dvi.world.timing import move_profiles, straight_samples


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
    gap = sphere_gaps(sphere_world(np.asarray(q_start, float).reshape(1, 7))[0], c, r)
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
