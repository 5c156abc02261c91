"""The interception choice of a throw: which point of the predicted flight to plan for.

`interception_candidates` samples the estimator's prediction on a `candidate_step_s` grid inside the
catch region and solves IK for each (with a goal held, also its correction near the held configuration);
`rank` orders them the way the controller chooses (slack class, then the distance to the goal already
held or the time to get there); `Interception.choose` screens them and returns a `Choice`, the point to
plan for and (when the screen found one) its plan. It reads the simulation and the planner, and changes
neither.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dvi.control.options import ControlOptions, InterceptionOptions
from dvi.control.simulation import Simulation
from dvi.planners.base import Goal, Route
from dvi.world.checker import CollisionChecker
from dvi.world.ik import DISTINCT, solve_ik
from dvi.world.limits import Q_MAX, Q_MIN, V_MAX
from dvi.world.obstacles import Obstacles
from dvi.world.timing import reach_time_bound
from dvi.world.workspace import in_reach, into_reach


@dataclass(frozen=True)
class Candidate:
    time: float  # s, when the ball is predicted there
    point: np.ndarray  # (3,) m
    q: np.ndarray | None  # (7,) IK solution from the arm's state, None if IK missed
    lower_bound: float  # s, straight-line rest-to-rest time
    plan: tuple[np.ndarray, np.ndarray] | None = None  # (q, t) found during the selection
    route: str = Route.SPACETIME_SEGMENT  # what found `plan`


def interception_candidates(
    estimator,
    t_from: float,
    t_limit: float,
    q_from: np.ndarray,
    options: InterceptionOptions,
    q_held: np.ndarray | None = None,
) -> list[Candidate]:
    """Predicted ball positions inside the catch region at grid times in [t_from, t_limit), with IK seeded
    from q_from and the straight-line time from q_from; when none is inside, the predicted positions moved
    into the region (`into_reach`) by at most options.hedge_m m. With `q_held` (the goal configuration of a plan
    held), each point also gets the IK solution seeded from it, where that differs: a correction of the
    held goal, which the way already planned leads to."""
    step = options.candidate_step_s
    taus = np.arange(math.ceil(t_from / step) * step, t_limit - 1e-9, step)
    if not len(taus):
        return []
    points = np.asarray(estimator.predict(taus), dtype=float).reshape(-1, 3)
    ok = in_reach(points) & np.all(np.isfinite(points), axis=1)
    if not ok.any() and options.hedge_m > 0:
        # A young estimate's flight may miss the region the ball enters: head where it passes nearest.
        near = into_reach(points)
        ok = in_reach(near) & (np.linalg.norm(near - points, axis=1) <= options.hedge_m)
        points = near
    if not ok.any():
        return []
    idx = np.flatnonzero(ok)
    seeds = [np.asarray(q_held, float).reshape(7)] if q_held is not None else []
    seeds.append(np.asarray(q_from, float).reshape(7))
    q_ik, err = solve_ik(
        np.concatenate([np.repeat(s[None], len(idx), axis=0) for s in seeds]),
        np.tile(points[idx], (len(seeds), 1)),
        iterations=40,
    )
    q_ik, err = q_ik.reshape(len(seeds), len(idx), 7), err.reshape(len(seeds), len(idx))
    found: list[tuple[int, np.ndarray | None]] = []  # (point index, IK solution or None), in the points' order
    for n, j in enumerate(idx):
        kept: list[np.ndarray] = []
        for q, e in zip(q_ik[:, n], err[:, n]):
            if e <= options.ik_tolerance and all(np.abs(q - k).max() >= DISTINCT for k in kept):
                kept.append(q)
        found.extend((int(j), q) for q in (kept or [None]))
    solved = [q for _, q in found if q is not None]
    lb = iter(reach_time_bound(q_from, np.array(solved)) if solved else [])
    return [Candidate(float(taus[j]), points[j], q, math.inf if q is None else float(next(lb))) for j, q in found]


def rank(
    cands: list[Candidate],
    need: np.ndarray,
    t_start: float,
    options: InterceptionOptions,
    held_point: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Order (indices), slack (s) and class of `cands` given the time `need` (s) to reach each from t_start.

    Class 0: slack >= the slack wanted (correction_slack_s while a goal is held, else preferred_slack_s),
    1: slack >= 0, 2: late. Within a class: the distance to the held goal point (a correction, not a new
    choice) or, for a first choice, the straight-line time; late ones least late first.
    """
    o = options
    slack = np.array([c.time for c in cands]) - (t_start + need + o.arrival_margin_s)
    want = o.correction_slack_s if held_point is not None else o.preferred_slack_s
    cls = np.where(slack >= want, 0, np.where(slack >= 0.0, 1, 2))
    if held_point is not None:
        second = np.array([np.linalg.norm(c.point - held_point) for c in cands])
    else:
        second = np.array([c.lower_bound for c in cands])
    second = np.where(cls == 2, -slack, second)
    return np.lexsort((second, cls)), slack, cls


@dataclass(frozen=True)
class Choice:
    """The point to plan for: its candidate (with the plan the screen found, if any) and the time (s) to
    reach it that the choice assumed."""

    candidate: Candidate
    need: float


class Interception:
    """Chooses a throw's interception point: candidates from the estimator, ranked (`rank`), screened by
    their straight segments (timed among the moving obstacles for a space-time planner), retried at later
    points when a plan comes out slower than the choice assumed (the controller asks again)."""

    def __init__(
        self, sim: Simulation, planner, spacetime: bool, options: ControlOptions, clock: Callable[[], float]
    ) -> None:
        self.sim, self.planner, self.spacetime, self.options, self.clock = sim, planner, spacetime, options, clock

    def candidates(self, q_start: np.ndarray, t_start: float, q_held: np.ndarray | None) -> list[Candidate]:
        """`interception_candidates` from the arm's state at t_start (s) up to the time limit."""
        sim = self.sim
        return interception_candidates(sim.estimator, t_start, sim.t_limit, q_start, self.options.interception, q_held)

    def choose(
        self,
        cands: list[Candidate],
        q_start: np.ndarray,
        t_start: float,
        obstacles: Obstacles,
        held: Goal | None,
        have_plan: bool,
        deadline: float = math.inf,
        duration: float | None = None,
    ) -> Choice | None:
        """The interception candidate to plan for (None when no candidate has an IK solution, or while a
        plan is held and nothing is free: the arm keeps its motion).

        Ranked by `rank` (the time to reach each: the ruckig time from the arm's moving state, or `duration`
        of a plan already made) against the goal `held`. A space-time planner screens them itself, until the
        loop's clock reads `deadline`. Otherwise the first of the `screen_max` best whose straight segment
        from q_start is free of `obstacles` is taken: the planner then answers with that segment in
        milliseconds, where a detour through the graph is seconds long and useless for an interception;
        with `spacetime_screen`, a segment those frozen obstacles block is checked in time
        (`Simulation.timed_segment`) and followed if clear.
        """
        o = self.options.interception
        good = [c for c in cands if c.q is not None]
        if not good:
            return None
        if duration is not None:
            need = np.full(len(good), float(duration))
        else:
            need = self.reach_times(t_start, np.array([c.q for c in good]))
        order, _, cls = rank(good, need, t_start, o, held.point if held is not None else None)

        def take(j: int, plan=None, route: str = Route.SPACETIME_SEGMENT) -> Choice:
            c = good[int(j)]
            if plan is not None:  # the goal configuration is where the plan ends (another IK solution, perhaps)
                c = dataclasses.replace(c, q=np.asarray(plan[0][-1], float), plan=plan, route=route)
            return Choice(c, float(need[j]))

        if self.spacetime:
            # A candidate the arm cannot reach in time even straight and at once is not worth timing.
            return self._choose_spacetime(
                good, order[cls[order] < 2], order, q_start, t_start, obstacles, take, have_plan, deadline
            )
        radii = np.asarray(obstacles.radii, float).reshape(-1)
        if not len(radii):
            return take(order[0])
        checker = CollisionChecker(np.asarray(obstacles.centres, float).reshape(-1, 3), radii, world=self.sim.world)
        for j in order[: o.screen_max]:
            if checker.segment_free(q_start, good[j].q, 0.01):
                return take(j)
        if o.spacetime_screen and len(self.sim.obstacles):
            # Blocked against the obstacles frozen (and swept) at t_start, but a moving obstacle may be
            # gone by the time the arm passes: check the timed segment against where they will be.
            for j in order[: o.screen_max]:
                timed = self.sim.timed_segment(q_start, t_start, good[j].q, good[j].time)
                if timed is not None:
                    return take(j, timed)
        if have_plan:
            return None  # keep the current motion; the next frame or obstacle move may free a line
        return take(order[0])

    def _choose_spacetime(
        self,
        good: list[Candidate],
        order: np.ndarray,
        ranked: np.ndarray,
        q_start: np.ndarray,
        t_start: float,
        obstacles: Obstacles,
        take: Callable,
        have_plan: bool,
        deadline: float,
    ) -> Choice | None:
        """The choice for a space-time planner: the best-ranked candidate whose straight segment, timed with
        a wait where one helps, arrives in time; else the soonest straight segment to another IK solution
        of one of the best `alternative_candidates`; else the planner's graph routes for the best
        `graph_candidates`; else (no plan yet) the best candidate, to plan for late, unless its own plan above
        failed before the deadline (more time would find nothing more)."""
        o, planner, clock = self.options.interception, self.planner, self.clock
        tolerance = self.options.planning.goal_tolerance

        def in_time(c: Candidate, arrival: float) -> bool:
            return t_start + arrival + o.arrival_margin_s <= c.time

        late = None  # (lateness s, index, plan, route) of the least late plan found
        screen = ranked[: o.screen_max]
        for n, j in enumerate(screen):
            c = good[j]
            if n == 1:  # the best candidate's segment was not taken: time the others' in one batch
                planner.time_ahead(
                    q_start,
                    np.array([good[k].q for k in screen[1:]]),
                    obstacles,
                    np.array([good[k].time - t_start for k in screen[1:]]),
                )
            timed = planner.straight(q_start, c.q, obstacles, hold_s=c.time - t_start)
            if timed is not None:
                route = Route.DIRECT if timed.waited == 0 else Route.WAIT_DIRECT
                # In the ranking's order (late ones least late first), as the loop does for every planner: a
                # straight segment that is clear at once is taken; one that must wait only if still in time.
                if timed.waited == 0 or in_time(c, timed.arrival):
                    return take(j, timed.trajectory(), route)
                lateness = t_start + timed.arrival - c.time
                if late is None or lateness < late[0]:
                    late = (lateness, j, timed.trajectory(), route)
        # The catch point is a position: the straight segment to another IK solution may pass the obstacle.
        # In the ranking's order, not only those in time by their own IK solution: the time to another
        # solution is another time (and a plan held may make the ranking count every candidate late).
        near = ranked[: o.alternative_candidates]
        until = min(clock() + o.alternative_budget_s, deadline)
        for j, configs in zip(near, planner.alternatives(q_start, np.array([good[j].point for j in near]))):
            c = good[j]
            timed = planner.soonest_straight(
                q_start,
                configs,
                obstacles,
                c.time - t_start,
                before=c.time - t_start - o.arrival_margin_s,
                deadline=until,
            )
            if timed is not None:
                return take(j, timed.trajectory(), Route.OTHER_IK)
        failed = set()  # candidates whose plan failed before the deadline: more time would find nothing else
        for j in order[: o.graph_candidates]:
            c = good[j]
            if clock() > deadline:
                break
            goal = Goal(c.point, tolerance, c.q, c.time - t_start)
            result = planner.plan(q_start, goal, obstacles, deadline=deadline)
            if not result.success and clock() < deadline:
                failed.add(int(j))
            if result.success:
                if in_time(c, float(result.t[-1])):
                    return take(j, (result.q, result.t), result.reason or Route.SEARCH)
                lateness = t_start + float(result.t[-1]) - c.time
                if late is None or lateness < late[0]:
                    late = (lateness, j, (result.q, result.t), result.reason or Route.SEARCH)
        if have_plan:
            return None  # keep the current motion; the next frame or obstacle move may free a way
        if late is not None:
            return take(late[1], late[2], late[3])  # late, but the arm gets as close as it can
        if not len(ranked) or int(ranked[0]) in failed:
            return None  # nothing to plan for: the best candidate's own plan has failed already
        return take(ranked[0])  # to plan for late, in what is left of the call's budget

    def reach_times(self, t_start: float, targets: np.ndarray) -> np.ndarray:
        """Time (s) from the reference state at t_start (moving) to rest at each of targets (N, 7): the
        jerk-limited time-optimal ruckig time, which `Motion.follow` can achieve on a one-segment plan
        (its blend may join the path at its end), so the arrival after a switch at t_start; the
        rest-to-rest line time x lower_bound_factor where ruckig refuses."""
        motion = self.sim.motion
        q = np.clip(motion.reference(t_start), Q_MIN, Q_MAX)
        v = np.clip(motion.reference_velocity(t_start), -V_MAX, V_MAX)
        out = reach_time_bound(q, targets) * self.options.interception.lower_bound_factor
        for n, target in enumerate(targets):
            traj = motion.ruckig.to_state(q, v, np.zeros(7), target, np.zeros(7), None)
            if traj is not None:
                out[n] = float(traj.duration)
        return out

    def closest_approach(self, point: np.ndarray) -> tuple[float, float]:
        """Distance (m) from `point` (3,) to the predicted flight over [now, time limit], and when (s)."""
        sim = self.sim
        taus = np.arange(sim.t, sim.t_limit, self.options.replan.path_step_s)
        taus = np.append(taus, sim.t_limit) if not len(taus) or taus[-1] < sim.t_limit - 1e-9 else taus
        pts = np.asarray(sim.estimator.predict(taus), float).reshape(-1, 3)
        if len(pts) == 1:
            return float(np.linalg.norm(pts[0] - point)), float(taus[0])
        a, d = pts[:-1], np.diff(pts, axis=0)
        s = np.clip(np.einsum("ij,ij->i", point - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-18), 0.0, 1.0)
        gap = np.linalg.norm(a + s[:, None] * d - point, axis=1)
        j = int(np.argmin(gap))
        return float(gap[j]), float(taus[j] + s[j] * (taus[j + 1] - taus[j]))
