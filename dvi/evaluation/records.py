"""What one closed-loop episode contributes to its method's arrays (made by `episode_runner`, kept by `resume`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dvi.planners.base import Route


@dataclass(frozen=True)
class PlanCalls:
    """The planning calls of one episode, in order (R calls)."""

    t: np.ndarray  # (R,) s, simulated time of the call; NaN where not stored
    reason: tuple[str, ...]  # why the loop replanned ("" where not stored)
    route: tuple[str, ...]  # what answered ("direct segment", "search", ...; "" where not stored)
    success: np.ndarray  # (R,) bool
    goal: np.ndarray  # (R, 3) m, the point the plan aimed at; NaN where not stored
    wall_ms: np.ndarray  # (R,) ms

    def __len__(self) -> int:
        return len(self.t)

    @classmethod
    def of(cls, calls: Sequence) -> PlanCalls:
        """The calls of `dvi.control.loop.run_episode`'s episode (its `PlanCall`s)."""
        return cls(
            t=np.array([c.t for c in calls], float),
            reason=tuple(str(c.reason) for c in calls),
            route=tuple(str(c.route) for c in calls),
            success=np.array([c.success for c in calls], bool),
            goal=np.array([c.goal for c in calls], float).reshape(-1, 3),
            wall_ms=np.array([c.wall_ms for c in calls], float),
        )

    @classmethod
    def empty(cls) -> PlanCalls:
        return cls(np.zeros(0), (), (), np.zeros(0, bool), np.zeros((0, 3)), np.zeros(0))

    def label(self, k: int) -> str:
        """'target moved -> search' (reason and route of call k, whichever are stored)."""
        parts = [p for p in (self.reason[k], self.route[k]) if p]
        text = " -> ".join(parts) if parts else "planning call"
        return text if self.success[k] else f"{text} (failed)"


@dataclass(kw_only=True)
class EpisodeRecord:
    """Everything one episode contributes to its method's arrays."""

    task: int
    success: bool  # judged a success and (when re-checked) confirmed
    collided: bool
    catch_time: float  # s, NaN if never
    min_clearance: float  # m
    closest: float  # m, closest catch-point approach
    t: np.ndarray  # (T,) s
    q: np.ndarray  # (T, 7) rad
    calls: PlanCalls
    failure_reason: str  # "" on success
    failure_class: str  # one of dvi.evaluation.records.FAILURE_CLASSES, "" on success
    recheck_success: bool
    recheck_reason: str
    judge_success: bool
    wall_s: float  # s of wall time the episode took
    crashed: bool = False
    host: str = ""  # where the episode ran: host name,
    cpu: str = ""  # CPU model,
    cpus: int = 0  # and the CPUs its worker could use (dvi.executor.host_info)


FAILURE_CLASSES = (
    "too slow",
    "no path",
    "goal occupied",
    "hit while moving",
    "hit while standing",
    "hit while evading",
    "limits or self-collision",
    "crashed",
)
#: Joint speed (rad/s) below which an arm that is hit counts as standing.
STANDING_SPEED = 0.05


def failure_class(verdict, t: np.ndarray, q: np.ndarray, calls) -> str:
    """Why an episode failed, as one of FAILURE_CLASSES ("" on success).

    Hits: standing when no joint moved faster than STANDING_SPEED at the contact, evading when an escape
    (route "evasion") was under way. Misses without contact: "goal occupied" when the last failed planning
    call found the goal configuration occupied, "no path" when no call to the goal ever succeeded, else
    "too slow" (a plan was followed but did not get there in time).
    """
    if verdict.success:
        return ""
    if verdict.collided:
        k = int(np.clip(np.searchsorted(t, verdict.hit_time), 1, len(t) - 1))
        speed = float(np.abs((q[k] - q[k - 1]) / (t[k] - t[k - 1])).max()) if len(t) > 1 else 0.0
        for c in calls:
            if c.route == Route.EVASION and c.success and c.t_start <= verdict.hit_time <= c.arrival + 1e-9:
                return "hit while evading"
        return "hit while standing" if speed < STANDING_SPEED else "hit while moving"
    if verdict.self_collided or not verdict.limits_ok:
        return "limits or self-collision"
    failed = [c for c in calls if not c.success]
    if failed and "occupied" in failed[-1].route:
        return "goal occupied"
    if not any(c.success and c.route != Route.EVASION for c in calls):
        return "no path"
    return "too slow"
