"""Each replan trigger fires on its condition and only then, on a real simulation, plan state and
bookkeeping; `decide` changes none of them."""

from __future__ import annotations

import copy
import math

import numpy as np

from dvi.control.motion import SampledPath
from dvi.control.options import ControlOptions
from dvi.control.simulation import Simulation
from dvi.control.state import PlanState, ReplanBook
from dvi.control.triggers import (
    HOLD,
    TRIGGERS,
    BallSeen,
    Decision,
    Fired,
    FirstGoal,
    InterceptionMissed,
    LoopView,
    ObstacleApproaching,
    ObstacleNear,
    PathBlocked,
    PlanLate,
    Reason,
    ResumeAfterStop,
    Retimed,
    TargetMoved,
    decide,
)
from dvi.planners.base import Goal
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_READY
from dvi.world.timing import time_parameterize
from tests.control.helpers import Q_GOAL, ScriptedEstimator, flying_task_with, frames, static_task

GOAL = catch_point(Q_GOAL[None])[0]
V_BALL = np.array([-0.4, 0.0, 0.0])
#: An obstacle on the straight path Q_READY -> Q_GOAL, clear of both ends.
ON_PATH = catch_point((Q_READY + 0.75 * (Q_GOAL - Q_READY))[None])[0]
FAR = np.array([2.0, 2.0, 2.0])


def view(
    flying=True,
    ready=True,
    obstacles=(),
    moving=True,
    t=0.5,
    options=ControlOptions(),
    threat_at=lambda horizon: None,
    closest_approach=lambda point: (0.0, 0.9),
    **state,
) -> LoopView:
    """A LoopView at time t (s) of a real task: a throw (its estimator answers when `ready`) or a static
    target; obstacles [(p0, v, r)]; the arm on a straight path to Q_GOAL that ends at 2.0 s (`moving`) or
    standing with no path. `state`: PlanState and ReplanBook fields (goal at GOAL, interception at 0.9 s,
    arrival 0.7 s, a plan held, nothing attempted yet)."""
    if flying:
        sc = flying_task_with(list(obstacles), GOAL - 0.9 * V_BALL, V_BALL, limit=2.0)
        est = ScriptedEstimator(GOAL - 0.9 * V_BALL, V_BALL, ready_at=0.0 if ready else math.inf)
        sim = Simulation(sc, 0, est, frames(2.0), options)
        est.update(frames()[0])  # the first frame, seen
    else:
        sim = Simulation(static_task(obstacles=list(obstacles), time_limit=2.0), 0, None, None, options)
    sim.k = round(t / sim.dt)
    if moving:
        q, ts = time_parameterize(np.vstack([Q_READY, Q_GOAL]))
        sim.motion.path = SampledPath(q, ts * 1.5 / ts[-1], 0.5)
    plan_fields = {"goal": Goal(GOAL), "goal_time": 0.9, "arrival": 0.7, "have_plan": True}
    book_fields = {"last_attempt": -math.inf, "last_obstacle_replan": -math.inf, "faced": None}
    for key, value in state.items():
        if key in plan_fields:
            plan_fields[key] = value
        elif key in book_fields:
            book_fields[key] = value
        elif key in ("new_frame", "last_sight"):
            setattr(sim, key, value)
        else:
            raise TypeError(f"view() got an unexpected keyword {key!r}")
    return LoopView(sim, PlanState(**plan_fields), ReplanBook(**book_fields), options, threat_at, closest_approach)


def test_nothing_fires_on_a_quiet_step():
    assert decide(view()) == Decision(None, None)


def test_first_goal_holds_for_the_estimator_and_fires_once_ready():
    assert FirstGoal()(view(ready=False, goal=None)) is HOLD
    assert FirstGoal()(view(goal=None)) == Fired(Reason.FIRST_ESTIMATE)
    assert FirstGoal()(view(goal=None, last_attempt=0.45)) is HOLD  # retry_s not yet passed
    # but a new frame is a new prediction, which may now pass within reach
    assert FirstGoal()(view(goal=None, last_attempt=0.45, new_frame=True)) == Fired(Reason.FIRST_ESTIMATE)
    assert FirstGoal()(view(flying=False, have_plan=False)) == Fired(Reason.START)
    assert FirstGoal()(view(flying=False)) is None


def test_ball_seen_fires_for_each_new_frame_of_a_throw_until_the_estimator_answers():
    seen, later = frames()[:2]
    waiting = {"ready": False, "goal": None, "have_plan": False}
    assert BallSeen()(view(**waiting)) is None  # no frame yet
    assert BallSeen()(view(**waiting, last_sight=seen)) == Fired(Reason.BALL_SEEN)
    assert decide(view(**waiting, last_sight=seen)) == Decision(Fired(Reason.BALL_SEEN))
    assert BallSeen()(view(**waiting, last_sight=seen, faced=seen)) is None  # faced already
    assert BallSeen()(view(**waiting, last_sight=later, faced=seen)) == Fired(Reason.BALL_SEEN)
    assert BallSeen()(view(goal=None, last_sight=seen)) is None  # the estimator answers: FirstGoal's turn
    assert BallSeen()(view(flying=False, last_sight=seen)) is None
    off = ControlOptions().with_values({"interception.face_throw": False})
    assert BallSeen()(view(**waiting, last_sight=seen, options=off)) is None


def test_target_moved_uses_the_distance_to_the_predicted_path_and_retimes_the_goal():
    near = view(new_frame=True, closest_approach=lambda p: (0.02, 0.9))
    far = view(new_frame=True, closest_approach=lambda p: (0.2, 0.85))
    assert TargetMoved()(near) == Retimed(0.9, None)
    assert TargetMoved()(far) == Retimed(0.85, Fired(Reason.TARGET_MOVED))
    assert TargetMoved()(view(closest_approach=lambda p: (0.2, 0.9))) is None  # no new frame
    # decide reports the new time; the triggers after it read it (here: the interception is now missed)
    assert decide(view(new_frame=True, t=0.95, closest_approach=lambda p: (0.0, 1.2))) == Decision(None, 1.2)
    missed = view(new_frame=True, t=0.95, goal_time=1.2, closest_approach=lambda p: (0.0, 0.9))
    assert decide(missed) == Decision(Fired(Reason.INTERCEPTION_MISSED), 0.9)
    assert missed.plan.goal_time == 1.2  # decided on a copy


def test_missed_and_late_interceptions():
    assert InterceptionMissed()(view(t=0.95)) == Fired(Reason.INTERCEPTION_MISSED)
    assert InterceptionMissed()(view(t=0.9)) is None
    assert PlanLate()(view(arrival=0.88)) == Fired(Reason.PLAN_LATE)
    assert PlanLate()(view(arrival=0.8)) is None


def test_resume_after_a_stop():
    assert ResumeAfterStop()(view(moving=False)) == Fired(Reason.RESUME)
    assert ResumeAfterStop()(view()) is None
    assert ResumeAfterStop()(view(moving=False, have_plan=False)) is None


def test_obstacle_near_fires_below_lambda_obs_at_most_every_cooldown():
    beside = catch_point(Q_READY[None])[0] + np.array([0.0, 0.2, 0.0])  # 6 cm beside the hand
    probe = view(obstacles=[(beside, np.zeros(3), 0.05)])
    now = probe.sim.obstacles_now(probe.sim.t)
    d = probe.sim.fcl.distance(probe.sim.arm.q, now.centres, now.radii)  # the real GJK distance
    assert 0.0 < d < 0.2
    above = ControlOptions().with_values({"replan.lambda_obs": d + 0.005})
    below = ControlOptions().with_values({"replan.lambda_obs": d - 0.005})
    near = view(obstacles=[(beside, np.zeros(3), 0.05)], options=above)
    assert ObstacleNear()(near) == Fired(Reason.OBSTACLE_NEAR)
    assert ObstacleNear()(view(obstacles=[(beside, np.zeros(3), 0.05)], options=below)) is None
    # the cooldown: 0.1 s after the last obstacle-near call it does not fire again
    assert (
        ObstacleNear()(view(obstacles=[(beside, np.zeros(3), 0.05)], options=above, last_obstacle_replan=0.4)) is None
    )


def test_path_blocked_fires_where_the_real_check_finds_the_path_blocked():
    blocked = view(obstacles=[(ON_PATH, np.zeros(3), 0.03)], t=0.5)
    at = blocked.sim.path_blocked()
    assert at is not None and 0.5 < at < 2.0
    assert PathBlocked()(blocked) == Fired(Reason.PATH_BLOCKED, at)
    one_step_on = view(obstacles=[(ON_PATH, np.zeros(3), 0.03)], t=0.5 + 1 / 240)
    assert PathBlocked()(one_step_on) is None  # checked every 4 steps
    assert PathBlocked()(view(obstacles=[(FAR, np.zeros(3), 0.03)])) is None


def test_obstacle_approaching_is_asked_first():
    standing = {"obstacles": [(FAR, np.zeros(3), 0.05)], "moving": False, "threat_at": lambda h: 0.7}
    assert ObstacleApproaching()(view(**standing)) == Fired(Reason.OBSTACLE_APPROACHING)
    off = ControlOptions().with_values({"safety.evasion": False})
    assert ObstacleApproaching()(view(**standing, options=off)) is None
    assert ObstacleApproaching()(view(**{**standing, "threat_at": lambda h: None})) is None
    assert ObstacleApproaching()(view(**{**standing, "moving": True})) is None  # moving beyond the horizon
    # asked first: even before the estimator is ready
    assert decide(view(ready=False, goal=None, **standing)) == Decision(Fired(Reason.OBSTACLE_APPROACHING))
    assert isinstance(TRIGGERS[0], ObstacleApproaching)


def test_decide_changes_nothing():
    v = view(obstacles=[(ON_PATH, np.zeros(3), 0.03)], new_frame=True, closest_approach=lambda p: (0.2, 0.85))
    plan, book, k = copy.deepcopy(v.plan), copy.deepcopy(v.book), v.sim.k
    assert decide(v).fired == Fired(Reason.TARGET_MOVED)
    assert v.plan.goal is plan.goal or np.array_equal(v.plan.goal.point, plan.goal.point)
    assert (v.plan.goal_time, v.plan.arrival, v.plan.have_plan) == (plan.goal_time, plan.arrival, plan.have_plan)
    assert v.book == book and v.sim.k == k and v.sim.new_frame
