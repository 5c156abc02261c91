"""OMPL baseline planners (RRT, RRT*, RRTConnect, BIT*) behind the one `Planner` interface.

The baselines search the 7-D joint space (datasheet limits Q_MIN..Q_MAX) with the exact
mesh `CollisionChecker` of the obstacles as they are at the call, inflated by `margin`.
The 3-D catch-point goal becomes a set of goal configurations by batched IK (several seeds,
kept when within `Goal.tolerance` and collision-free), handed to OMPL as one `GoalStates`.
Motions are validated by a custom `MotionValidator` (`motion_free`): the same configurations as
`CollisionChecker.segment_free` (no joint moves more than `resolution` rad a step), checked
vectorised in chunks, coarse to fine, stopping at the first blocked one. Only exact solutions count;
the final path is re-validated and time-parameterised by `dvi.world.timing`.
`PlanResult.timings` (ms): ik (checker setup + goal IK), solve (OMPL setup + search),
simplify, validate, timing. `expansions`: tree vertices (RRT family) or iterations (BIT*).

Determinism: OMPL has one process-wide seed, settable only before its first RNG exists
(every planner and sampler draws its own seed from it when built). The first `OmplPlanner`
built in a process calls `ompl.util.RNG.setSeed(options.seed)`; later planners cannot
re-seed (`process_seed()` tells which seed is in force). So a given sequence of calls in a
fresh process, with a fixed first seed, gives the same paths every time; repeating a call
inside one process continues the random stream instead. IK seeds come from a numpy
generator seeded by `options.seed` anew every call, so the goal set depends only on the query.

nanobind "leaked instances" warnings at exit: the binding does not expose
`nanobind::set_leak_warnings`, so they cannot be switched off; they appear only when OMPL
objects outlive the interpreter. Every OMPL object here is local to one `plan()` call and
freed before it returns, so this module leaves none behind (BIT*'s PlannerData would keep its
SpaceInformation alive, so BIT* reports `numIterations()` instead).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dvi.errors import InputError
from dvi.planners.base import Goal, PlanCall, PlanResult
from dvi.world.checker import CollisionChecker
from dvi.world.ik import solve_ik
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_MAX, Q_MIN, sample_uniform
from dvi.world.obstacles import Obstacles
from dvi.world.panda import PandaWorld, shared_world
from dvi.world.paths import interpolate

ALGORITHMS = ("rrt", "rrtstar", "rrtconnect", "bitstar")

_PROCESS_SEED: int | None = None


def process_seed() -> int | None:
    """The OMPL global seed in force in this process (None before the first OmplPlanner)."""
    return _PROCESS_SEED


def _seed_ompl_once(seed: int) -> None:
    global _PROCESS_SEED
    if _PROCESS_SEED is None:
        from ompl import util as ou

        ou.setLogLevel(ou.LogLevel.LOG_ERROR)  # library code never prints; OMPL's Info lines are noise
        ou.RNG.setSeed(int(seed))
        _PROCESS_SEED = int(seed)


@dataclass(frozen=True)
class OmplOptions:
    """Options of an OMPL baseline.

    algorithm: one of ALGORITHMS. time_budget_s: wall-clock budget (s) of IK + search +
    simplification: the search gets what IK left, simplification what the search left (at most
    simplify_max_s); the final re-validation and time-parameterisation come on top (typically
    30-100 ms). 0.5 s suits replanning. RRT* and BIT* are anytime planners and use all of it
    (BIT* stops early once its path is provably optimal) unless `stop_at_first`, which sets an
    infinite cost threshold so they return their first exact solution.
    range: extension step (rad, L2 in joint space), 0 = OMPL's
    default (0.2 x space extent); rrt/rrtstar/rrtconnect only. goal_bias: probability of sampling
    the goal (rrt/rrtstar). margin: clearance (m) kept from every obstacle. resolution: largest
    joint step (rad) when checking a motion. simplify: shortcut the path with OMPL's
    PathSimplifier within what is left of the budget (at most simplify_max_s s). ik_seeds: IK
    starts (q_start, Goal.q if given, the rest uniform random). max_goals: goal configurations
    kept (closest to q_start first). seed: OMPL's process seed (see module doc) and IK seeds.
    """

    algorithm: str = "rrtconnect"
    time_budget_s: float = 0.5
    range: float = 0.0
    goal_bias: float = 0.05
    margin: float = 0.01
    resolution: float = 0.01
    simplify: bool = True
    simplify_max_s: float = 0.1
    ik_seeds: int = 16
    max_goals: int = 8
    stop_at_first: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise InputError(f"unknown OMPL algorithm {self.algorithm!r}; valid: {', '.join(ALGORITHMS)}")
        for name in ("time_budget_s", "resolution"):
            if not getattr(self, name) > 0:
                raise InputError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("range", "margin", "simplify_max_s"):
            if getattr(self, name) < 0:
                raise InputError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.goal_bias <= 1.0:
            raise InputError(f"goal_bias must be in [0, 1], got {self.goal_bias}")
        if self.ik_seeds < 1 or self.max_goals < 1:
            raise InputError(f"ik_seeds and max_goals must be >= 1, got {self.ik_seeds}, {self.max_goals}")


def _bisection_order(n: int) -> np.ndarray:
    """Indices 0..n-1 coarse to fine (midpoint first, then quarter points, ...), so a blocked motion is found early."""
    order, seen, step = [], np.zeros(n, dtype=bool), 1
    while len(order) < n:
        step *= 2
        for k in range(1, step, 2):
            i = min(n - 1, (k * n) // step)
            if not seen[i]:
                seen[i] = True
                order.append(i)
        if step > 2 * n:
            order.extend(np.flatnonzero(~seen).tolist())
            break
    return np.array(order, dtype=int)


def motion_free(checker: CollisionChecker, q0: np.ndarray, q1: np.ndarray, resolution: float, chunk: int = 16) -> bool:
    """Same answer as checker.segment_free(q0, q1, resolution), but checked coarse to fine in chunks, stopping
    at the first blocked configuration (exact mesh checks cost ~0.3 ms each, so early exit pays)."""
    q = interpolate(q0, q1, resolution)[1:]  # q0 is a tree vertex, already valid
    q = q[_bisection_order(len(q))]
    return all(checker.configs_free(q[k : k + chunk]).all() for k in range(0, len(q), chunk))


def joint_space():
    """OMPL's state space of the 7 joints within the datasheet limits."""
    from ompl import base as ob

    space = ob.RealVectorStateSpace(7)
    bounds = ob.RealVectorBounds(7)
    for i in range(7):
        bounds.setLow(i, float(Q_MIN[i]))
        bounds.setHigh(i, float(Q_MAX[i]))
    space.setBounds(bounds)
    return space


def _set(state, q: np.ndarray):
    for i in range(7):
        state[i] = float(q[i])
    return state


def _get(state) -> np.ndarray:
    return np.array(state[0:7], dtype=float)


class OmplPlanner:
    """`Planner` running one OMPL geometric planner per call (fresh tree each time).

    `clock` (s) times the call (`plan_ms`) and its budget. OMPL cannot read it: `solve()` ends its search by its
    own wall time, handed the budget left by `clock`.
    """

    spacetime = False  # a joint-space `Planner`: the obstacles as they are handed over

    def __init__(
        self,
        options: OmplOptions = OmplOptions(),
        world: PandaWorld | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.options = options
        self.clock = clock
        self.name = options.algorithm
        # One pybullet client reused by every call's checker, made here so plan_ms excludes loading meshes.
        self._world = world or shared_world()
        _seed_ompl_once(options.seed)

    def goal_configurations(self, q_start: np.ndarray, goal: Goal, checker: CollisionChecker) -> np.ndarray:
        """(G, 7) collision-free IK solutions reaching goal.point within goal.tolerance, nearest q_start first."""
        o = self.options
        rng = np.random.default_rng(o.seed)
        seeds = [q_start[None]]
        if goal.q is not None:
            seeds.append(np.asarray(goal.q, dtype=float).reshape(1, 7))
        n_rand = max(0, o.ik_seeds - sum(len(s) for s in seeds))
        seeds.append(sample_uniform(rng, n_rand))
        q0 = np.concatenate(seeds)
        q, err = solve_ik(q0, np.repeat(np.asarray(goal.point, float).reshape(1, 3), len(q0), axis=0))
        q = q[err <= goal.tolerance]
        if not len(q):
            return q
        q = q[np.argsort(np.abs(q - q_start).max(axis=1), kind="stable")]
        kept: list[np.ndarray] = []  # drop near-duplicates (seeds converging to one solution)
        for qi in q:
            if all(np.abs(qi - k).max() > 0.05 for k in kept):
                kept.append(qi)
        q = np.array(kept)
        q = q[checker.configs_free(q)]
        return q[: o.max_goals]

    def _build_planner(self, si):
        from ompl import geometric as og

        o = self.options
        if o.algorithm == "rrt":
            pl = og.RRT(si)
            pl.setGoalBias(o.goal_bias)
        elif o.algorithm == "rrtstar":
            pl = og.RRTstar(si)
            pl.setGoalBias(o.goal_bias)
        elif o.algorithm == "rrtconnect":
            pl = og.RRTConnect(si)
        else:
            pl = og.BITstar(si)
        if o.range > 0 and o.algorithm != "bitstar":
            pl.setRange(o.range)
        return pl

    def _simplify(self, simplifier, path, budget_s: float) -> np.ndarray:
        """Shortcut `path` in place for up to budget_s s; return the snapshot with the shortest trajectory.

        Vertex reduction only (then subdivide and reduce again, pulling corners in): OMPL's full
        simplify() adds B-spline vertices, and every waypoint is a stop for the rest-to-rest
        time-parameterisation, so extra vertices slow the trajectory down.
        """
        from dvi.world.timing import segment_profiles

        deadline = self.clock() + budget_s
        best = np.array([_get(s) for s in path.getStates()])
        best_s = segment_profiles(best)[2].sum()
        for _ in range(4):
            while self.clock() < deadline and path.getStateCount() > 2:
                if not simplifier.reduceVertices(path, 0, 0, 1.0):
                    break
            snap = np.array([_get(s) for s in path.getStates()])
            if (dur := segment_profiles(snap)[2].sum()) < best_s:
                best, best_s = snap, dur
            if self.clock() >= deadline or path.getStateCount() <= 2:
                break
            path.subdivide()
        return best

    def plan(self, q_start: np.ndarray, goal: Goal, obstacles: Obstacles) -> PlanResult:
        """Plan from q_start (7,) rad to a configuration whose catch point is within goal.tolerance of goal.point."""
        from ompl import base as ob
        from ompl import geometric as og

        from dvi.world.timing import time_parameterize

        o = self.options
        call = PlanCall.begin(self.clock, q_start, goal)
        t0, q_start, timings, ms, fail = call.t0, call.q_start, call.timings, call.ms, call.fail

        checker = CollisionChecker(obstacles.centres, obstacles.radii, margin=o.margin, world=self._world)
        if not checker.config_free(q_start):
            return fail("start configuration is not collision-free")

        # Goal configurations; the start itself when it already reaches the goal.
        if call.at_goal():
            mark = ms()
            q_dense, t_dense = time_parameterize(q_start[None])
            timings["timing"] = ms() - mark
            return PlanResult(True, q_dense, t_dense, ms(), 0, "", timings)
        goals = self.goal_configurations(q_start, goal, checker)
        timings["ik"] = ms()
        if not len(goals):
            return fail("no collision-free IK solution for the goal")

        space = joint_space()
        si = ob.SpaceInformation(space)
        si.setStateValidityChecker(lambda s: bool(checker.config_free(_get(s))))
        resolution = o.resolution

        class SegmentValidator(ob.MotionValidator):
            # Vectorised chunks instead of OMPL's one Python callback per state.
            def checkMotion(self, a, b) -> bool:
                return motion_free(checker, _get(a), _get(b), resolution)

        validator = SegmentValidator(si)
        si.setMotionValidator(validator)
        # Also keep OMPL's own resolution at <= `resolution` rad (L2 step bounds every joint's step).
        si.setStateValidityCheckingResolution(resolution / space.getMaximumExtent())
        si.setup()

        pdef = ob.ProblemDefinition(si)
        pdef.addStartState(_set(si.allocState(), q_start))
        goal_states = ob.GoalStates(si)
        for qg in goals:
            goal_states.addState(_set(si.allocState(), qg))
        pdef.setGoal(goal_states)
        objective = ob.PathLengthOptimizationObjective(si)
        if o.stop_at_first:
            objective.setCostThreshold(ob.Cost(float("inf")))
        pdef.setOptimizationObjective(objective)

        planner = self._build_planner(si)
        planner.setProblemDefinition(pdef)
        planner.setup()
        remaining = o.time_budget_s - (self.clock() - t0)
        if remaining <= 0:
            return fail("time budget spent on IK")
        # OMPL ends its own search by wall time (it cannot read `self.clock`): it gets what is left by ours.
        status = planner.solve(remaining)
        timings["solve"] = ms() - timings["ik"]
        if o.algorithm == "bitstar":
            # BIT*'s PlannerData keeps its SpaceInformation alive past the call (a nanobind leak at exit).
            expansions = int(planner.numIterations())
        else:
            data = ob.PlannerData(si)
            planner.getPlannerData(data)
            expansions = int(data.numVertices())  # tree vertices
        if status.getStatus() != ob.PlannerStatus.PlannerStatusType.EXACT_SOLUTION or not pdef.hasExactSolution():
            return fail(f"no exact solution within {o.time_budget_s:g} s ({status.asString()})", expansions)

        path = pdef.getSolutionPath()
        raw = np.array([_get(s) for s in path.getStates()])
        waypoints = raw
        mark = ms()
        remaining = min(o.simplify_max_s, o.time_budget_s - (self.clock() - t0))
        if o.simplify and remaining > 0 and len(raw) > 2:
            waypoints = self._simplify(og.PathSimplifier(si, goal_states), path, remaining)
        timings["simplify"] = ms() - mark

        # Never return a colliding path, and the end must reach the goal.
        mark = ms()
        ok = checker.first_blocked_segment(waypoints, resolution) < 0
        if not ok and waypoints is not raw:
            waypoints = raw
            ok = checker.first_blocked_segment(waypoints, resolution) < 0
        timings["validate"] = ms() - mark
        if not ok:
            return fail("planned path failed re-validation", expansions)
        if np.linalg.norm(catch_point(waypoints[-1:])[0] - goal.point) > goal.tolerance:
            return fail("planned path does not end at the goal", expansions)

        mark = ms()
        q_dense, t_dense = time_parameterize(waypoints, checker=checker, resolution=resolution)
        timings["timing"] = ms() - mark
        return PlanResult(True, q_dense, t_dense, ms(), expansions, "", timings)
