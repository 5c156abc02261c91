"""The store of finished episodes: records round-trip exactly, leftovers are refused without resume, another
run's folder is refused with what differs, damaged records are run again."""

from __future__ import annotations

import json
from dataclasses import fields

import numpy as np
import pytest

from dvi.errors import InputError
from dvi.evaluation.records import PlanCalls
from dvi.evaluation.resume import EpisodeStore, partial_dir, read_record, write_record
from tests.evaluation.helpers import episode_record as _record


def _same(a, b) -> bool:
    """Records (or their calls) equal field by field: the same dtypes, shapes, bytes, NaNs and types."""
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, PlanCalls):
            if not (isinstance(y, PlanCalls) and _same(x, y)):
                return False
        elif isinstance(x, np.ndarray):
            if not (x.dtype == np.asarray(y).dtype and x.shape == y.shape and x.tobytes() == y.tobytes()):
                return False
        elif isinstance(x, float) and np.isnan(x):
            if not np.isnan(y):
                return False
        elif x != y or type(x) is not type(y):
            return False
    return True


@pytest.mark.parametrize("calls", [0, 2])
def test_a_record_round_trips_exactly(tmp_path, calls):
    rec = _record(3, calls)
    if calls == 0:
        rec.catch_time = float("nan")
    write_record(tmp_path / "3.h5", "dvae+ols", rec)
    assert _same(read_record(tmp_path / "3.h5"), rec)


def test_partial_dir_is_beside_the_output(tmp_path):
    assert partial_dir(tmp_path / "a" / "evaluation.h5") == tmp_path / "a" / "evaluation.h5.partial"


def test_leftovers_need_resume_and_the_same_run(tmp_path):
    folder = tmp_path / "out" / "e.h5.partial"
    run = {"config": {"ompl_budget_s": 0.5}, "tasks": 4}
    store = EpisodeStore(folder, run, resume=False)
    store.discard_if_empty()
    assert not (tmp_path / "out").exists()  # nothing kept: nothing left, not even the folder it made
    for i in (0, 2):
        store.add("direct", _record(i))
    assert sorted(p.name for p in (folder / "direct").iterdir()) == ["0.h5", "2.h5"]
    assert json.loads((folder / "run.json").read_text()) == run
    with pytest.raises(InputError) as e:
        EpisodeStore(folder, run, resume=False)
    assert str(e.value) == (
        f"{folder} holds 2 finished episodes of an interrupted run; pass --resume to run only "
        "the rest, or remove the folder to start over"
    )
    with pytest.raises(InputError) as e:
        EpisodeStore(folder, {**run, "config": {"ompl_budget_s": 1.0}}, resume=True)
    assert str(e.value) == (
        f"--resume: {folder} was made by another run (config.ompl_budget_s: 0.5 then, 1.0 now); "
        "run the command that made it, or remove the folder to start over"
    )
    again = EpisodeStore(folder, run, resume=True)
    got = again.load("direct", 4)
    assert sorted(got) == [0, 2] and _same(got[2], _record(2))
    assert sorted(again.load("direct", 2)) == [0]  # only tasks of this run
    assert again.load("rrt", 4) == {}


def test_damaged_records_and_cut_writes_are_run_again(tmp_path):
    folder = tmp_path / "e.h5.partial"
    store = EpisodeStore(folder, {}, resume=False)
    for i in range(3):
        store.add("direct", _record(i))
    (folder / "direct" / "1.h5").write_bytes(b"not hdf5")
    (folder / "direct" / ".2.h5.tmp-99").write_bytes(b"half")  # a SIGKILL during a write
    got = EpisodeStore(folder, {}, resume=True).load("direct", 3)
    assert sorted(got) == [0, 2]
    assert sorted(p.name for p in (folder / "direct").iterdir()) == ["0.h5", "2.h5"]


def test_an_empty_leftover_is_simply_replaced(tmp_path):
    folder = tmp_path / "e.h5.partial"
    folder.mkdir()
    (folder / "run.json").write_text("{}")
    EpisodeStore(folder, {"other": 1}, resume=False)  # nothing finished there: nothing to refuse
    assert not folder.exists()
