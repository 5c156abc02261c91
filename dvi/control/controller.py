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

from dvi.control.evasion import EvasionMixin
from dvi.control.interception import Candidate, InterceptionChoice
from dvi.control.motion import SampledPath
from dvi.control.options import ControlOptions
from dvi.control.simulation import Episode, PlanCall, Simulation
from dvi.control.triggers import Reason, decide
from dvi.planners.base import Goal, PlanResult, Route
from dvi.tracking.camera import Camera
from dvi.world.ik import solve_ik
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_MAX, Q_MIN
from dvi.world.obstacles import Obstacles
from dvi.world.workspace import in_reach, into_reach

#: The route text of an interception choice that found no point to plan for (the arm keeps its motion).
NO_CHOICE = "no interception point to plan for: the current motion is kept"


class Controller(Simulation, InterceptionChoice, EvasionMixin):
    """Runs one episode of the unified control loop; see the module docstring."""

    def __init__(
        self,
        scenarios,
        task: int,
        planner,
        estimator=None,
        frames=None,
        options: ControlOptions = ControlOptions(),
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        super().__init__(scenarios, task, estimator, frames, options, clock)
        self.planner = planner
        # Goal state
        self.goal: Goal | None = None
        self.goal_time = math.inf
        self.arrival = math.inf
        self.last_attempt = -math.inf
        self.last_obstacle_replan = -math.inf
        self.have_plan = False
        self.last_candidate: Candidate | None = None
        self.last_need = math.inf  # s, time to reach the last selected candidate that the selection assumed
        # A space-time planner gets the obstacles as they are, with their velocities, and times its own plans.
        self.spacetime = bool(getattr(planner, "spacetime", False))
        self.choice_deadline = math.inf  # time.perf_counter() value that ends the current interception choice
        self.camera = Camera.of(scenarios) if self.flying else None  # the calibrated camera, for `face_throw`
        self.rng = np.random.default_rng(int(scenarios.seed[task]) if scenarios.seed is not None else 0)

    def planner_obstacles(self, t_start: float, q_start: np.ndarray) -> Obstacles:
        """The obstacles as the planner sees them: at t_start (constant velocity), inflated, swept ahead;
        inflation and sweep spheres that would swallow the start configuration are trimmed."""
        o = self.o
        now = self.obstacles_now(t_start)
        if not len(now):
            return Obstacles.none()
        if self.spacetime:
            return now
        c0, r0, v0 = now.centres, now.radii, now.velocities
        centres, radii, vels = [], [], []
        self.world.set_q(q_start)
        for m in range(len(r0)):
            speed = float(np.linalg.norm(v0[m]))
            n = 1 + (int(math.ceil(speed * o.sweep_s / o.sweep_step)) if o.sweep_s > 0 else 0)
            for j, s in enumerate(np.linspace(0.0, o.sweep_s, n) if n > 1 else [0.0]):
                c = c0[m] + s * v0[m]
                d = self.world.point_distance(c, max_distance=r0[m] + o.plan_margin + 0.01)
                r = min(r0[m] + o.plan_margin, d - 0.005)
                if r < r0[m]:
                    if j > 0:
                        continue  # a future position that reaches the start: leave it out
                    r = r0[m]  # the start is (nearly) touching now; the planner must say so
                centres.append(c)
                radii.append(r)
                vels.append(v0[m])
        return Obstacles(np.array(centres), np.array(radii), np.array(vels))

    def plan_once(
        self, goal: Goal | None, reason: str, blocked_at: float | None = None, select: Callable | None = None
    ) -> PlanResult | None:
        """One timed planning call; the arm moves on meanwhile; switches to the new path if it succeeded.

        `select(q_start, t_start, obstacles) -> Candidate | None` picks the goal inside the timed section
        (its wall time is paid like the planner's) and sets `self.last_candidate`.
        """
        o = self.o
        t_call = self.t
        # The new path starts on a simulation step, so a call within its expected latency is joined on time.
        if self.blocked_soon(blocked_at):
            q_start = self.motion.brake(self.arm, t_call)
            t_start = self.on_step(max(t_call, self.motion.end))
        else:
            t_start = self.on_step(t_call + self.latency())
            q_start = np.clip(self.motion.reference(t_start), Q_MIN, Q_MAX)
        w0 = self.clock()
        # A space-time planner's interception choice has a budget of its own (`select_spacetime`), which the
        # plan for the point it chose shares.
        self.choice_deadline = time.perf_counter() + o.selection_budget_s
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
            # A throw's whole call (the choice, then the plan for the point it chose) keeps one budget.
            shared = {"deadline": self.choice_deadline} if select is not None and self.spacetime else {}
            result = self.planner.plan(q_start, goal, obstacles, **shared) if goal is not None else None
        wall = max(0.0, self.clock() - w0)
        self.last_attempt = t_call
        if goal is None:  # nothing to plan for: the selection's time was spent, and is a call of its own
            self.ep.calls.append(
                PlanCall(t_call, wall * 1e3, reason, False, np.full(3, np.nan), math.nan, NO_CHOICE, t_start)
            )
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
            checks = len(self.obstacles) > 0
            if self.motion.follow(
                path,
                self.arm,
                self.t,
                self.blend_free if checks else None,
                self.shift_free if checks else (lambda p, s: True),
            ):
                arrival = path.end
                self.have_plan = True
            else:
                ok, route = False, "every blend onto the new path meets an obstacle"
        elif ok:
            arrival = t_start + float(result.t[-1])
        self.ep.calls.append(
            PlanCall(t_call, wall * 1e3, reason, ok, np.asarray(goal.point, float), arrival, route, t_start)
        )
        return result if ok else None

    def replan(self, reason: str, blocked_at: float | None = None) -> None:
        n_calls = len(self.ep.calls)
        if reason == Reason.BALL_SEEN:
            self.face_throw()
        elif self.flying and not self.est.ready():
            pass  # nothing to plan for yet: only an escape can help
        elif self.flying and (self.goal is None or reason != Reason.OBSTACLE_NEAR):
            self.plan_interception(reason, blocked_at)
        elif self.goal is not None:
            result = self.plan_once(self.goal, reason, blocked_at)
            if result is not None and self.flying:
                self.arrival = self.ep.calls[-1].arrival
        planned = any(c.success for c in self.ep.calls[n_calls:])
        if planned or not len(self.obstacles) or self.caught or self.k >= self.n_max:
            return
        if self.o.evasion and self.future_contact(self.o.threat_horizon_s) is not None:
            self.evade(reason)
        if self.caught or self.k >= self.n_max:
            return
        # Whatever fired, a failed replan must not leave the arm on a path that is about to be blocked: the
        # path-blocked trigger brakes before it plans, but another trigger asked first would skip that.
        if self.blocked_soon(self.path_blocked()):
            self.motion.brake(self.arm, self.t)

    def face_throw(self) -> None:
        """Before the estimator can answer, head for the point of the catch region nearest the ball as last
        seen (`into_reach` of the back-projected frame: towards the shoulder): the arm turns to the throw
        while its flight is still unknown. A planning call like any other, its IK inside the timed section
        (a choice that finds no point is a `NO_CHOICE` call); no goal is held after it."""
        self.faced = self.last_sight

        def select(q_start, t_start, obstacles) -> Candidate | None:
            point = into_reach(self.camera.back_project(self.last_sight.z)[None])[0]
            if not in_reach(point):
                return None
            q_ik, err = solve_ik(self.motion.final()[None], point[None], iterations=40)
            return Candidate(t_start, point, q_ik[0], 0.0) if err[0] <= self.o.ik_tolerance else None

        self.plan_once(None, Reason.BALL_SEEN, select=select)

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


def run_episode(
    scenarios,
    task: int,
    planner,
    estimator=None,
    frames=None,
    options: ControlOptions = ControlOptions(),
    clock: Callable[[], float] = time.perf_counter,
) -> Episode:
    """Simulate task `task` under the unified control loop with `planner` (and, for a flying task,
    `estimator` fed with `frames`); returns the executed t, q at every step and the planning calls."""
    return Controller(scenarios, task, planner, estimator, frames, options, clock).run()
