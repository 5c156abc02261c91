"""The one shape every planner has: options dataclass + `plan(q_start, goal, obstacles) -> PlanResult`
(obstacles: `dvi.world.obstacles.Obstacles`).

`evaluate` and the control loop loop over planners without special cases, so a new
planner only has to implement `Planner` (see docs/design.md, "to add a planner").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Protocol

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


class Planner(Protocol):
    """Plans a collision-free joint-space path that brings the catch point to `goal`."""

    name: str

    def plan(self, q_start: np.ndarray, goal: Goal, obstacles: Obstacles) -> PlanResult: ...
