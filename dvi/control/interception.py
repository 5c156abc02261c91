"""Interception candidates: points of the predicted flight the arm could meet, with IK and a reach-time bound.

`interception_candidates` samples the estimator's prediction on a `candidate_step_s` grid inside the
catch region and solves IK for each (with a goal held, also its correction near the held configuration);
`rank` orders them the way the controller chooses (slack class, then the distance to the goal already
held or the time to get there).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dvi.control.options import ControlOptions
from dvi.control.triggers import Reason
from dvi.planners.base import Goal, Route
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
    options: ControlOptions,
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
    cands: list[Candidate], need: np.ndarray, t_start: float, options: ControlOptions, held_point: np.ndarray | None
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


class InterceptionChoice:
    """The controller's choice of an interception point for a throw (a mixin of `Controller`): candidates
    from the estimator, ranked (`rank`), screened by their straight segments (timed among the moving
    obstacles for a space-time planner), planned inside the timed planning call, retried at later points
    when a plan comes out slower than the selection assumed."""

    def select_candidate(
        self,
        cands: list[Candidate],
        q_start: np.ndarray,
        t_start: float,
        obstacles: Obstacles,
        duration: float | None = None,
    ) -> Candidate | None:
        """The interception candidate to plan for (None when no candidate has an IK solution).

        Ranked by `rank` (the time to reach each: the ruckig time from the arm's moving state, or
        `duration` of a plan already made). A space-time planner screens them itself (`select_spacetime`).
        Otherwise the first of the `screen_max` best whose straight segment from q_start is free of
        `obstacles` is taken: the planner then answers with that segment in milliseconds, where a detour
        through the graph is seconds long and useless for an interception; with `spacetime_screen`, a
        segment those frozen obstacles block is checked in time (`timed_segment`) and followed if clear.
        While a plan is held and nothing is free, the arm keeps its motion (None).
        """
        o = self.o
        good = [c for c in cands if c.q is not None]
        if not good:
            return None
        if duration is not None:
            need = np.full(len(good), float(duration))
        else:
            need = self.reach_times(t_start, np.array([c.q for c in good]))
        order, _, cls = rank(good, need, t_start, o, self.goal.point if self.goal is not None else None)

        def take(j: int, plan=None, route: str = Route.SPACETIME_SEGMENT) -> Candidate:
            self.last_need = float(need[j])
            if plan is None:
                return good[int(j)]
            # The goal configuration is where the plan ends (another IK solution, perhaps).
            return dataclasses.replace(good[int(j)], q=np.asarray(plan[0][-1], float), plan=plan, route=route)

        if self.spacetime:
            # A candidate the arm cannot reach in time even straight and at once is not worth timing.
            return self.select_spacetime(good, order[cls[order] < 2], order, q_start, t_start, obstacles, take)
        radii = np.asarray(obstacles.radii, float).reshape(-1)
        if not len(radii):
            return take(order[0])
        from dvi.world.checker import CollisionChecker

        checker = CollisionChecker(np.asarray(obstacles.centres, float).reshape(-1, 3), radii, world=self.world)
        for j in order[: o.screen_max]:
            if checker.segment_free(q_start, good[j].q, 0.01):
                return take(j)
        if o.spacetime_screen and len(self.obstacles):
            # Blocked against the obstacles frozen (and swept) at t_start, but a moving obstacle may be
            # gone by the time the arm passes: check the timed segment against where they will be.
            for j in order[: o.screen_max]:
                timed = self.timed_segment(q_start, t_start, good[j].q, good[j].time)
                if timed is not None:
                    return take(j, timed)
        if self.have_plan:
            return None  # keep the current motion; the next frame or obstacle move may free a line
        return take(order[0])

    def select_spacetime(
        self,
        good: list[Candidate],
        order: np.ndarray,
        ranked: np.ndarray,
        q_start: np.ndarray,
        t_start: float,
        obstacles: Obstacles,
        take: Callable,
    ) -> Candidate | None:
        """Selection for a space-time planner: the best-ranked candidate whose straight segment, timed with
        a wait where one helps, arrives in time; else the soonest straight segment to another IK solution
        of one of the best `alternative_candidates`; else the planner's graph routes for the best
        `graph_candidates`; else (no plan yet) the best candidate, to plan for late, unless its own plan above
        failed before the deadline (more time would find nothing more)."""
        o = self.o

        def in_time(c: Candidate, arrival: float) -> bool:
            return t_start + arrival + o.arrival_margin_s <= c.time

        late = None  # (lateness s, index, plan, route) of the least late plan found
        t_end = self.choice_deadline
        screen = ranked[: o.screen_max]
        for n, j in enumerate(screen):
            c = good[j]
            if n == 1:  # the best candidate's segment was not taken: time the others' in one batch
                self.planner.time_ahead(
                    q_start,
                    np.array([good[k].q for k in screen[1:]]),
                    obstacles,
                    np.array([good[k].time - t_start for k in screen[1:]]),
                )
            timed = self.planner.straight(q_start, c.q, obstacles, hold_s=c.time - t_start)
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
        deadline = min(time.perf_counter() + o.alternative_budget_s, t_end)
        for j, configs in zip(near, self.planner.alternatives(q_start, np.array([good[j].point for j in near]))):
            c = good[j]
            timed = self.planner.soonest_straight(
                q_start,
                configs,
                obstacles,
                c.time - t_start,
                before=c.time - t_start - o.arrival_margin_s,
                deadline=deadline,
            )
            if timed is not None:
                return take(j, timed.trajectory(), Route.OTHER_IK)
        failed = set()  # candidates whose plan failed before the deadline: more time would find nothing else
        for j in order[: o.graph_candidates]:
            c = good[j]
            if time.perf_counter() > t_end:
                break
            result = self.planner.plan(
                q_start, Goal(c.point, o.goal_tolerance, c.q, c.time - t_start), obstacles, deadline=t_end
            )
            if not result.success and time.perf_counter() < t_end:
                failed.add(int(j))
            if result.success:
                if in_time(c, float(result.t[-1])):
                    return take(j, (result.q, result.t), result.reason or Route.SEARCH)
                lateness = t_start + float(result.t[-1]) - c.time
                if late is None or lateness < late[0]:
                    late = (lateness, j, (result.q, result.t), result.reason or Route.SEARCH)
        if self.have_plan:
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
        q = np.clip(self.motion.reference(t_start), Q_MIN, Q_MAX)
        v = np.clip(self.motion.reference_velocity(t_start), -V_MAX, V_MAX)
        lb = reach_time_bound(q, targets) * self.o.lower_bound_factor
        out = lb.copy()
        for n, target in enumerate(targets):
            traj = self.motion._ruckig.to_state(q, v, np.zeros(7), target, np.zeros(7), None)
            if traj is not None:
                out[n] = float(traj.duration)
        return out

    def plan_interception(self, reason: str, blocked_at: float | None = None) -> None:
        """Choose an interception point and plan to it, trying later points when the plan is too slow."""
        o = self.o
        tried: set[float] = set()
        duration: float | None = None
        for _ in range(o.attempts):

            def select(q_start, t_start, obstacles, duration=duration):
                held = self.goal.q if self.goal is not None else None
                cands = interception_candidates(self.est, t_start, self.t_limit, q_start, o, held)
                untried = [c for c in cands if c.time not in tried]
                return self.select_candidate(untried, q_start, t_start, obstacles, duration)

            self.last_candidate = None
            result = self.plan_once(None, reason, blocked_at, select=select)
            blocked_at = None
            cand = self.last_candidate
            if self.caught or self.k >= self.n_max or cand is None:
                return
            tried.add(cand.time)
            if result is not None:
                self.goal, self.goal_time = Goal(cand.point, o.goal_tolerance, cand.q), cand.time
                self.arrival = self.ep.calls[-1].arrival
                if self.arrival + o.arrival_margin_s <= cand.time:
                    return
                expected = self.ep.calls[-1].t_start + self.last_need
                if self.arrival <= expected + o.retry_slower_s:
                    return  # as slow as the selection knew: no other point is quicker (it ranked them)
                duration = float(result.t[-1])  # slower than assumed (a detour): a point that duration reaches
            reason = Reason.LATER_INTERCEPTION

    def closest_approach(self, point: np.ndarray) -> tuple[float, float]:
        """Distance (m) from `point` (3,) to the predicted flight over [now, time limit], and when (s)."""
        taus = np.arange(self.t, self.t_limit, self.o.path_step_s)
        taus = np.append(taus, self.t_limit) if not len(taus) or taus[-1] < self.t_limit - 1e-9 else taus
        pts = np.asarray(self.est.predict(taus), float).reshape(-1, 3)
        if len(pts) == 1:
            return float(np.linalg.norm(pts[0] - point)), float(taus[0])
        a, d = pts[:-1], np.diff(pts, axis=0)
        s = np.clip(np.einsum("ij,ij->i", point - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-18), 0.0, 1.0)
        gap = np.linalg.norm(a + s[:, None] * d - point, axis=1)
        j = int(np.argmin(gap))
        return float(gap[j]), float(taus[j] + s[j] * (taus[j + 1] - taus[j]))
