"""Success against task difficulty: measures from the scenarios, bins, rates per method, the figure."""

from __future__ import annotations

import numpy as np
import pytest

from dvi.data.schema import MethodResult, Scenarios
from dvi.evaluation.difficulty import difficulty_figure, difficulty_panels, make_difficulty_figure, task_measures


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


def _figure_results() -> dict[str, MethodResult]:
    """a: succeeds on every third task (i % 3 == 0, exactly the one-obstacle tasks); b: succeeds wherever it ran,
    not run on tasks 0 and 1; c: run on the static (even) tasks only."""
    return {
        "a": _result(np.arange(20) % 3 == 0),
        "b": _result(np.ones(20, bool), not_run=[0, 1]),
        "c": _result(np.ones(20, bool), not_run=range(1, 20, 2)),
    }


def test_figure_plots_each_methods_rate_per_bin():
    import matplotlib.pyplot as plt

    fig, panels = make_difficulty_figure(_figure_results(), _scenarios())
    try:
        assert [p.title for p in panels] == [ax.get_title() for ax in fig.axes]
        assert [ax.get_title() for ax in fig.axes] == [
            "throw speed (flying tasks)",
            "fastest obstacle speed (all tasks)",
            "number of obstacles (all tasks)",
        ]
        assert [ax.get_ylabel() for ax in fig.axes] == ["success (%)", "", ""]
        assert all(ax.get_ylim() == (-3, 103) for ax in fig.axes)
        ticks = [[t.get_text() for t in ax.get_xticklabels()] for ax in fig.axes]
        assert ticks == [
            ["3.1-4.5 m/s\n(n=5)", "4.5-5.8 m/s\n(n=5)"],  # flying tasks 1, 3, ..., 19: |v0| = 3 + 0.15 i
            ["still\n(n=10)", "0.10-0.14 m/s\n(n=5)", "0.14-0.19 m/s\n(n=5)"],
            ["1\n(n=7)", "2\n(n=7)", "3\n(n=6)"],
        ]
        assert [[line.get_label() for line in ax.lines] for ax in fig.axes] == [["a", "b", "c"]] * 3
        assert [[line.get_marker() for line in ax.lines] for ax in fig.axes] == [["o", "s", "D"]] * 3
        got = [[line.get_xydata().tolist() for line in ax.lines] for ax in fig.axes]
        nan = np.nan
        want = [
            # throw: a succeeds on flying tasks 3, 9 (first bin, 2 of 5) and 15 (second bin, 1 of 5);
            # b ran 4 of the first bin's 5; c ran no flying task
            [[[0, 40], [1, 20]], [[0, 100], [1, 100]], [[0, nan], [1, nan]]],
            # obstacle speed: tasks 0-9 still (a: 0, 3, 6, 9), 10-14 (a: 12), 15-19 (a: 15, 18)
            [[[0, 40], [1, 20], [2, 40]], [[0, 100], [1, 100], [2, 100]], [[0, 100], [1, 100], [2, 100]]],
            # obstacle count 1 + i % 3: a succeeds exactly on the one-obstacle tasks
            [[[0, 100], [1, 0], [2, 0]], [[0, 100], [1, 100], [2, 100]], [[0, 100], [1, 100], [2, 100]]],
        ]
        assert [[len(line) for line in ax] for ax in got] == [[len(line) for line in ax] for ax in want]
        for ax_got, ax_want in zip(got, want):
            for line_got, line_want in zip(ax_got, ax_want):
                np.testing.assert_allclose(line_got, line_want, rtol=0, atol=1e-12)  # NaN where NaN
        assert [t.get_text() for t in fig.legends[0].get_texts()] == ["a", "b", "c"]
        assert fig.get_size_inches().tolist() == pytest.approx([12.6, 4.3])  # 4.2 in per panel
    finally:
        plt.close(fig)


def test_figure_written_is_the_figure_as_png(tmp_path):
    from PIL import Image

    out = tmp_path / "d.png"
    panels = difficulty_figure(_figure_results(), _scenarios(), out)
    assert [p.labels for p in panels] == [
        ["3.1-4.5 m/s", "4.5-5.8 m/s"],
        ["still", "0.10-0.14 m/s", "0.14-0.19 m/s"],
        ["1", "2", "3"],
    ]
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size == (1386, 473)  # 12.6 x 4.3 in at 110 dpi
