"""The controller's own state, in two typed parts, each owned by `Controller` alone.

The simulation's state (the arm, its motion, the clock of the episode, the frames) is `Simulation`'s;
the parts of the loop (`triggers`, `interception`, `evasion`) read these and return decisions, and the
controller applies them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dvi.planners.base import Goal


@dataclass
class PlanState:
    """The goal and the plan being followed.

    goal: where the catch point must go (None: no goal yet); goal_time: s, when the ball is predicted at
    the goal (throws; inf otherwise); arrival: s, when the plan followed reaches the goal (inf: unknown);
    have_plan: a plan to the goal was followed (an escape or a failed replan clears it only where said).
    """

    goal: Goal | None = None
    goal_time: float = math.inf
    arrival: float = math.inf
    have_plan: bool = False


@dataclass
class ReplanBook:
    """When the loop last acted (simulated s): the last planning call or escape (`last_attempt`), the last
    call the lambda_obs trigger made (`last_obstacle_replan`), and the camera frame the arm last turned to
    face (`faced`; None: none yet)."""

    last_attempt: float = -math.inf
    last_obstacle_replan: float = -math.inf
    faced: object = None
