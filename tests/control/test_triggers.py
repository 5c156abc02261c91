"""Each replan trigger fires on its condition and only then (a stand-in controller state)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from dvi.control.options import ControlOptions
from dvi.control.triggers import (
    HOLD,
    TRIGGERS,
    BallSeen,
    Fired,
    FirstGoal,
    InterceptionMissed,
    ObstacleApproaching,
    ObstacleNear,
    PathBlocked,
    PlanLate,
    Reason,
    ResumeAfterStop,
    TargetMoved,
    decide,
)
from dvi.planners.base import Goal
from dvi.world.obstacles import Obstacles


class Est:
    def __init__(self, ready=True, point=(0.5, 0.0, 0.5)):
        self._ready, self.point = ready, np.asarray(point, float)

    def ready(self):
        return self._ready

    def predict(self, t):
        return np.repeat(self.point[None], len(np.atleast_1d(t)), axis=0)


def state(**kw):
    base = {
        "o": ControlOptions(),
        "t": 0.5,
        "k": 0,
        "last_attempt": -math.inf,
        "last_obstacle_replan": -math.inf,
        "flying": True,
        "est": Est(),
        "goal": Goal(np.array([0.5, 0.0, 0.5])),
        "goal_time": 0.9,
        "arrival": 0.7,
        "have_plan": True,
        "new_frame": False,
        "last_sight": None,
        "faced": None,
        "obstacles": Obstacles.none(),
        "motion": SimpleNamespace(end=2.0, path=object()),
        "future_contact": lambda h: None,
        "closest_approach": lambda p: (0.0, 0.9),
        "path_blocked": lambda: None,
    }
    base.update(kw)
    return SimpleNamespace(**base)


def test_nothing_fires_on_a_quiet_step():
    assert decide(state()) is None


def test_first_goal_holds_for_the_estimator_and_fires_once_ready():
    assert FirstGoal()(state(est=Est(ready=False), goal=None)) is HOLD
    assert FirstGoal()(state(goal=None)) == Fired(Reason.FIRST_ESTIMATE)
    assert FirstGoal()(state(goal=None, last_attempt=0.45)) is HOLD  # retry_s not yet passed
    # but a new frame is a new prediction, which may now pass within reach
    assert FirstGoal()(state(goal=None, last_attempt=0.45, new_frame=True)) == Fired(Reason.FIRST_ESTIMATE)
    assert FirstGoal()(state(flying=False, have_plan=False)) == Fired(Reason.START)
    assert FirstGoal()(state(flying=False)) is None


def test_ball_seen_fires_for_each_new_frame_of_a_throw_until_the_estimator_answers():
    seen, later = object(), object()
    waiting = {"est": Est(ready=False), "goal": None, "have_plan": False}
    assert BallSeen()(state(**waiting)) is None  # no frame yet
    assert BallSeen()(state(**waiting, last_sight=seen)) == Fired(Reason.BALL_SEEN)
    assert decide(state(**waiting, last_sight=seen)) == Fired(Reason.BALL_SEEN)
    assert BallSeen()(state(**waiting, last_sight=seen, faced=seen)) is None  # faced already
    assert BallSeen()(state(**waiting, last_sight=later, faced=seen)) == Fired(Reason.BALL_SEEN)
    assert BallSeen()(state(goal=None, last_sight=seen)) is None  # the estimator answers: FirstGoal's turn
    assert BallSeen()(state(**waiting, last_sight=seen, flying=False)) is None
    off = ControlOptions(face_throw=False)
    assert BallSeen()(state(**waiting, last_sight=seen, o=off)) is None


def test_target_moved_uses_the_distance_to_the_predicted_path():
    near = state(new_frame=True, closest_approach=lambda p: (0.02, 0.9))
    far = state(new_frame=True, closest_approach=lambda p: (0.2, 0.85))
    assert TargetMoved()(near) is None
    assert TargetMoved()(far) == Fired(Reason.TARGET_MOVED) and far.goal_time == 0.85
    assert TargetMoved()(state(closest_approach=lambda p: (0.2, 0.9))) is None  # no new frame


def test_missed_and_late_interceptions():
    assert InterceptionMissed()(state(t=0.95)) == Fired(Reason.INTERCEPTION_MISSED)
    assert InterceptionMissed()(state(t=0.9)) is None
    assert PlanLate()(state(arrival=0.88)) == Fired(Reason.PLAN_LATE)
    assert PlanLate()(state(arrival=0.8)) is None


def test_resume_after_a_stop():
    assert ResumeAfterStop()(state(motion=SimpleNamespace(end=0.0, path=None))) == Fired(Reason.RESUME)
    assert ResumeAfterStop()(state()) is None


def test_obstacle_triggers():
    class Fcl:
        def __init__(self, d):
            self.d = d

        def distance(self, q, c, r):
            return self.d

    one = Obstacles(np.zeros((1, 3)), np.array([0.05]))
    obs = {"obstacles": one, "obstacles_now": lambda t: one, "arm": SimpleNamespace(q=np.zeros(7))}
    near = state(fcl=Fcl(0.01), **obs)
    assert ObstacleNear()(near) == Fired(Reason.OBSTACLE_NEAR) and near.last_obstacle_replan == 0.5
    assert ObstacleNear()(near) is None  # cooldown
    assert ObstacleNear()(state(fcl=Fcl(0.2), **obs)) is None
    assert PathBlocked()(state(path_blocked=lambda: 0.8, **obs)) == Fired(Reason.PATH_BLOCKED, 0.8)
    assert PathBlocked()(state(path_blocked=lambda: 0.8, k=1, **obs)) is None  # checked every 4 steps
    standing = dict(motion=SimpleNamespace(end=0.0, path=None), future_contact=lambda h: 0.7, **obs)
    assert ObstacleApproaching()(state(**standing)) == Fired(Reason.OBSTACLE_APPROACHING)
    assert ObstacleApproaching()(state(o=ControlOptions(evasion=False), **standing)) is None
    # asked first: even before the estimator is ready
    assert decide(state(est=Est(ready=False), goal=None, **standing)) == Fired(Reason.OBSTACLE_APPROACHING)
    assert isinstance(TRIGGERS[0], ObstacleApproaching)
