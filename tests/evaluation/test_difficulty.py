"""Success against task difficulty: measures from the scenarios, bins, rates per method, the figure."""

from __future__ import annotations

import numpy as np

from dvi.data.schema import MethodResult, Scenarios
from dvi.evaluation.difficulty import difficulty_figure, difficulty_panels, task_measures


def _scenarios(s: int = 20) -> Scenarios:
    rng = np.random.default_rng(0)
    kind = np.array([k % 2 for k in range(s)], np.int8)
    v0 = np.where(kind[:, None] == 1, np.stack([3.0 + 0.15 * np.arange(s), np.zeros(s), np.zeros(s)], 1), np.nan)
    radius = np.full((s, 3), np.nan)
    n_obs = 1 + np.arange(s) % 3
    for i, n in enumerate(n_obs):
        radius[i, :n] = 0.05
    vel = np.zeros((s, 3, 3))
    vel[s // 2 :, 0, 1] = 0.1 + 0.01 * np.arange(s - s // 2)  # the second half has a moving obstacle
    target = np.where(kind[:, None] == 0, 0.5, np.nan) * np.ones((s, 3))
    return Scenarios(
        kind=kind,
        start_q=np.zeros((s, 7)),
        target=target,
        ball_p0=np.where(kind[:, None] == 1, 2.0, np.nan) * np.ones((s, 3)),
        ball_v0=v0,
        obstacle_p0=rng.normal(size=(s, 3, 3)),
        obstacle_v=vel,
        obstacle_radius=radius,
        time_limit=np.ones(s),
        seed=np.arange(s),
    )


def _result(success: np.ndarray, not_run=()) -> MethodResult:
    s = len(success)
    reasons = np.array(["" if ok else "missed" for ok in success], dtype=object)
    reasons[list(not_run)] = "not run"
    return MethodResult(
        success=success,
        collided=np.zeros(s, bool),
        catch_time=np.zeros(s),
        min_clearance=np.zeros(s),
        replans=np.zeros(s, int),
        plan_ms=np.zeros(0),
        plan_episode=np.zeros(0, int),
        episodes={},
        extra={"failure_reason": reasons.astype(str)},
    )


def test_measures_and_panels():
    sc = _scenarios()
    m = task_measures(sc)
    assert np.isnan(m["throw"][0]) and m["throw"][1] == 3.15
    assert m["obstacle_speed"][0] == 0 and m["obstacle_speed"][-1] > 0.1 and list(m["obstacles"][:4]) == [1, 2, 3, 1]
    slow_ok = _result(np.arange(20) < 10)  # succeeds exactly where the obstacles stand still
    panels = difficulty_panels({"a": slow_ok, "b": _result(np.ones(20, bool), not_run=[0, 1])}, sc)
    throw, obs, count = panels
    assert sum(throw.counts) == 10 and len(throw.labels) == 2  # 10 flying tasks, >= 5 per bin
    assert obs.labels[0] == "still" and obs.counts[0] == 10 and sum(obs.counts) == 20
    assert obs.rates["a"][0] == 1.0 and np.all(obs.rates["a"][1:] == 0.0)
    assert count.labels == ["1", "2", "3"] and sum(count.counts) == 20
    assert np.all(count.rates["b"] == 1.0)  # tasks not run are left out, not failures


def test_figure_written(tmp_path):
    sc = _scenarios()
    out = tmp_path / "d.png"
    difficulty_figure({"a": _result(np.arange(20) % 3 == 0), "b": _result(np.ones(20, bool))}, sc, out)
    assert out.stat().st_size > 10_000
