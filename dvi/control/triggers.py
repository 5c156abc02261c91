"""Replan triggers: Algorithm 1's test, one small object per reason to replan.

The controller asks `TRIGGERS` in order; the first that fires names the reason (and, for a blocked
path, where it is blocked). A trigger may also hold the decision (`HOLD`): nothing later is asked and
the arm executes its motion (e.g. a throw before the estimator is ready). Each trigger lists the
`ControlOptions` it reads. Reasons are stored as text in evaluation files (`plan_reason`).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class Reason(StrEnum):
    """Why a planning call was made."""

    START = "start"
    BALL_SEEN = "ball seen"
    FIRST_ESTIMATE = "first estimate"
    TARGET_MOVED = "target moved"
    INTERCEPTION_MISSED = "interception missed"
    PLAN_LATE = "plan late"
    LATER_INTERCEPTION = "later interception"
    RESUME = "resume after stop"
    OBSTACLE_NEAR = "obstacle near"
    PATH_BLOCKED = "path blocked"
    OBSTACLE_APPROACHING = "obstacle approaching"


@dataclass(frozen=True)
class Fired:
    reason: Reason
    blocked_at: float | None = None  # s, where the current path is blocked (path blocked only)


HOLD = object()  # a trigger's answer: execute, ask no later trigger


def _retry_ok(c) -> bool:
    return c.t - c.last_attempt >= c.o.retry_s


class ObstacleApproaching:
    """The arm stands (or will within the horizon) where an obstacle is predicted to come within
    threat_margin over threat_horizon_s: plan again, and evade if that fails. Asked first, so the arm never
    waits in an obstacle's way for the first estimate. Options: evasion, threat_horizon_s, threat_margin,
    block_check_every, retry_s."""

    def __call__(self, c):
        o = c.o
        if not (len(c.obstacles) and o.evasion and c.k % o.block_check_every == 0 and _retry_ok(c)):
            return None
        if c.motion.end <= c.t + o.threat_horizon_s and c.future_contact(o.threat_horizon_s) is not None:
            return Fired(Reason.OBSTACLE_APPROACHING)
        return None


class BallSeen:
    """A throw's valid camera frame that the arm has not faced yet, while the estimator cannot answer: turn
    to face the ball as seen (`Controller.face_throw`). Options: face_throw."""

    def __call__(self, c):
        if (
            c.flying
            and c.o.face_throw
            and c.last_sight is not None
            and c.last_sight is not c.faced
            and not c.est.ready()
        ):
            return Fired(Reason.BALL_SEEN)
        return None


class FirstGoal:
    """No goal yet: a static task plans once it starts (`start`); a throw waits for the estimator, then
    plans (`first estimate`); both retry every retry_s after a failure. Options: retry_s."""

    def __call__(self, c):
        if c.flying:
            if not c.est.ready():
                return HOLD
            if c.goal is None:  # each new frame is a new prediction, which may now pass within reach
                return Fired(Reason.FIRST_ESTIMATE) if _retry_ok(c) or c.new_frame else HOLD
            return None
        if not c.have_plan:
            return Fired(Reason.START) if _retry_ok(c) else HOLD
        return None


class TargetMoved:
    """A new frame moved the predicted flight more than max(lambda_obj, lambda_obj_rate x time to go) from
    the goal point: the distance to the whole predicted path (the arm waits on the ball's path), whose
    nearest time becomes the interception time. Options: lambda_obj, lambda_obj_rate, path_step_s."""

    def __call__(self, c):
        o = c.o
        if not (c.flying and c.new_frame):
            return None
        gap, c.goal_time = c.closest_approach(c.goal.point)
        if gap > max(o.lambda_obj, o.lambda_obj_rate * (c.goal_time - c.t)):
            return Fired(Reason.TARGET_MOVED)
        return None


class InterceptionMissed:
    """The interception time passed (by two candidate steps) without a catch. Options: candidate_step_s,
    retry_s."""

    def __call__(self, c):
        if c.flying and c.t > c.goal_time + 2 * c.o.candidate_step_s and _retry_ok(c):
            return Fired(Reason.INTERCEPTION_MISSED)
        return None


class PlanLate:
    """The current plan arrives later than arrival_margin_s before the ball. Options: arrival_margin_s,
    retry_s."""

    def __call__(self, c):
        if c.flying and c.arrival + c.o.arrival_margin_s > c.goal_time and _retry_ok(c):
            return Fired(Reason.PLAN_LATE)
        return None


class ResumeAfterStop:
    """The arm braked for a blocked path and the replan failed: try again. Options: retry_s."""

    def __call__(self, c):
        if c.motion.path is None and c.goal is not None and c.have_plan and _retry_ok(c):
            return Fired(Reason.RESUME)
        return None


class ObstacleNear:
    """The GJK robot-obstacle distance (python-fcl) fell below lambda_obs, at most every
    obstacle_cooldown_s (the paper's lambda_obs trigger). Options: lambda_obs, obstacle_cooldown_s."""

    def __call__(self, c):
        o = c.o
        if not len(c.obstacles) or c.t - c.last_obstacle_replan < o.obstacle_cooldown_s:
            return None
        now = c.obstacles_now(c.t)
        if c.fcl.distance(c.arm.q, now.centres, now.radii) < o.lambda_obs:
            c.last_obstacle_replan = c.t
            return Fired(Reason.OBSTACLE_NEAR)
        return None


class PathBlocked:
    """The rest of the path (and its blend) comes within contact_margin of an obstacle extrapolated to when
    the arm gets there (up to block_horizon_s ahead), checked every block_check_every steps. Options:
    block_check_every, block_resolution, block_horizon_s, contact_margin."""

    def __call__(self, c):
        o = c.o
        if not len(c.obstacles) or c.k % o.block_check_every != 0:
            return None
        blocked = c.path_blocked()
        if blocked is not None and c.t - c.last_attempt >= min(o.retry_s, 0.05):
            return Fired(Reason.PATH_BLOCKED, blocked)
        return None


#: The order in which the controller asks the triggers.
TRIGGERS = (
    ObstacleApproaching(),
    BallSeen(),
    FirstGoal(),
    TargetMoved(),
    InterceptionMissed(),
    PlanLate(),
    ResumeAfterStop(),
    ObstacleNear(),
    PathBlocked(),
)


def decide(controller) -> Fired | None:
    """The first trigger that fires, or None (execute)."""
    for trigger in TRIGGERS:
        answer = trigger(controller)
        if answer is HOLD:
            return None
        if answer is not None:
            return answer
    return None
