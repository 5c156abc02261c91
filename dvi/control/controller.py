"""The controller: the paper's Algorithm 1 (decide, then UPDATE by planning or EXECUTE).

`Controller` owns the loop's state (`PlanState`, `ReplanBook`, the record of planning calls) and composes
the parts, each of which reads what it is given and returns a decision: `Simulation` (the arm, the truth,
the frames, and its foresight of the obstacles), `triggers.decide` (whether and why to plan), `Interception`
(a throw's interception point) and `Evasion` (threats and escapes). `run` is the whole loop. See
`dvi.control.loop` for the loop in words.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np

from dvi.control.evasion import Evasion
from dvi.control.interception import Candidate, Choice, Interception
from dvi.control.motion import SampledPath
from dvi.control.options import ControlOptions, PlanningOptions
from dvi.control.record import Episode, PlanCall
from dvi.control.simulation import Simulation
from dvi.control.state import PlanState, ReplanBook
from dvi.control.triggers import LoopView, Reason, decide
from dvi.planners.base import Goal, Planner, PlanResult, Route
from dvi.tracking.camera import Camera
from dvi.world.ik import solve_ik
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_MAX, Q_MIN
from dvi.world.obstacles import Obstacles
from dvi.world.panda import PandaWorld
from dvi.world.workspace import in_reach, into_reach

#: The route text of an interception choice that found no point to plan for (the arm keeps its motion).
NO_CHOICE = "no interception point to plan for: the current motion is kept"

#: select(q_start, t_start s, obstacles, deadline on the loop's clock) -> Choice | None: a goal chosen
#: inside the timed planning call.
Select = Callable[[np.ndarray, float, Obstacles, float], Choice | None]


def planner_obstacles(now: Obstacles, q_start: np.ndarray, world: PandaWorld, options: PlanningOptions) -> Obstacles:
    """The obstacles as a joint-space planner sees them: `now` (at the plan's start, with velocities)
    inflated by plan_margin and swept over sweep_s as extra spheres every sweep_step m. An inflation or a
    sweep sphere that would swallow q_start is trimmed (a future position that reaches it is left out)."""
    if not len(now):
        return Obstacles.none()
    o = options
    c0, r0, v0 = now.centres, now.radii, now.velocities
    centres, radii, vels = [], [], []
    world.set_q(q_start)
    for m, times in enumerate(now.sweep_times(o.sweep_s, o.sweep_step)):
        for j, s in enumerate(times):
            c = c0[m] + s * v0[m]
            d = world.point_distance(c, max_distance=r0[m] + o.plan_margin + 0.01)
            r = min(r0[m] + o.plan_margin, d - 0.005)
            if r < r0[m]:
                if j > 0:
                    continue
                r = r0[m]  # the start is (nearly) touching now; the planner must say so
            centres.append(c)
            radii.append(r)
            vels.append(v0[m])
    return Obstacles(np.array(centres), np.array(radii), np.array(vels))


class Controller:
    """Runs one episode of the unified control loop; see the module docstring.

    `clock() -> s` is the loop's clock: it times every planning call (the arm moves on for that long) and
    every budget and deadline of the loop; a planner with a clock of its own must read the same one.
    """

    def __init__(
        self,
        scenarios,
        task: int,
        planner: Planner,
        estimator=None,
        frames=None,
        options: ControlOptions = ControlOptions(),
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        if planner.clock != clock:  # (a bound method is a new object at each access: compared by ==)
            raise ValueError("the planner reads another clock than the control loop: build it with the loop's clock")
        self.options, self.planner, self.clock = options, planner, clock
        self.spacetime = bool(planner.spacetime)
        self.sim = Simulation(scenarios, task, estimator, frames, options)
        self.plan = PlanState()
        self.book = ReplanBook()
        self.calls: list[PlanCall] = []
        rng = np.random.default_rng(int(scenarios.seed[task]) if scenarios.seed is not None else 0)
        self.interception = Interception(self.sim, planner, self.spacetime, options, clock)
        self.evasion = Evasion(self.sim, options, rng)
        self.camera = Camera.of(scenarios) if self.sim.flying else None  # the calibrated camera, for `face_throw`
        self.target = None if self.sim.flying else np.asarray(scenarios.target[task], float)

    # ------------------------------------------------------------------ the loop
    def run(self) -> Episode:
        """Algorithm 1 until the catch or the time limit: decide, then plan (UPDATE) or step (EXECUTE)."""
        sim, o = self.sim, self.options
        if self.target is not None:
            q_ik, err = solve_ik(sim.arm.q[None], self.target[None], iterations=60)
            q_goal = q_ik[0] if err[0] <= o.interception.ik_tolerance else None
            self.plan.goal = Goal(self.target, o.planning.goal_tolerance, q_goal)
        while not sim.done:
            view = LoopView(sim, self.plan, self.book, o, self.evasion.threat_at, self.interception.closest_approach)
            decision = decide(view)
            if decision.goal_time is not None:
                self.plan.goal_time = decision.goal_time
            sim.frame_seen()
            fired = decision.fired
            if fired is None:
                sim.advance(1)
                continue
            if fired.reason == Reason.OBSTACLE_NEAR:
                self.book.last_obstacle_replan = sim.t
            k0 = sim.k
            self.replan(fired.reason, fired.blocked_at)
            if sim.k == k0:
                sim.advance(1)  # a decision always costs at least one step of simulated time
        t, q = sim.executed()
        return Episode(t, q, self.calls, sim.caught, sim.motion.blend_count, sim.arm.clipped_steps)

    def replan(self, reason: str, blocked_at: float | None = None) -> None:
        """Algorithm 1's UPDATE: plan for the goal the reason calls for; when that finds nothing and an
        obstacle threatens the arm, escape; never run on into a path blocked close ahead."""
        sim, o = self.sim, self.options
        n_calls = len(self.calls)
        if reason == Reason.BALL_SEEN:
            self.face_throw()
        elif sim.flying and not sim.estimator.ready():
            pass  # nothing to plan for yet: only an escape can help
        elif sim.flying and (self.plan.goal is None or reason != Reason.OBSTACLE_NEAR):
            self.plan_interception(reason, blocked_at)
        elif self.plan.goal is not None:
            result, _ = self.plan_once(self.plan.goal, reason, blocked_at)
            if result is not None and sim.flying:
                self.plan.arrival = self.calls[-1].arrival
        planned = any(c.success for c in self.calls[n_calls:])
        if planned or not len(sim.obstacles) or sim.done:
            return
        if o.safety.evasion and self.evasion.threat_at(o.safety.threat_horizon_s) is not None:
            self.evade(reason)
        if sim.done:
            return
        # Whatever fired, a failed replan must not leave the arm on a path that is about to be blocked: the
        # path-blocked trigger brakes before it plans, but another trigger asked first would skip that.
        if sim.blocked_soon(sim.path_blocked()):
            sim.motion.brake(sim.arm, sim.t)

    # ------------------------------------------------------------------ planning calls
    def plan_once(
        self, goal: Goal | None, reason: str, blocked_at: float | None = None, select: Select | None = None
    ) -> tuple[PlanResult | None, Choice | None]:
        """One timed planning call; the arm moves on meanwhile; switches to the new path if it succeeded.
        Returns the result (None when it failed) and what `select` chose.

        `select` picks the goal inside the timed section (its clock time is paid like the planner's); a
        throw's whole call (the choice, then the plan for the point it chose) keeps one budget,
        `interception.selection_budget_s`.
        """
        sim, o = self.sim, self.options
        t_call = sim.t
        # The new path starts on a simulation step, so a call within its expected latency is joined on time.
        if sim.blocked_soon(blocked_at):
            q_start = sim.motion.brake(sim.arm, t_call)
            t_start = sim.on_step(max(t_call, sim.motion.end))
        else:
            t_start = sim.on_step(t_call + sim.latency())
            q_start = np.clip(sim.motion.reference(t_start), Q_MIN, Q_MAX)
        w0 = self.clock()
        deadline = w0 + o.interception.selection_budget_s
        now = sim.obstacles_now(t_start)
        obstacles = now if self.spacetime else planner_obstacles(now, q_start, sim.world, o.planning)
        choice = None
        if select is not None:
            choice = select(q_start, t_start, obstacles, deadline)
            cand = None if choice is None else choice.candidate
            goal = (
                None
                if cand is None
                else Goal(cand.point, o.planning.goal_tolerance, cand.q, max(0.0, cand.time - t_start))
            )
        elif goal is not None and sim.flying and math.isfinite(self.plan.goal_time):
            goal = dataclasses.replace(goal, hold_s=max(0.0, self.plan.goal_time - t_start))
        if choice is not None and choice.candidate.plan is not None:
            result = PlanResult(True, *choice.candidate.plan, 0.0, 0, str(choice.candidate.route))
        else:
            shared = {"deadline": deadline} if select is not None and self.spacetime else {}
            result = self.planner.plan(q_start, goal, obstacles, **shared) if goal is not None else None
        wall = max(0.0, self.clock() - w0)
        self.book.last_attempt = t_call
        if goal is None:  # nothing to plan for: the selection's time was spent, and is a call of its own
            self.calls.append(
                PlanCall(t_call, wall * 1e3, reason, False, np.full(3, np.nan), math.nan, NO_CHOICE, t_start)
            )
            sim.spend(wall)
            return None, choice
        sim.took(wall, at_least=t_start - t_call)  # the arm runs on until the new plan's start
        ok = bool(result.success) and len(result.q) > 0
        arrival = math.nan
        route = result.reason or "search"
        if ok and not sim.done:
            ok, arrival, route = self._follow(result, t_start, route)
        elif ok:
            arrival = t_start + float(result.t[-1])
        self.calls.append(
            PlanCall(t_call, wall * 1e3, reason, ok, np.asarray(goal.point, float), arrival, route, t_start)
        )
        return (result if ok else None), choice

    def _follow(self, result: PlanResult, t_start: float, route: str) -> tuple[bool, float, str]:
        """Switch the arm onto a planned path that starts at t_start (s): (followed, arrival s, route)."""
        sim = self.sim
        q, t = np.asarray(result.q, float).reshape(-1, 7), np.asarray(result.t, float).reshape(-1)
        keep = np.concatenate([[True], np.diff(t) > 1e-9])  # tolerate repeated time stamps
        path = SampledPath(q[keep], t[keep], t_start, timed=self.spacetime or route == Route.SPACETIME_SEGMENT)
        if len(sim.obstacles):
            hold_until = self.plan.goal_time if sim.flying and math.isfinite(self.plan.goal_time) else -math.inf
            followed = sim.motion.follow(
                path, sim.arm, sim.t, sim.blend_free, lambda p, shift: sim.shift_free(p, shift, hold_until)
            )
        else:
            followed = sim.motion.follow(path, sim.arm, sim.t, None, lambda p, shift: True)
        if not followed:
            return False, math.nan, "every blend onto the new path meets an obstacle"
        self.plan.have_plan = True
        return True, path.end, route

    def face_throw(self) -> None:
        """Before the estimator can answer, head for the point of the catch region nearest the ball as last
        seen (`into_reach` of the back-projected frame: towards the shoulder): the arm turns to the throw
        while its flight is still unknown. A planning call like any other, its IK inside the timed section
        (a choice that finds no point is a `NO_CHOICE` call); no goal is held after it."""
        sim = self.sim
        self.book.faced = sim.last_sight

        def select(q_start, t_start, obstacles, deadline) -> Choice | None:
            point = into_reach(self.camera.back_project(sim.last_sight.z)[None])[0]
            if not in_reach(point):
                return None
            q_ik, err = solve_ik(sim.motion.final()[None], point[None], iterations=40)
            if err[0] > self.options.interception.ik_tolerance:
                return None
            return Choice(Candidate(t_start, point, q_ik[0], 0.0), 0.0)

        self.plan_once(None, Reason.BALL_SEEN, select=select)

    def plan_interception(self, reason: str, blocked_at: float | None = None) -> None:
        """Choose an interception point and plan to it, trying later points when the plan is too slow."""
        sim, o = self.sim, self.options.interception
        tried: set[float] = set()
        duration: float | None = None
        for _ in range(o.attempts):

            def select(q_start, t_start, obstacles, deadline, duration=duration) -> Choice | None:
                held = self.plan.goal
                cands = self.interception.candidates(q_start, t_start, held.q if held is not None else None)
                untried = [c for c in cands if c.time not in tried]
                return self.interception.choose(
                    untried, q_start, t_start, obstacles, held, self.plan.have_plan, deadline, duration
                )

            result, choice = self.plan_once(None, reason, blocked_at, select=select)
            blocked_at = None
            if sim.done or choice is None:
                return
            cand = choice.candidate
            tried.add(cand.time)
            if result is not None:
                self.plan.goal = Goal(cand.point, self.options.planning.goal_tolerance, cand.q)
                self.plan.goal_time = cand.time
                self.plan.arrival = self.calls[-1].arrival
                if self.plan.arrival + o.arrival_margin_s <= cand.time:
                    return
                expected = self.calls[-1].t_start + choice.need
                if self.plan.arrival <= expected + o.retry_slower_s:
                    return  # as slow as the choice knew: no other point is quicker (it ranked them)
                duration = float(result.t[-1])  # slower than assumed (a detour): a point that duration reaches
            reason = Reason.LATER_INTERCEPTION

    def evade(self, reason: str) -> bool:
        """Move out of the way of an approaching obstacle (`Evasion.search`); the search is timed like a
        planning call and the arm keeps its old motion meanwhile. Returns whether an escape was taken."""
        sim = self.sim
        t_call = sim.t
        w0 = self.clock()
        escape = self.evasion.search()
        wall = max(0.0, self.clock() - w0)
        sim.took(wall)
        ok, arrival = False, math.nan
        if escape is not None and not sim.done:
            # The search saw the state at the call; the escape starts from the state now, re-checked.
            arm = sim.arm
            traj = sim.motion.ruckig.to_state(arm.q, arm.v, arm.a, escape.target, np.zeros(7), None)
            if traj is not None and sim.blend_free(traj, sim.t):
                sim.motion.escape(traj, sim.t)
                ok, arrival = True, sim.t + float(traj.duration)
                self.plan.have_plan = False  # plan again from where the escape ends
                self.plan.arrival = math.inf
        point = catch_point((escape.target if escape is not None else sim.arm.q)[None])[0]
        route = str(Route.EVASION) if ok else "no clear escape"
        self.calls.append(PlanCall(t_call, wall * 1e3, reason, ok, point, arrival, route, t_call))
        self.book.last_attempt = t_call
        return ok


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
