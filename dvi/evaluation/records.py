"""What one closed-loop episode contributes to its method's arrays (written by `run`, kept by `resume`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class EpisodeRecord:
    """Everything one episode contributes to its method's arrays."""

    task: int
    success: bool
    collided: bool
    catch_time: float
    min_clearance: float
    closest: float
    t: np.ndarray
    q: np.ndarray
    plan_ms: np.ndarray
    plan_t: np.ndarray
    plan_reason: list[str]
    plan_success: np.ndarray
    failure_reason: str
    recheck_success: bool
    recheck_reason: str
    wall_s: float
    crashed: bool = False
    judge_success: bool = False
    plan_route: list[str] = field(default_factory=list)
    failure_class: str = ""
    plan_goal: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (R, 3) m, what each call aimed at
    host: str = ""  # where the episode ran: host name,
    cpu: str = ""  # CPU model,
    cpus: int = 0  # and the CPUs its worker could use (dvi.executor.host_info)
