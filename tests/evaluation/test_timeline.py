"""The timeline of an episode: its curves are the truth's, and the figure is written (also for older files)."""

from __future__ import annotations

import numpy as np
import pytest

from dvi.evaluation.episode import load_episode
from dvi.evaluation.timeline import TimelineSeries, _stagger, make_timeline_figure, timeline_figure, timeline_series


@pytest.fixture(scope="module")
def tiny(tmp_path_factory, make_tiny_evaluation):
    return make_tiny_evaluation(tmp_path_factory.mktemp("timeline"))


def test_series_are_distance_clearance_and_speed(tiny, world):
    from dvi.control.truth import judge, target_positions
    from dvi.world.kinematics import catch_point
    from dvi.world.limits import V_MAX

    ep = load_episode(tiny[0], "dvae", 1)
    s = timeline_series(ep, world)
    k = 50
    assert s.distance[k] == pytest.approx(
        np.linalg.norm(catch_point(ep.q[k : k + 1])[0] - target_positions(ep.scenarios, 1, ep.t[k : k + 1])[0])
    )
    verdict = judge(ep.scenarios, 1, ep.t, ep.q, world)  # judges up to its catch
    upto = ep.t <= verdict.catch_time + 1e-9 if np.isfinite(verdict.catch_time) else ep.t >= 0
    assert s.clearance[upto].min() == pytest.approx(verdict.min_clearance, abs=1e-6)  # the judge's exact distance
    assert s.speed_fraction.shape == (len(ep.t) - 1, 7)
    j = int(np.argmax(np.abs(ep.q[-1] - ep.q[0]) / V_MAX))
    assert s.speed_fraction[:, j].max() == pytest.approx(np.abs(np.diff(ep.q[:, j])).max() * 240 / V_MAX[j], rel=1e-6)


def _vertical_lines(ax) -> list[tuple[float, str]]:
    """(x, colour) of each axvline, in drawing order."""
    return [
        (float(x[0]), line.get_color())
        for line in ax.lines
        if len(x := line.get_xdata()) == 2 and x[0] == x[1] and list(line.get_ydata()) == [0, 1]
    ]


@pytest.fixture
def figure_of(tiny, world):
    """make_timeline_figure of (method, task) of the tiny evaluation (its series computed with the shared world);
    closes every figure it made."""
    import matplotlib.pyplot as plt

    made = []

    def make(method: str, task: int, series=None):
        ep = load_episode(tiny[0], method, task)
        fig, s = make_timeline_figure(ep, series or timeline_series(ep, world))
        made.append(fig)
        return fig, s

    yield make
    for fig in made:
        plt.close(fig)


def test_figure_of_a_missed_ball_plots_its_series_and_calls(figure_of):
    fig, s = figure_of("dvae", 1)
    assert fig.get_suptitle() == "dvae, task 1 (flying ball): failed: missed the ball"
    dist, clear, speed = fig.axes
    assert [ax.get_ylabel() for ax in fig.axes] == ["distance to ball (m)", "clearance (m)", "joint speed / limit"]
    assert [ax.get_xlabel() for ax in fig.axes] == ["", "", "time (s)"]
    assert all(ax.get_xlim() == pytest.approx((0, 0.808)) for ax in fig.axes)  # 1 % past the 0.8 s stored
    assert dist.get_yscale() == "log" and speed.get_ylim() == (0, 1.1)

    assert [line.get_label() for line in dist.lines[:2]] == ["catch point to ball", "catch radius 5 cm"]
    np.testing.assert_array_equal(dist.lines[0].get_xydata(), np.c_[s.t, np.maximum(s.distance, 1e-3)])
    assert list(dist.lines[1].get_ydata()) == [0.05, 0.05]
    calls = [(0.1, "tab:orange"), (0.15, "tab:orange"), (0.3, "tab:orange"), (0.45, "tab:red")]  # the 4th failed
    assert [_vertical_lines(ax) for ax in fig.axes] == [calls] * 3  # no catch, time limit (1 s) off the plot
    assert [(t.get_text(), t.xy[0], t.get_color()) for t in dist.texts] == [
        (str(k + 1), x, colour) for k, (x, colour) in enumerate(calls)
    ]

    labels = [line.get_label() for line in clear.lines[:3]]
    assert labels[:2] == ["smallest robot-obstacle clearance", "lambda_obs 5 cm"]
    np.testing.assert_array_equal(clear.lines[0].get_xydata(), np.c_[s.t, s.clearance])
    assert list(clear.lines[1].get_ydata()) == [0.05, 0.05] and list(clear.lines[2].get_ydata()) == [0, 0]
    assert clear.get_ylim() == pytest.approx((-0.01, min(max(np.nanmax(s.clearance), 0.1) * 1.05, 0.6)))

    assert [line.get_label() for line in speed.lines[:8]] == [f"q{j}" for j in range(1, 8)] + ["fastest joint"]
    for j in range(7):
        np.testing.assert_array_equal(speed.lines[j].get_xydata(), np.c_[s.speed_t, s.speed_fraction[:, j]])
    np.testing.assert_array_equal(speed.lines[7].get_ydata(), s.speed_fraction.max(axis=1))
    assert list(speed.lines[8].get_ydata()) == [1, 1]  # the limit

    assert [t.get_text() for t in fig.texts[1:]] == [
        "planning calls (4): time, reason -> route",
        " 1   0.10 s  first estimate -> direct segment\n 2   0.15 s  target moved -> space-time segment",
        " 3   0.30 s  path blocked -> search\n 4   0.45 s  plan late -> no path (failed)",
    ]


def test_figure_of_a_reached_target_marks_the_catch(figure_of):
    fig, s = figure_of("dvae", 0)
    assert fig.get_suptitle() == "dvae, task 0 (static target): reached at 0.50 s"
    dist = fig.axes[0]
    assert dist.get_ylabel() == "distance to target (m)"
    assert [t.get_text() for t in dist.get_legend().get_texts()] == [
        "catch point to target",
        "catch radius 5 cm",
        "catch at 0.50 s",
    ]
    star = next(line for line in dist.lines if line.get_label() == "catch at 0.50 s")
    assert star.get_marker() == "*"
    np.testing.assert_allclose(star.get_xydata(), [[0.5, max(np.interp(0.5, s.t, s.distance), 1e-3)]])
    assert _vertical_lines(dist) == [(0.5, "tab:green"), (0.0, "tab:orange"), (0.2, "tab:orange")]
    assert _vertical_lines(fig.axes[2]) == [(0.0, "tab:orange"), (0.2, "tab:orange")]


def test_figure_of_an_older_file_lists_calls_without_times(figure_of):
    fig, _ = figure_of("old", 0)
    assert [_vertical_lines(ax) for ax in fig.axes] == [[(0.5, "tab:green")], [], []]  # no call times: no lines
    assert len(fig.axes[0].texts) == 0
    clear = fig.axes[1]  # no lambda_obs stored: the clearance and the zero line only
    assert [t.get_text() for t in clear.get_legend().get_texts()] == ["smallest robot-obstacle clearance"]
    assert len(clear.lines) == 2 and list(clear.lines[1].get_ydata()) == [0, 0]
    assert [t.get_text() for t in fig.texts[1:]] == [
        "planning calls (1): time, reason -> route",
        " 1  (time not stored)  planning call",
        "",
    ]


def test_figure_without_obstacles_says_so(figure_of, tiny, world):
    ep = load_episode(tiny[0], "dvae", 0)
    s = timeline_series(ep, world)
    bare = TimelineSeries(s.t, s.distance, np.full(len(s.t), np.nan), s.speed_t, s.speed_fraction)
    fig, got = figure_of("dvae", 0, bare)
    clear = fig.axes[1]
    assert got is bare and clear.get_legend() is None
    assert len(clear.lines) == 2 and _vertical_lines(clear) == [(0.0, "tab:orange"), (0.2, "tab:orange")]  # calls
    assert [t.get_text() for t in clear.texts] == ["no obstacles in this task"]


def test_figure_written_for_new_and_old_files(tiny, tmp_path):
    from PIL import Image

    for method, task, size in (("dvae", 1, (900, 660)), ("dvae", 0, (900, 645)), ("old", 0, (900, 645))):
        ep = load_episode(tiny[0], method, task)
        out = tmp_path / f"{method}{task}.tmp"
        timeline_figure(ep, out, fmt="png")
        with Image.open(out) as im:  # 9 in wide at 100 dpi, taller by a line per two calls listed
            assert im.format == "PNG" and im.size == size


def test_close_calls_get_staggered_labels():
    rows = _stagger(np.array([0.0, 0.01, 0.02, 0.5, 0.51]), 0.03)
    assert list(rows) == [0, 1, 2, 0, 1]
