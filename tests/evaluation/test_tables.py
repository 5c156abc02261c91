"""The per-episode and per-call frames of a hand-made evaluation, their CSV round trip and the markdown helper."""

from __future__ import annotations

import numpy as np
import pandas as pd

from dvi.data.schema import read_evaluation
from dvi.evaluation.tables import calls_frame, episodes_frame, markdown, method_summary, write_frames


def test_frames_hold_every_episode_and_call_and_round_trip_through_csv(tmp_path, make_tiny_evaluation):
    ev, _ = make_tiny_evaluation(tmp_path)
    _, res = read_evaluation(ev, with_episodes=False)
    kind = np.array([0, 1])
    episodes, calls = episodes_frame(res, kind), calls_frame(res)
    assert len(episodes) == 4 and list(episodes["kind"]) == ["static", "flying"] * 2
    assert list(calls.groupby("method", observed=False).size()) == [len(res["dvae"].plan_ms), len(res["old"].plan_ms)]
    dvae = calls[calls["method"] == "dvae"]
    assert list(dvae["task"]) == [0, 0, 1, 1, 1, 1] and list(dvae["route"])[-1] == "no path"
    old = calls[calls["method"] == "old"]  # written before calls had reasons, routes and outcomes: empty, not guessed
    assert old["route"].isna().all() and old["success"].isna().all()
    assert episodes.loc[episodes["method"] == "old", "failure_class"].isna().all()
    summary = method_summary(episodes, calls)
    assert summary.loc["dvae", "static_success"] == 1.0 and summary.loc["dvae", "flying_success"] == 0.0
    assert summary.loc["dvae", "calls"] == 6 and summary.loc["old", "replans_mean"] == 0.5

    ep_csv, calls_csv = write_frames(res, kind, tmp_path)
    back = pd.read_csv(ep_csv)
    assert list(back.columns) == list(episodes.columns)
    for col in ("task", "success", "collided", "catch_time_s", "min_clearance_m", "plans"):
        np.testing.assert_array_equal(back[col].to_numpy(), episodes[col].to_numpy())
    back = pd.read_csv(calls_csv)
    np.testing.assert_allclose(back["plan_ms"], calls["plan_ms"])
    assert list(back["reason"].fillna("")) == list(calls["reason"].fillna(""))


def test_markdown_writes_one_row_per_frame_row():
    text = markdown(pd.DataFrame({"method": ["a", "b"], "n": [1, 2]}))
    assert text.splitlines() == ["| method | n |", "| --- | --- |", "| a | 1 |", "| b | 2 |"]


def test_ran_is_stored_and_a_file_without_it_marks_the_tasks_not_run_by_their_reason(tmp_path, make_tiny_evaluation):
    import h5py

    ev, _ = make_tiny_evaluation(tmp_path)
    _, res = read_evaluation(ev, with_episodes=False)
    assert res["dvae"].ran.tolist() == [True, True]
    with h5py.File(ev, "r+") as f:  # as files written before `ran` was stored
        del f["methods/dvae/ran"]
        del f["methods/dvae/failure_reason"]
        f["methods/dvae"].create_dataset("failure_reason", data=np.array(["", "not run"], dtype=h5py.string_dtype()))
    _, res = read_evaluation(ev, with_episodes=False)
    assert res["dvae"].ran.tolist() == [True, False] and res["old"].ran.tolist() == [True, True]
    assert "ran" not in res["dvae"].extra and "failure_reason" not in res["dvae"].extra
    assert list(episodes_frame(res, np.array([0, 1]))["run"]) == [True, False, True, True]
