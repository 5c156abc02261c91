"""What an episode executed: the arm's motion at every step and every planning call (the loop's record)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class PlanCall:
    """One planning call of an episode."""

    t: float  # simulated time of the call, s
    wall_ms: float  # the loop's clock time of the whole call, ms
    reason: str
    success: bool
    goal: np.ndarray  # (3,) m
    arrival: float  # s, when the new path ends (NaN if it failed)
    route: str = ""  # what answered: "direct segment", "search" (the planner's own search) or why it failed
    t_start: float = math.nan  # s, when the new path starts (the state the plan was made from)


@dataclass
class Episode:
    """What one episode executed: t (T,) s, q (T, 7) rad at every step, and its planning calls."""

    t: np.ndarray
    q: np.ndarray
    calls: list[PlanCall] = field(default_factory=list)
    caught: bool = False
    blends: int = 0
    clipped_steps: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def plan_ms(self) -> np.ndarray:
        return np.array([c.wall_ms for c in self.calls], dtype=float)
