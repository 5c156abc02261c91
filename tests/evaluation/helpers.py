"""A tiny hand-made evaluation file (no simulation): two tasks, a `dvae` success and failure, and a method
written the way older files were (no planning-call extras)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dvi.data.schema import MethodResult, Scenarios, write_evaluation, write_scenarios
from dvi.evaluation.records import EpisodeRecord, PlanCalls
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_READY

Q_GOAL = Q_READY + np.array([0.6, 0.3, 0.0, 0.4, 0.0, -0.2, 0.0])
REACH_S = 0.5  # the arm's straight move takes this long


def tiny_scenarios() -> Scenarios:
    """Task 0: static target with a moving and a still obstacle; task 1: a ball thrown to pass the catch
    point of Q_GOAL at t = 0.5 s, one moving obstacle."""
    p = catch_point(Q_GOAL[None])[0]
    p0 = p + np.array([2.0, -1.0, 0.3])
    v0 = (p - p0 + np.array([0, 0, 0.5 * 9.81 * REACH_S**2])) / REACH_S
    nan3 = np.full(3, np.nan)
    return Scenarios(
        kind=np.array([0, 1], np.int8),
        start_q=np.stack([Q_READY, Q_READY]),
        target=np.stack([p, nan3]),
        ball_p0=np.stack([nan3, p0]),
        ball_v0=np.stack([nan3, v0]),
        obstacle_p0=np.array([[[0.45, 0.45, 0.45], [0.55, -0.45, 0.25]], [[0.3, -0.5, 0.6], [0, 0, 0]]]),
        obstacle_v=np.array([[[0.0, -0.2, 0.0], [0, 0, 0]], [[0.0, 0.3, 0.0], [0, 0, 0]]]),
        obstacle_radius=np.array([[0.06, 0.05], [0.07, np.nan]]),
        time_limit=np.array([3.0, 1.0]),
        seed=np.array([0, 1]),
    )


def straight(duration: float, hold_to: float | None = None, rate: float = 240.0) -> tuple[np.ndarray, np.ndarray]:
    """t, q of the straight move Q_READY -> Q_GOAL in `duration` s (smooth), held until `hold_to`."""
    t = np.arange(0.0, (hold_to or duration) + 1e-9, 1 / rate)
    s = np.clip(t / duration, 0, 1)
    s = s * s * (3 - 2 * s)
    return t, Q_READY + s[:, None] * (Q_GOAL - Q_READY)


def make_tiny_evaluation(folder: Path, old: bool = True) -> tuple[Path, Path]:
    """Write scenarios + evaluation into `folder` (with the method `old` unless told not to); returns
    (evaluation path, scenarios path)."""
    folder = Path(folder)
    sc_path, ev_path = folder / "sc.h5", folder / "ev.h5"
    write_scenarios(sc_path, tiny_scenarios())
    t0, q0 = straight(REACH_S)
    t1, q1 = straight(REACH_S, hold_to=0.8)
    calls_t = np.array([0.0, 0.2, 0.1, 0.15, 0.3, 0.45])  # task 0: 2 calls, task 1: 4 (stored out of order)
    goals = np.vstack([catch_point(Q_GOAL[None])] * 6)
    dvae = MethodResult(
        success=np.array([True, False]),
        collided=np.array([False, False]),
        catch_time=np.array([REACH_S, np.nan]),
        min_clearance=np.array([0.05, 0.08]),
        replans=np.array([2, 4]),
        plan_ms=np.full(6, 3.0),
        plan_episode=np.array([0, 0, 1, 1, 1, 1]),
        episodes={0: (t0, q0), 1: (t1, q1)},
        attrs={"planner": "latent-graph:dvae", "control_lambda_obs": 0.05},
        failure_reason=np.array(["", "missed the ball"]),
        plan_t=calls_t,
        plan_reason=np.array(["start", "obstacle near", "first estimate", "target moved", "path blocked", "plan late"]),
        plan_route=np.array(["direct segment", "search", "direct segment", "space-time segment", "search", "no path"]),
        plan_success=np.array([True, True, True, True, True, False]),
        plan_goal=goals,
    )
    older = MethodResult(
        success=np.array([True, False]),
        collided=np.array([False, False]),
        catch_time=np.array([REACH_S, np.nan]),
        min_clearance=np.array([0.05, 0.08]),
        replans=np.array([1, 0]),
        plan_ms=np.array([2.0]),
        plan_episode=np.array([0]),
        episodes={0: (t0, q0)},
    )
    write_evaluation(ev_path, sc_path, {"dvae": dvae, **({"old": older} if old else {})}, force=True)
    return ev_path, sc_path


def episode_record(task: int, calls: int = 2, **fields) -> EpisodeRecord:
    """A made-up `EpisodeRecord` of task `task` with `calls` planning calls (seeded by `task`); `fields` override."""
    rng = np.random.default_rng(task)
    base = {
        "task": task,
        "success": True,
        "collided": False,
        "catch_time": 0.731 + task,
        "min_clearance": 0.0123,
        "closest": 0.004,
        "t": np.arange(5) / 240,
        "q": rng.normal(size=(5, 7)),
        "calls": PlanCalls(
            t=rng.random(calls),
            reason=("start", "lambda_obj é")[:calls],
            route=("direct segment", "search")[:calls],
            success=np.array([True, False][:calls]),
            goal=rng.normal(size=(calls, 3)),
            wall_ms=rng.random(calls),
        ),
        "failure_reason": "caught",
        "failure_class": "",
        "recheck_success": True,
        "recheck_reason": "",
        "judge_success": True,
        "wall_s": 1.25,
        "host": "node-7",
        "cpu": "Some CPU @ 2.0GHz",
        "cpus": 4,
    }
    return EpisodeRecord(**{**base, **fields})
