"""Replan triggers: Algorithm 1's test, one small object per reason to replan.

`decide(view)` asks `TRIGGERS` in order and returns a `Decision`; it changes nothing. The first trigger
that fires names the reason (and, for a blocked path, where it is blocked). A trigger may also hold the
decision (`HOLD`): nothing later is asked and the arm executes its motion (e.g. a throw before the
estimator is ready). `TargetMoved` re-estimates the interception time at every new frame, fired or not:
the triggers after it read the new time, and the controller adopts it (`Decision.goal_time`). Each
trigger lists the options it reads. Reasons are stored as text in evaluation files (`plan_reason`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from enum import StrEnum

from dvi.control.options import ControlOptions
from dvi.control.simulation import Simulation
from dvi.control.state import PlanState, ReplanBook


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


@dataclass(frozen=True)
class Retimed:
    """A trigger's answer that changes the interception time the later triggers read (s), fired or not."""

    goal_time: float
    fired: Fired | None = None


@dataclass(frozen=True)
class Decision:
    """What `decide` found: the trigger that fired (None: execute), and the interception time (s) a new frame
    re-estimated (None: unchanged)."""

    fired: Fired | None
    goal_time: float | None = None


@dataclass(frozen=True)
class LoopView:
    """What the triggers read: the simulation, the plan and the replan bookkeeping (not to be changed by
    them), the options, and the loop's predictions (`threat_at(horizon) -> s | None`, the first threat on
    the reference within `horizon` s; `closest_approach(point) -> (gap m, time s)` on the predicted flight)."""

    sim: Simulation
    plan: PlanState
    book: ReplanBook
    options: ControlOptions
    threat_at: object
    closest_approach: object

    @property
    def retry_ok(self) -> bool:
        return self.sim.t - self.book.last_attempt >= self.options.replan.retry_s


HOLD = object()  # a trigger's answer: execute, ask no later trigger


class ObstacleApproaching:
    """The arm stands (or will within the horizon) where an obstacle is predicted to come within
    threat_margin over threat_horizon_s: plan again, and evade if that fails. Asked first, so the arm never
    waits in an obstacle's way for the first estimate. Options: safety.evasion, safety.threat_horizon_s,
    safety.threat_margin, replan.block_check_every, replan.retry_s."""

    def __call__(self, v: LoopView):
        o, sim = v.options, v.sim
        if not (len(sim.obstacles) and o.safety.evasion and sim.k % o.replan.block_check_every == 0 and v.retry_ok):
            return None
        horizon = o.safety.threat_horizon_s
        if sim.motion.end <= sim.t + horizon and v.threat_at(horizon) is not None:
            return Fired(Reason.OBSTACLE_APPROACHING)
        return None


class BallSeen:
    """A throw's valid camera frame that the arm has not faced yet, while the estimator cannot answer: turn
    to face the ball as seen (`Controller.face_throw`). Options: interception.face_throw."""

    def __call__(self, v: LoopView):
        sim = v.sim
        if (
            sim.flying
            and v.options.interception.face_throw
            and sim.last_sight is not None
            and sim.last_sight is not v.book.faced
            and not sim.estimator.ready()
        ):
            return Fired(Reason.BALL_SEEN)
        return None


class FirstGoal:
    """No goal yet: a static task plans once it starts (`start`); a throw waits for the estimator, then
    plans (`first estimate`); both retry every retry_s after a failure. Options: replan.retry_s."""

    def __call__(self, v: LoopView):
        sim = v.sim
        if sim.flying:
            if not sim.estimator.ready():
                return HOLD
            if v.plan.goal is None:  # each new frame is a new prediction, which may now pass within reach
                return Fired(Reason.FIRST_ESTIMATE) if v.retry_ok or sim.new_frame else HOLD
            return None
        if not v.plan.have_plan:
            return Fired(Reason.START) if v.retry_ok else HOLD
        return None


class TargetMoved:
    """A new frame moved the predicted flight more than max(lambda_obj, lambda_obj_rate x time to go) from
    the goal point: the distance to the whole predicted path (the arm waits on the ball's path), whose
    nearest time becomes the interception time. Options: replan.lambda_obj, replan.lambda_obj_rate,
    replan.path_step_s."""

    def __call__(self, v: LoopView):
        o = v.options.replan
        if not (v.sim.flying and v.sim.new_frame):
            return None
        gap, goal_time = v.closest_approach(v.plan.goal.point)
        moved = gap > max(o.lambda_obj, o.lambda_obj_rate * (goal_time - v.sim.t))
        return Retimed(goal_time, Fired(Reason.TARGET_MOVED) if moved else None)


class InterceptionMissed:
    """The interception time passed (by two candidate steps) without a catch. Options:
    interception.candidate_step_s, replan.retry_s."""

    def __call__(self, v: LoopView):
        if v.sim.flying and v.sim.t > v.plan.goal_time + 2 * v.options.interception.candidate_step_s and v.retry_ok:
            return Fired(Reason.INTERCEPTION_MISSED)
        return None


class PlanLate:
    """The current plan arrives later than arrival_margin_s before the ball. Options:
    interception.arrival_margin_s, replan.retry_s."""

    def __call__(self, v: LoopView):
        late = v.plan.arrival + v.options.interception.arrival_margin_s > v.plan.goal_time
        if v.sim.flying and late and v.retry_ok:
            return Fired(Reason.PLAN_LATE)
        return None


class ResumeAfterStop:
    """The arm braked for a blocked path and the replan failed: try again. Options: replan.retry_s."""

    def __call__(self, v: LoopView):
        if v.sim.motion.path is None and v.plan.goal is not None and v.plan.have_plan and v.retry_ok:
            return Fired(Reason.RESUME)
        return None


class ObstacleNear:
    """The GJK robot-obstacle distance (python-fcl) fell below lambda_obs, at most every
    obstacle_cooldown_s (the paper's lambda_obs trigger). Options: replan.lambda_obs,
    replan.obstacle_cooldown_s."""

    def __call__(self, v: LoopView):
        o, sim = v.options.replan, v.sim
        if not len(sim.obstacles) or sim.t - v.book.last_obstacle_replan < o.obstacle_cooldown_s:
            return None
        now = sim.obstacles_now(sim.t)
        if sim.fcl.distance(sim.arm.q, now.centres, now.radii, now.solids) < o.lambda_obs:
            return Fired(Reason.OBSTACLE_NEAR)
        return None


class PathBlocked:
    """The rest of the path (and its blend) comes within contact_margin of an obstacle extrapolated to when
    the arm gets there (up to block_horizon_s ahead), checked every block_check_every steps. Options:
    replan.block_check_every, replan.block_resolution, replan.block_horizon_s, safety.contact_margin."""

    def __call__(self, v: LoopView):
        o, sim = v.options.replan, v.sim
        if not len(sim.obstacles) or sim.k % o.block_check_every != 0:
            return None
        blocked = sim.path_blocked()
        if blocked is not None and sim.t - v.book.last_attempt >= min(o.retry_s, 0.05):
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


def decide(view: LoopView) -> Decision:
    """The first trigger that fires (None: execute), with the interception time a new frame re-estimated."""
    goal_time = None
    for trigger in TRIGGERS:
        answer = trigger(view)
        if isinstance(answer, Retimed):
            goal_time = answer.goal_time
            view = dataclasses.replace(view, plan=dataclasses.replace(view.plan, goal_time=goal_time))
            answer = answer.fired
        if answer is HOLD:
            return Decision(None, goal_time)
        if answer is not None:
            return Decision(answer, goal_time)
    return Decision(None, goal_time)
