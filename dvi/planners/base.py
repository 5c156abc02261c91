"""The one shape every planner has: options dataclass + `plan(q_start, goal, obstacles) -> PlanResult`
(obstacles: `dvi.world.obstacles.Obstacles`).

`evaluate` and the control loop loop over planners without special cases, so a new
planner only has to implement `Planner` (see docs/design.md, "to add a planner"); one that times its
motions among moving obstacles implements `SpaceTimePlanner`, which the control loop also screens
interception candidates with.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Protocol, runtime_checkable

import numpy as np

from dvi.errors import InputError
from dvi.world.ik import solve_ik
from dvi.world.kinematics import catch_point
from dvi.world.obstacles import Obstacles


@dataclass(frozen=True)
class Goal:
    """Where the catch point must go: `point` (3,) m, reached within `tolerance` m.

    `q` (7,) rad optionally names a goal configuration (then `point` is its catch point). `hold_s` (s after
    the plan's start): a space-time planner keeps the goal configuration clear of the moving obstacles
    until then (when the ball arrives); 0 = only on arrival.
    """

    point: np.ndarray
    tolerance: float = 0.01
    q: np.ndarray | None = None
    hold_s: float = 0.0


class Route(StrEnum):
    """What answered a planning call (stored as text in evaluation files and counted by the report)."""

    DIRECT = "direct segment"  # one straight joint-space segment, free as it is
    WAIT_DIRECT = "wait, then straight"  # the straight segment after a wait for the obstacles to pass
    OTHER_IK = "straight to another IK solution"  # the straight segment (timed, waits) to another goal configuration
    SPACETIME_SEGMENT = "space-time segment"  # the control loop's own timed straight segment
    SPACETIME_DETOUR = "space-time detour"  # two straight segments through one graph node, timed among them
    SPACETIME_SEARCH = "space-time search"  # a graph route timed among the moving obstacles
    SEARCH = "search"  # the planner's own search among the obstacles as handed over
    EVASION = "evasion"  # the control loop's escape from an approaching obstacle
    ALREADY = "already at the goal"


@dataclass
class PlanResult:
    """A planned path: waypoints `q` (K, 7) rad joined by straight joint-space segments, times `t` (K,) s
    from the start of execution (time-parameterised within the datasheet speed and acceleration limits).

    `plan_ms` is real wall time of the whole call; `timings` splits it (ms) by phase;
    `expansions` counts search expansions (nodes popped / planner iterations).
    """

    success: bool
    q: np.ndarray
    t: np.ndarray
    plan_ms: float
    expansions: int = 0
    reason: str = ""
    timings: dict[str, float] = field(default_factory=dict)

    @staticmethod
    def failure(q_start: np.ndarray, plan_ms: float, reason: str, **kw) -> PlanResult:
        q = np.asarray(q_start, dtype=float).reshape(1, 7)
        return PlanResult(False, q, np.zeros(1), plan_ms, reason=reason, **kw)


@dataclass
class PlanCall:
    """What every planning call sets up first: its start time on the planner's clock, the validated start
    q_start (7,) rad and goal point (3,) m, and the `timings` (ms) it fills; `fail` and `already` build its
    answers with the call's time so far."""

    clock: Callable[[], float]
    goal: Goal
    q_start: np.ndarray
    point: np.ndarray
    t0: float
    timings: dict[str, float]

    @staticmethod
    def begin(clock: Callable[[], float], q_start: np.ndarray, goal: Goal, timings: tuple[str, ...] = ()) -> PlanCall:
        """Start timing a call (timings named here start at 0 ms); an `InputError` for a start that is not 7
        finite angles or a goal point that is not 3 finite coordinates."""
        t0 = clock()
        q = np.asarray(q_start, dtype=float).reshape(-1)
        point = np.asarray(goal.point, dtype=float).reshape(-1)
        if q.shape != (7,) or point.shape != (3,) or not (np.all(np.isfinite(q)) and np.all(np.isfinite(point))):
            raise InputError(
                f"q_start must be 7 finite angles and the goal 3 finite coordinates, got {q.shape}, {point.shape}"
            )
        return PlanCall(clock, goal, q, point, t0, dict.fromkeys(timings, 0.0))

    def ms(self, since: float | None = None) -> float:
        """Milliseconds by the clock since `since` (a clock value; default the call's start)."""
        return (self.clock() - (self.t0 if since is None else since)) * 1e3

    def at_goal(self) -> bool:
        """Whether the start's catch point already lies within the goal's tolerance."""
        return bool(np.linalg.norm(catch_point(self.q_start[None])[0] - self.point) <= self.goal.tolerance)

    def fail(self, reason: str, expansions: int = 0) -> PlanResult:
        """`PlanResult.failure` at the start, timed to now, with the call's timings."""
        return PlanResult.failure(self.q_start, self.ms(), reason, expansions=expansions, timings=self.timings)

    def already(self, reason: str = Route.ALREADY) -> PlanResult:
        """The answer of a start already at the goal: the start alone, at t = 0."""
        return PlanResult(True, self.q_start[None].copy(), np.zeros(1), self.ms(), 0, str(reason), self.timings)

    def goal_ik(self, seed: np.ndarray, iterations: int) -> np.ndarray | None:
        """A configuration (7,) rad whose catch point is within half the goal's tolerance, by damped least
        squares from seed (7,); None when IK misses."""
        tol = float(self.goal.tolerance)
        q, err = solve_ik(
            np.asarray(seed, dtype=float).reshape(1, 7),
            self.point[None],
            iterations=iterations,
            tolerance=min(1e-4, tol / 10),
        )
        return q[0] if err[0] <= 0.5 * tol else None


@runtime_checkable
class Planner(Protocol):
    """Plans a collision-free joint-space path that brings the catch point to `goal`.

    `clock() -> s` is the one clock of the planner: `PlanResult.plan_ms`, its `timings` and every budget
    are measured on it (default `time.perf_counter`; a frozen clock never spends a budget).
    `spacetime` is False: the planner takes the obstacles as they are (the loop sweeps them for it).
    """

    name: str
    clock: Callable[[], float]
    spacetime: bool

    def plan(self, q_start: np.ndarray, goal: Goal, obstacles: Obstacles) -> PlanResult:
        """A path from q_start (7,) rad to `goal` among `obstacles`, or `PlanResult.failure` with the reason."""
        ...


@runtime_checkable
class SpaceTimePlanner(Planner, Protocol):
    """A `Planner` that times its motions among moving obstacles itself (`spacetime` is True).

    It takes the obstacles as they are at the plan's start (time 0), with their velocities, and returns
    timed paths (waits included). Times such as `hold_s` and `before` are s after the plan's start; a
    `deadline` is a value of the planner's `clock` after which no further (optional) work is begun.
    The screening methods return a `TimedRoute`-like answer (`arrival` s, `waited` s, `trajectory()`
    -> (q (T, 7) rad, t (T,) s)) or None; answers are kept for the last (q_start, obstacles).
    """

    def plan(self, q_start: np.ndarray, goal: Goal, obstacles: Obstacles, deadline: float = math.inf) -> PlanResult:
        """`Planner.plan`; `deadline` (a `clock` value) ends the call sooner than the planner's own budget."""
        ...

    def straight(self, q_start: np.ndarray, q_goal: np.ndarray, obstacles: Obstacles, hold_s: float = 0.0):
        """The straight segment q_start (7,) -> q_goal (7,) rad, timed with a wait where needed, the goal held
        clear until hold_s s; None when blocked."""
        ...

    def soonest_straight(
        self,
        q_start: np.ndarray,
        configs: np.ndarray,
        obstacles: Obstacles,
        hold_s: float,
        before: float = math.inf,
        deadline: float = math.inf,
    ):
        """The timed straight segment to whichever of configs (K, 7) rad arrives soonest, before `before` s;
        None when none does. No further mesh check is begun after `deadline` (a `clock` value)."""
        ...

    def alternatives(self, q_start: np.ndarray, points: np.ndarray) -> list[np.ndarray]:
        """Per point of points (P, 3) m, other IK solutions (K, 7) rad near q_start (K may be 0)."""
        ...

    def time_ahead(
        self, q_start: np.ndarray, targets: np.ndarray, obstacles: Obstacles, hold_s: float | np.ndarray
    ) -> None:
        """Time the straight segments to targets (K, 7) rad (held to hold_s, one or (K,) s) in one batch now,
        for the `straight` calls that follow."""
        ...
