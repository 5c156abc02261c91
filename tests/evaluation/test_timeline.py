"""The timeline of an episode: its curves are the truth's, and the figure is written (also for older files)."""

from __future__ import annotations

import numpy as np
import pytest

from dvi.evaluation.episode import load_episode
from dvi.evaluation.timeline import _stagger, timeline_figure, timeline_series
from tests.evaluation.helpers import make_tiny_evaluation


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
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


def test_figure_written_for_new_and_old_files(tiny, tmp_path):
    for method, task in (("dvae", 1), ("dvae", 0), ("old", 0)):
        ep = load_episode(tiny[0], method, task)
        out = tmp_path / f"{method}{task}.tmp"
        timeline_figure(ep, out, fmt="png")
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000


def test_close_calls_get_staggered_labels():
    rows = _stagger(np.array([0.0, 0.01, 0.02, 0.5, 0.51]), 0.03)
    assert list(rows) == [0, 1, 2, 0, 1]
