"""`rrtconnect-st`: OMPL's RRTConnect in space-time, the OMPL peer of `SpaceTimeGraphPlanner`.

The state is (q, t): the 7 joints and time, on OMPL's `SpaceTimeStateSpace`. A motion (q_a, t_a) ->
(q_b, t_b) is valid when t_b > t_a and the straight rest-to-rest move q_a -> q_b (the synchronised
trapezoid, within the datasheet speed and acceleration limits) fits in t_b - t_a; it is run from t_a and
the arm waits at q_b until t_b. Each such timed motion is checked against the obstacles that do not move
(sphere model, `static_margin`) and against where the moving ones will be at every sample, with the margin
of `SpaceTimeOptions` (constant-velocity prediction, growing with the look-ahead) -- the same check as
`time_route`. So every solution is executable as is, rest to rest, within the limits.

The goal is in space (the IK solutions of the goal point) at a set of arrival times: for a throw, the
ball's arrival (`Goal.hold_s`: the arm then waits at the goal until the ball comes), else multiples of
the straight move's own duration. Like OMPL's `demos/SpaceTimePlanning.cpp` (which uses ST-RRT*, absent
from the 2.0.1 wheel), the arrival time is the planner's to choose among those. The straight segment
with a wait (`time_route`) is tried first, as for every space-time planner.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dvi.planners.base import Goal, PlanCall, PlanResult, Route
from dvi.planners.ompl_planners import OmplOptions, OmplPlanner, _seed_ompl_once, joint_space
from dvi.planners.spacetime import STATIC_MARGIN, SpaceTimeBase
from dvi.planners.timed import SpaceTimeOptions, TimedRoute, departures_clear, start_caps
from dvi.world.fast import sphere_world
from dvi.world.limits import V_MAX
from dvi.world.obstacles import Obstacles
from dvi.world.panda import PandaWorld, shared_world
from dvi.world.timing import straight_samples, trajectory_duration

#: Arrival times tried for a goal without a ball, as multiples of the straight move's duration.
ARRIVAL_FACTORS = (1.0, 1.3, 1.7, 2.2, 3.0, 4.0)


@dataclass(frozen=True)
class OmplSpaceTimeOptions:
    """ompl: the OMPL options (budget, IK seeds, seed; the algorithm is RRTConnect); timing: the space-time
    check; static_margin: clearance (m, sphere model) from obstacles that do not move; range: RRTConnect's
    extension step (space-time distance)."""

    ompl: OmplOptions = OmplOptions(algorithm="rrtconnect")
    timing: SpaceTimeOptions = SpaceTimeOptions()
    static_margin: float = STATIC_MARGIN
    range: float = 1.0


class OmplSpaceTimePlanner(SpaceTimeBase):
    """`Planner` (space-time): RRTConnect over (q, t) among moving spheres; see the module docstring.

    `clock` (s) times the call and its budget (`deadline` is a value of it). OMPL cannot read it: `solve()`
    ends its search by its own wall time, handed the budget left by `clock`.
    """

    def __init__(
        self,
        options: OmplSpaceTimeOptions = OmplSpaceTimeOptions(),
        world: PandaWorld | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ):
        self.options = options
        self.name = "rrtconnect-st"
        self.world = world or shared_world()
        self._ik = OmplPlanner(options.ompl, self.world, clock)  # its goal_configurations(); seeds OMPL once
        _seed_ompl_once(options.ompl.seed)
        super().__init__(options.timing, options.static_margin, self.world, clock=clock)

    def plan(self, q_start: np.ndarray, goal: Goal, obstacles: Obstacles, deadline: float = np.inf) -> PlanResult:
        """`Planner.plan`; `deadline` (a `self.clock` value) ends the search sooner than the OMPL budget."""
        from ompl import base as ob
        from ompl import geometric as og

        call = PlanCall.begin(self.clock, q_start, goal)
        t0, q_start, timings, ms, fail = call.t0, call.q_start, call.timings, call.ms, call.fail
        o = self.options

        checker, _ = self._static_checker(obstacles)
        if not checker.config_free(q_start):
            return fail("the start configuration is outside the joint limits or touches a static obstacle")
        goals = self._ik.goal_configurations(q_start, goal, checker)
        timings["ik"] = ms()
        if not len(goals):
            return fail("no collision-free IK solution for the goal")
        floor = min(trajectory_duration(np.vstack([q_start, g])) for g in goals)
        straight = self.straight(q_start, goals[0], obstacles, goal.hold_s)
        timings["straight"] = ms() - timings["ik"]
        if straight is not None and straight.arrival <= max(floor + 0.05, goal.hold_s - 0.05):
            return self.result(straight, Route.DIRECT if straight.waited == 0 else Route.WAIT_DIRECT, t0, timings)

        standing, mov = obstacles.split()
        still = self._checker(standing.centres, standing.radii, margin=o.static_margin, world=self.world, exact=False)
        horizon = o.timing.horizon
        space = joint_space()
        # vMax bounds the Euclidean joint speed: the fastest straight motion has |dq|/dt <= |V_MAX|.
        st = ob.SpaceTimeStateSpace(space, float(np.linalg.norm(V_MAX)), 0.5)
        st.setTimeBounds(0.0, horizon)
        si = ob.SpaceInformation(st)
        timing = o.timing

        def q_of(s) -> np.ndarray:
            return np.array(s[0][0:7], dtype=float)

        cap = start_caps(q_start, mov, timing)  # a start inside the margin may leave, not come closer

        def is_start(q: np.ndarray, t: float) -> bool:
            return t <= 1e-9 and bool(np.abs(q - q_start).max() < 1e-9)

        def config_ok(q: np.ndarray, t: float) -> bool:
            if is_start(q, t):
                return True  # checked on the meshes above
            if not still.config_free(q):
                return False
            return bool(departures_clear(sphere_world(q[None]), np.zeros(1), np.array([t]), mov, timing)[0])

        si.setStateValidityChecker(lambda s: config_ok(q_of(s), float(s[1].position)))

        class TimedMotion(ob.MotionValidator):
            def checkMotion(self, a, b) -> bool:
                qa, qb, ta, tb = q_of(a), q_of(b), float(a[1].position), float(b[1].position)
                if is_start(qa, ta):  # leaving the start: the meshes for the static obstacles, the start's caps
                    return timed_motion_free(qa, qb, ta, tb, checker, mov, timing, cap)
                return timed_motion_free(qa, qb, ta, tb, still, mov, timing)

        si.setMotionValidator(TimedMotion(si))
        si.setup()
        pdef = ob.ProblemDefinition(si)
        start = si.allocState()
        for i in range(7):
            start[0][i] = float(q_start[i])
        start[1].position = 0.0
        pdef.addStartState(start)
        goal_states = ob.GoalStates(si)
        arrivals = [goal.hold_s] if goal.hold_s > 0 else [f * floor for f in ARRIVAL_FACTORS]
        for qg in goals:
            for t_arr in arrivals:
                if trajectory_duration(np.vstack([q_start, qg])) <= t_arr <= horizon and config_ok(qg, t_arr):
                    s = si.allocState()
                    for i in range(7):
                        s[0][i] = float(qg[i])
                    s[1].position = float(t_arr)
                    goal_states.addState(s)
        if goal_states.getStateCount() == 0:
            return fail("no goal configuration is clear at any arrival time")
        pdef.setGoal(goal_states)
        planner = og.RRTConnect(si)
        planner.setRange(o.range)  # else OMPL reports "range detected to be inf" on a space-time space
        planner.setProblemDefinition(pdef)
        planner.setup()
        remaining = min(o.ompl.time_budget_s - (self.clock() - t0), deadline - self.clock())
        if remaining <= 0:
            return fail("time budget spent before the search")
        # OMPL ends its own search by wall time (it cannot read `self.clock`): it gets what is left by ours.
        status = planner.solve(remaining)
        timings["solve"] = ms() - timings["ik"] - timings["straight"]
        if status.getStatus() != ob.PlannerStatus.PlannerStatusType.EXACT_SOLUTION or not pdef.hasExactSolution():
            if straight is not None:  # late, but the best there is
                return self.result(straight, Route.WAIT_DIRECT, t0, timings)
            return fail(f"no exact space-time solution within {o.ompl.time_budget_s:g} s ({status.asString()})")
        states = pdef.getSolutionPath().getStates()
        waypoints = np.array([q_of(s) for s in states])
        times = np.array([float(s[1].position) for s in states])
        # Each motion: straight rest-to-rest from its start time, then a wait at its end until the next state.
        durations = np.array([trajectory_duration(waypoints[k : k + 2]) for k in range(len(waypoints) - 1)])
        timed = TimedRoute(waypoints, times[:-1], np.concatenate([[0.0], times[:-1] + durations]), float(times[-1]))
        if straight is not None and straight.arrival <= timed.arrival:
            return self.result(straight, Route.WAIT_DIRECT, t0, timings)
        return self.result(timed, Route.SPACETIME_SEARCH, t0, timings)


def timed_motion_free(
    qa: np.ndarray,
    qb: np.ndarray,
    ta: float,
    tb: float,
    still,
    moving: Obstacles,
    timing: SpaceTimeOptions,
    cap: np.ndarray | None = None,
) -> bool:
    """The straight rest-to-rest move qa -> qb from time ta, then a wait at qb until tb: fits (tb - ta >= its
    duration), clear of the static obstacles (`still`, a CollisionChecker) and of the moving ones in time."""
    if not tb > ta:
        return False
    u, q = straight_samples(qa, qb, timing.resolution, timing.sample_dt)
    if u[-1] > tb - ta + 1e-9:
        return False
    if not still.configs_free(q).all():
        return False
    wait = np.arange(ta + u[-1], tb + 1e-9, timing.rest_dt)
    qs = np.vstack([q, np.repeat(qb[None], len(wait), axis=0)])
    ts = np.concatenate([ta + u, wait])
    return bool(departures_clear(sphere_world(qs), ts, np.zeros(1), moving, timing, cap)[0])
