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
