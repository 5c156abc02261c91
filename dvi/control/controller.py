"""The controller: the paper's Algorithm 1 (decide, then UPDATE by planning or EXECUTE), with the goal
choice for throws, replanning triggers (`dvi.control.triggers`) and evasion (`dvi.control.evasion`).
See `dvi.control.loop` for the whole loop in words.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np

from dvi.control.interception import Candidate, interception_candidates, rank, rest_to_rest_time
from dvi.control.motion import SampledPath
from dvi.control.options import ControlOptions
from dvi.control.simulation import Episode, PlanCall, Simulation
from dvi.control.triggers import Reason, decide
from dvi.planners.base import Goal, Obstacles, PlanResult, Route
from dvi.world.kinematics import catch_point, solve_ik
from dvi.world.limits import Q_MAX, Q_MIN, V_MAX


class Controller(Simulation):
    """Runs one episode of the unified control loop; see the module docstring."""

    def __init__(self, scenarios, task: int, planner, estimator=None, frames=None,
                 options: ControlOptions = ControlOptions(),
                 clock: Callable[[], float] = time.perf_counter) -> None:  # fmt: skip
        super().__init__(scenarios, task, estimator, frames, options, clock)
        self.planner = planner
        # Goal state
        self.goal: Goal | None = None
        self.goal_time = math.inf
        self.arrival = math.inf
        self.last_attempt = -math.inf
        self.last_obstacle_replan = -math.inf
        self.have_plan = False
        self.candidates: list[Candidate] = []
        self.last_candidate: Candidate | None = None
        self.last_need = math.inf  # s, time to reach the last selected candidate that the selection assumed
        # A space-time planner gets the obstacles as they are, with their velocities, and times its own plans.
        self.spacetime = bool(getattr(planner, "spacetime", False))
        self.rng = np.random.default_rng(int(scenarios.seed[task]) if scenarios.seed is not None else 0)
        self.last_threat_check = -math.inf


    def planner_obstacles(self, t_start: float, q_start: np.ndarray) -> Obstacles:
        """The obstacles as the planner sees them: at t_start (constant velocity), inflated, swept ahead;
        inflation and sweep spheres that would swallow the start configuration are trimmed."""
        o = self.o
        c0, r0 = self.obstacles_now(t_start)
        if not len(r0):
            return Obstacles.none()
        if self.spacetime:
            return Obstacles(c0, r0, self.obs_v.copy())
        centres, radii, vels = [], [], []
        self.world.set_q(q_start)
        for m in range(len(r0)):
            speed = float(np.linalg.norm(self.obs_v[m]))
            n = 1 + (int(math.ceil(speed * o.sweep_s / o.sweep_step)) if o.sweep_s > 0 else 0)
            for j, s in enumerate(np.linspace(0.0, o.sweep_s, n) if n > 1 else [0.0]):
                c = c0[m] + s * self.obs_v[m]
                d = self.world.point_distance(c, max_distance=r0[m] + o.plan_margin + 0.01)
                r = min(r0[m] + o.plan_margin, d - 0.005)
                if r < r0[m]:
                    if j > 0:
                        continue  # a future position that reaches the start: leave it out
                    r = r0[m]  # the start is (nearly) touching now; the planner must say so
                centres.append(c)
                radii.append(r)
                vels.append(self.obs_v[m])
        return Obstacles(np.array(centres), np.array(radii), np.array(vels))

    def path_blocked(self) -> float | None:
        """Time (s) of the first configuration on the rest of the path that hits an obstacle extrapolated to
        when the arm gets there (capped at block_horizon_s ahead); None when clear."""
        if self.motion.path is None or not len(self.obs_r) or self.motion.end <= self.t:
            return None
        # The blend onto the path too: it leaves the planned (checked) line between the arm and the path.
        ts, qs = self.motion.remaining(self.t, self.o.block_resolution)
        n = self.first_contact(ts, qs, margin=self.o.contact_margin, horizon=self.o.block_horizon_s)
        return None if n is None else float(ts[n])

    def blend_free(self, trajectory, t0: float) -> bool:
        """A ruckig blend from absolute time t0 (what `Motion.follow` would switch to) keeps the limits, is
        free of self-collision and clear of the obstacles extrapolated to its instants (every 5 ms, capped
        at block_horizon_s)."""
        bt = np.append(np.arange(0.0, trajectory.duration, 0.005), trajectory.duration)
        qs = np.array([trajectory.at_time(x)[0] for x in bt])
        if not self.itself.configs_free(qs).all():
            return False
        return self.first_contact(t0 + bt, qs, margin=self.o.contact_margin, horizon=self.o.block_horizon_s) is None

    def early_free(self, path: SampledPath, shift: float) -> bool:
        """A timed path run `shift` s (< 0) earlier than planned stays `plan_margin` clear of the obstacles
        where they will be, up to its end (the goal then held until the interception time)."""
        ts, qs = path.remaining(self.t - shift, self.o.block_resolution)
        ts = ts + shift
        if self.flying and math.isfinite(self.goal_time) and self.goal_time > ts[-1]:
            hold = np.arange(ts[-1] + 0.02, self.goal_time + 1e-9, 0.02)
            ts, qs = np.concatenate([ts, hold]), np.vstack([qs, np.repeat(qs[-1:], len(hold), axis=0)])
        return self.first_contact(ts, qs, margin=self.o.plan_margin) is None

    def timed_segment(self, q_start: np.ndarray, t_start: float, q_goal: np.ndarray,
                      hold_until: float) -> tuple[np.ndarray, np.ndarray] | None:  # fmt: skip
        """The straight segment q_start -> q_goal timed from rest at t_start, as (q (K, 7), t (K,) s from
        t_start), when it is free of self-collision and stays `plan_margin` clear of every obstacle where
        that obstacle IS at each instant (constant velocity, as the arm sees it), holding q_goal until
        `hold_until` (s); else None."""
        from dvi.planners.timing import time_parameterize

        if not self.itself.segment_free(q_start, q_goal, 0.01):
            return None
        q, t = time_parameterize(np.vstack([q_start, q_goal]))
        ts, qs = SampledPath(q, t, t_start).remaining(t_start, self.o.block_resolution)
        hold = np.arange(ts[-1], hold_until, 0.05)[1:]
        ts, qs = np.concatenate([ts, hold]), np.vstack([qs, np.repeat(q[-1:], len(hold), axis=0)])
        if self.first_contact(ts, qs, margin=self.o.plan_margin) is not None:
            return None
        return q, t

    # ------------------------------------------------------------------ planning
    def plan_once(self, goal: Goal | None, reason: str, blocked_at: float | None = None,
                  select: Callable | None = None) -> PlanResult | None:  # fmt: skip
        """One timed planning call; the arm moves on meanwhile; switches to the new path if it succeeded.

        `select(q_start, t_start, obstacles) -> Candidate | None` picks the goal inside the timed section
        (its wall time is paid like the planner's) and sets `self.last_candidate`.
        """
        o = self.o
        t_call = self.t
        latency = self.latency()
        if blocked_at is not None and blocked_at <= t_call + latency + o.brake_horizon_s:
            q_start = self.motion.brake(self.arm, t_call)
            t_start = max(t_call, self.motion.end)
        else:
            t_start = t_call + latency
            q_start = np.clip(self.motion.reference(t_start), Q_MIN, Q_MAX)
        w0 = self.clock()
        obstacles = self.planner_obstacles(t_start, q_start)
        cand = None
        if select is not None:
            cand = self.last_candidate = select(q_start, t_start, obstacles)
            goal = None if cand is None else Goal(cand.point, o.goal_tolerance, cand.q, max(0.0, cand.time - t_start))
        elif goal is not None and self.flying and math.isfinite(self.goal_time):
            goal = dataclasses.replace(goal, hold_s=max(0.0, self.goal_time - t_start))
        if cand is not None and cand.plan is not None:
            result = PlanResult(True, *cand.plan, 0.0, 0, str(cand.route))
        else:
            result = self.planner.plan(q_start, goal, obstacles) if goal is not None else None
        wall = max(0.0, self.clock() - w0)
        self.last_attempt = t_call
        if goal is None:  # nothing to plan for: only the selection's time was spent
            self.advance(int(math.ceil(wall / self.dt - 1e-9)))
            return None
        self.walls.append(wall)
        self.advance(int(math.ceil(max(wall, t_start - t_call) / self.dt - 1e-9)))
        ok = bool(result.success) and len(result.q) > 0
        arrival = math.nan
        route = (result.reason or "search") if result is not None else "no result"
        if ok and not (self.caught or self.k >= self.n_max):
            q, t = np.asarray(result.q, float).reshape(-1, 7), np.asarray(result.t, float).reshape(-1)
            keep = np.concatenate([[True], np.diff(t) > 1e-9])  # tolerate repeated time stamps
            path = SampledPath(q[keep], t[keep], t_start, timed=self.spacetime or route == Route.SPACETIME_SEGMENT)
            checks = o.check_blends and len(self.obs_r)
            if self.motion.follow(path, self.arm, self.t, self.blend_free if checks else None,
                                  self.early_free if checks else (lambda p, s: True)):  # fmt: skip
                arrival = path.end
                self.have_plan = True
            else:
                ok, route = False, "every blend onto the new path meets an obstacle"
        elif ok:
            arrival = t_start + float(result.t[-1])
        self.ep.calls.append(PlanCall(t_call, wall * 1e3, reason, ok, np.asarray(goal.point, float), arrival, route,
                                      t_start))  # fmt: skip
        return result if ok else None

    def select_candidate(self, cands: list[Candidate], q_start: np.ndarray, t_start: float, obstacles: Obstacles,
                         duration: float | None = None) -> Candidate | None:  # fmt: skip
        """The interception candidate to plan for (None when no candidate has an IK solution).

        Ranked by class (slack >= preferred_slack_s, slack >= 0, late; slack from the straight-line time
        x lower_bound_factor, or `duration` of a plan already made), then, while a goal is held
        (`spatial_goal`), by the distance to it (a correction, not a new choice), else by the straight-line
        time. With `direct_screen`, the first of the `screen_max` best whose straight segment from q_start
        is free of `obstacles` is taken: the planner then answers with that segment in milliseconds, where
        a detour through the graph is seconds long and useless for an interception.
        """
        o = self.o
        good = [c for c in cands if c.q is not None]
        if not good:
            return None
        if duration is not None:
            need = np.full(len(good), float(duration))
        elif o.ruckig_reach:
            need = self.reach_times(t_start, np.array([c.q for c in good]))
        else:
            need = np.array([c.lower_bound * o.lower_bound_factor for c in good])
        held = self.goal.point if (o.spatial_goal and self.goal is not None) else None
        order, slack, cls = rank(good, need, t_start, o, held)

        def take(j: int, plan=None, route: str = Route.SPACETIME_SEGMENT) -> Candidate:
            self.last_need = float(need[j])
            return good[int(j)] if plan is None else dataclasses.replace(good[int(j)], plan=plan, route=route)

        if self.spacetime:
            # A candidate the arm cannot reach in time even straight and at once is not worth timing.
            return self.select_spacetime(good, order[cls[order] < 2], order, q_start, t_start, obstacles, take)
        if o.direct_screen:
            radii = np.asarray(obstacles.radii, float).reshape(-1)
            if not len(radii):
                return take(order[0])
            from dvi.world.checker import CollisionChecker

            checker = CollisionChecker(np.asarray(obstacles.centres, float).reshape(-1, 3), radii, world=self.world)
            for j in order[: o.screen_max]:
                if checker.segment_free(q_start, good[j].q, 0.01):
                    return take(j)
            if o.spacetime_screen and len(self.obs_r):
                # Blocked against the obstacles frozen (and swept) at t_start, but a moving obstacle may be
                # gone by the time the arm passes: check the timed segment against where they will be.
                for j in order[: o.screen_max]:
                    timed = self.timed_segment(q_start, t_start, good[j].q, good[j].time)
                    if timed is not None:
                        return take(j, timed)
            if not o.graph_fallback and self.have_plan:
                return None  # keep the current motion; the next frame or obstacle move may free a line
        return take(order[0])

    def select_spacetime(self, good: list[Candidate], order: np.ndarray, ranked: np.ndarray, q_start: np.ndarray,
                         t_start: float, obstacles: Obstacles, take: Callable) -> Candidate | None:  # fmt: skip
        """Selection for a space-time planner: the best-ranked candidate whose straight segment, timed with
        a wait where one helps, arrives in time; else the planner's graph routes for the best
        `graph_candidates`; else (no plan yet) the best candidate, to plan for late."""
        o = self.o

        def in_time(c: Candidate, arrival: float) -> bool:
            return t_start + arrival + o.arrival_margin_s <= c.time

        late = None  # (lateness s, index, plan, route) of the least late plan found
        for j in ranked[: o.screen_max]:
            c = good[j]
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
        for j in order[: o.graph_candidates]:
            c = good[j]
            result = self.planner.plan(q_start, Goal(c.point, o.goal_tolerance, c.q, c.time - t_start), obstacles)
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
        return take(ranked[0]) if len(ranked) else None

    def reach_times(self, t_start: float, targets: np.ndarray) -> np.ndarray:
        """Time (s) from the reference state at t_start (moving) to rest at each of targets (N, 7): the
        jerk-limited time-optimal ruckig time, which `Motion.follow` can achieve on a one-segment plan
        (its blend may join the path at its end), so the arrival after a switch at t_start; the
        rest-to-rest line time x lower_bound_factor where ruckig refuses."""
        q = np.clip(self.motion.reference(t_start), Q_MIN, Q_MAX)
        v = np.clip(self.motion.reference_velocity(t_start), -V_MAX, V_MAX)
        lb = rest_to_rest_time(q, targets) * self.o.lower_bound_factor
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
                cands = interception_candidates(self.est, t_start, self.t_limit, q_start, o)
                self.candidates = [c for c in cands if c.time not in tried]
                return self.select_candidate(self.candidates, q_start, t_start, obstacles, duration)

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

    def replan(self, reason: str, blocked_at: float | None = None) -> None:
        n_calls = len(self.ep.calls)
        if self.flying and not self.est.ready():
            pass  # nothing to plan for yet: only an escape can help
        elif self.flying and (self.goal is None or reason != Reason.OBSTACLE_NEAR):
            self.plan_interception(reason, blocked_at)
        elif self.goal is not None:
            result = self.plan_once(self.goal, reason, blocked_at)
            if result is not None and self.flying:
                self.arrival = self.ep.calls[-1].arrival
        planned = any(c.success for c in self.ep.calls[n_calls:])
        if self.o.evasion and len(self.obs_r) and not planned and not (self.caught or self.k >= self.n_max):
            if self.future_contact(self.o.threat_horizon_s) is not None:
                self.evade(reason)

    def future_contact(self, horizon: float) -> float | None:
        """Time (s) at which the arm, following its reference over the next `horizon` s (the rest of its
        motion, then standing where it ends), first comes within threat_margin of an obstacle; None if never."""
        t = self.t
        ts, qs = self.motion.remaining(t, self.o.block_resolution)
        keep = ts <= t + horizon
        ts, qs = ts[keep], qs[keep]
        t_end = max(t, float(ts[-1]) if len(ts) else t)
        stand = np.arange(t_end + 0.02, t + horizon + 1e-9, 0.02)
        ts = np.concatenate([ts, stand])
        qs = np.vstack([qs, np.repeat(self.motion.final()[None], len(stand), axis=0)])
        n = self.first_contact(ts, qs, margin=self.threat_margins())
        return None if n is None else float(ts[n])

    def threat_margins(self) -> np.ndarray:
        """Per obstacle, the margin (m) a threat is judged by: threat_margin, or less when the arm is already
        closer now (an obstacle that stays where it is beside the arm is no threat)."""
        c, r = self.obstacles_now(self.t)
        gap = (np.linalg.norm(self.spheres.world_centres(self.arm.q[None])[0][:, None] - c[None], axis=-1)
               - self.spheres.radius[:, None]).min(axis=0) - r  # fmt: skip
        return np.clip(gap - 0.002, 0.0, self.o.threat_margin)

    def evade(self, reason: str) -> bool:
        """Move out of the way of an approaching obstacle (`dvi.control.evasion`); the search is timed like a
        planning call and the arm keeps its old motion meanwhile. Returns whether an escape was taken."""
        from dvi.control.evasion import EvasionOptions, find_escape

        o = self.o
        t_call = self.t
        w0 = self.clock()
        c, r = self.obstacles_now(t_call)
        escape = find_escape(self.arm.q, self.arm.v, self.arm.a, t_call, Obstacles(c, r, self.obs_v), self.motion._ruckig,
                             self.itself, self.rng, EvasionOptions(horizon_s=o.threat_horizon_s))  # fmt: skip
        wall = max(0.0, self.clock() - w0)
        self.walls.append(wall)
        self.advance(int(math.ceil(wall / self.dt - 1e-9)))
        ok, arrival = False, math.nan
        if escape is not None and not (self.caught or self.k >= self.n_max):
            # The search saw the state at the call; the escape starts from the state now, re-checked.
            traj = self.motion._ruckig.to_state(self.arm.q, self.arm.v, self.arm.a, escape.target, np.zeros(7), None)
            if traj is not None and self.blend_free(traj, self.t):
                self.motion.escape(traj, self.t)
                ok, arrival = True, self.t + float(traj.duration)
                self.have_plan = False  # plan again from where the escape ends
                self.arrival = math.inf
        point = catch_point((escape.target if escape is not None else self.arm.q)[None])[0]
        self.ep.calls.append(PlanCall(t_call, wall * 1e3, reason, ok, point, arrival, str(Route.EVASION) if ok else
                                      "no clear escape", t_call))  # fmt: skip
        self.last_attempt = t_call
        return ok

    # ------------------------------------------------------------------ loop
    def decide(self):
        """Algorithm 1's test: the trigger that fires now (`dvi.control.triggers`), or None to EXECUTE."""
        return decide(self)

    def run(self) -> Episode:
        o = self.o
        if not self.flying:
            self.goal = Goal(np.asarray(self.s.target[self.i], float), o.goal_tolerance)
            q_ik, err = solve_ik(self.arm.q[None], self.goal.point[None], iterations=60)
            if err[0] <= o.ik_tolerance:
                self.goal = Goal(self.goal.point, o.goal_tolerance, q_ik[0])
        self._feed()
        if np.linalg.norm(catch_point(self.arm.q[None])[0] - self._truth[0]) <= self._catch_radius:
            self.caught = True
        while not self.caught and self.k < self.n_max:
            fired = self.decide()
            self.new_frame = False
            if fired is None:
                self.advance(1)
            else:
                k0 = self.k
                self.replan(fired.reason, fired.blocked_at)
                if self.k == k0:
                    self.advance(1)  # a decision always costs at least one step of simulated time
        self.ep.t = np.arange(len(self.Q)) * self.dt
        self.ep.q = np.array(self.Q)
        self.ep.caught = self.caught
        self.ep.blends = self.motion.blend_count
        self.ep.clipped_steps = self.arm.clipped_steps
        return self.ep


def run_episode(scenarios, task: int, planner, estimator=None, frames=None,
                options: ControlOptions = ControlOptions(),
                clock: Callable[[], float] = time.perf_counter) -> Episode:  # fmt: skip
    """Simulate task `task` under the unified control loop with `planner` (and, for a flying task,
    `estimator` fed with `frames`); returns the executed t, q at every step and the planning calls."""
    return Controller(scenarios, task, planner, estimator, frames, options, clock).run()
