"""Hand-built tasks and stand-ins for the control-loop tests."""

from __future__ import annotations

import numpy as np

from dvi.data.schema import Scenarios
from dvi.planners.direct import DirectPlanner
from dvi.tracking.camera import Frame
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_READY

Q_GOAL = Q_READY + np.array([0.6, 0.3, 0.0, 0.4, 0.0, -0.2, 0.0])


def static_task(obstacles=(), time_limit: float = 3.0, target=None) -> Scenarios:
    """One static task from Q_READY to the catch point of Q_GOAL; obstacles = [(p0, v, r), ...]."""
    m = max(1, len(obstacles))
    p0 = np.zeros((1, m, 3))
    v = np.zeros((1, m, 3))
    r = np.full((1, m), np.nan)
    for k, (pk, vk, rk) in enumerate(obstacles):
        p0[0, k], v[0, k], r[0, k] = pk, vk, rk
    tgt = catch_point(Q_GOAL[None])[0] if target is None else np.asarray(target, float)
    return Scenarios(
        kind=np.array([0], np.int8),
        start_q=Q_READY[None].copy(),
        target=tgt[None],
        ball_p0=np.full((1, 3), np.nan),
        ball_v0=np.full((1, 3), np.nan),
        obstacle_p0=p0,
        obstacle_v=v,
        obstacle_radius=r,
        time_limit=np.array([time_limit]),
        seed=np.array([0]),
    )


def flying_task(p0, v, limit=1.5) -> Scenarios:
    """One throw with no gravity nor drag: the ball at p0 (3,) m moving at v (3,) m/s, from Q_READY."""
    sc = static_task(time_limit=limit)
    return sc.__class__(
        **{
            **sc.__dict__,
            "kind": np.array([1], np.int8),
            "target": np.full((1, 3), np.nan),
            "ball_p0": np.asarray(p0, float)[None],
            "ball_v0": np.asarray(v, float)[None],
            "gravity": 0.0,
            "ball_drag": 0.0,
        }
    )


def frames(limit=1.5, rate=60.0) -> list[Frame]:
    """Valid camera frames every 1/rate s, each available 20 ms after its capture."""
    return [Frame(k / rate, k / rate + 0.02, 0.0, 0.0, 1.0, True) for k in range(int(limit * rate))]


def flying_task_with(obstacles, p0, v, limit=1.5) -> Scenarios:
    """`flying_task` with obstacles [(p0, v, r), ...] as in `static_task`."""
    sc = flying_task(p0, v, limit)
    st = static_task(obstacles=obstacles, time_limit=limit)
    return sc.__class__(
        **{
            **sc.__dict__,
            "obstacle_p0": st.obstacle_p0,
            "obstacle_v": st.obstacle_v,
            "obstacle_radius": st.obstacle_radius,
        }
    )


class FakeClock:
    """A clock that is `seconds` later at every read: a planning call that reads it only at its start and end
    (a planner without a clock of its own) takes exactly `seconds`."""

    def __init__(self, seconds: float) -> None:
        self.seconds, self.now, self.reads = seconds, 0.0, 0

    def __call__(self) -> float:
        self.reads += 1
        self.now += self.seconds
        return self.now


class SlowDirect:
    """DirectPlanner on a clock that stands still but for its own calls: each plan() takes `seconds`."""

    name = "slow direct"
    spacetime = False

    def __init__(self, seconds: float) -> None:
        self.seconds, self.now = seconds, 0.0
        self.inner = DirectPlanner(self.clock)

    def clock(self) -> float:
        return self.now

    def plan(self, q_start, goal, obstacles):
        self.now += self.seconds
        return self.inner.plan(q_start, goal, obstacles)


class ScriptedEstimator:
    """Stand-in estimator: a ball at constant velocity from p0 (known once `ready_at` has passed); from
    `jump_at` on it predicts `jump` m further (to trigger lambda_obj)."""

    name = "scripted"

    def __init__(self, p0, v, ready_at=0.05, jump_at=np.inf, jump=(0.0, 0.0, 0.0)) -> None:
        self.p0, self.v = np.asarray(p0, float), np.asarray(v, float)
        self.ready_at, self.jump_at, self.jump = ready_at, jump_at, np.asarray(jump, float)
        self.t = -1.0

    def reset(self) -> None:
        self.t = -1.0

    def update(self, frame) -> None:
        self.t = frame.t_capture

    def ready(self) -> bool:
        return self.t >= self.ready_at

    def position(self) -> np.ndarray:
        return self.predict(np.array([self.t]))[0]

    def predict(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        p = self.p0 + t[:, None] * self.v
        return p + (self.jump if self.t >= self.jump_at else 0.0)
