"""Reading one episode of an evaluation file: the right arrays, the planning calls, older files, bad names."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from dvi.errors import ArtifactError, InputError
from dvi.evaluation.episode import format_ids, load_episode, pick_failure


@pytest.fixture(scope="module")
def tiny(tmp_path_factory, make_tiny_evaluation):
    return make_tiny_evaluation(tmp_path_factory.mktemp("episode"))


def test_load_episode_reads_that_episode_and_its_calls(tiny, reach_s, straight_move):
    ev, _ = tiny
    ep = load_episode(ev, "dvae", 1)
    t, q = straight_move(reach_s, hold_to=0.8)
    assert ep.flying and not ep.success and np.allclose(ep.t, t) and np.allclose(ep.q, q)
    assert ep.outcome() == "failed: missed the ball"
    assert np.allclose(ep.calls.t, [0.1, 0.15, 0.3, 0.45])  # sorted by time
    assert ep.calls.reason == ("first estimate", "target moved", "path blocked", "plan late")
    assert ep.calls.label(1) == "target moved -> space-time segment"
    assert ep.calls.label(3) == "plan late -> no path (failed)"
    assert ep.calls.goal.shape == (4, 3) and np.isfinite(ep.calls.goal).all()
    assert np.allclose(ep.q_at(np.array([0.0, 10.0])), [q[0], q[-1]])
    ep0 = load_episode(ev, "dvae", 0)
    assert ep0.success and not ep0.flying and ep0.outcome() == "reached at 0.50 s" and len(ep0.calls) == 2


def test_an_older_file_without_call_extras_degrades(tiny):
    ev, _ = tiny
    ep = load_episode(ev, "old", 0)
    assert len(ep.calls) == 1 and np.isnan(ep.calls.t).all() and np.isnan(ep.calls.goal).all()
    assert ep.calls.reason == ("",) and ep.calls.label(0) == "planning call" and ep.failure_reason == ""


def test_bad_method_or_task_lists_the_valid_ones(tiny):
    ev, _ = tiny
    with pytest.raises(InputError, match=r"no method 'warp' in .*ev.h5; its methods: dvae, old$"):
        load_episode(ev, "warp", 0)
    with pytest.raises(InputError, match=r"no episode 7 of method 'dvae' in .*; its tasks: 0-1$"):
        load_episode(ev, "dvae", 7)
    with pytest.raises(InputError, match=r"its tasks: 0$"):
        load_episode(ev, "old", 1)  # not stored


def test_scenarios_found_moved_or_refused(tiny, tmp_path):
    ev, sc = tiny
    moved = tmp_path / "ev.h5"
    shutil.copy(ev, moved)
    other = tmp_path / "elsewhere.h5"
    shutil.copy(sc, other)
    # The evaluation names sc by its absolute path, which still exists: found as named.
    assert load_episode(moved, "dvae", 0).task == 0
    assert load_episode(moved, "dvae", 0, scenarios=other).success
    with open(other, "ab") as f:  # another file under that name
        f.write(b"\0")
    with pytest.raises(ArtifactError, match="SHA-256 differs"):
        load_episode(moved, "dvae", 0, scenarios=other)
    with pytest.raises(ArtifactError, match="missing; pass it with --scenarios"):
        load_episode(moved, "dvae", 0, scenarios=tmp_path / "gone.h5")


def test_format_ids_and_pick_failure(tiny):
    assert format_ids([5, 0, 1, 2, 7, 8]) == "0-2, 5, 7-8" and format_ids([]) == "none"
    from dvi.data.schema import read_evaluation

    _, res = read_evaluation(tiny[0])
    assert pick_failure(res["dvae"], np.array([0, 1])) == 1
    assert pick_failure(res["old"], np.array([0, 1])) is None  # its failure has no episode
