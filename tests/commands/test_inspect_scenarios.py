"""`dvi inspect` on a scenarios file: its schema, tasks per kind and obstacles per shape (`/2` and `/1`)."""

from __future__ import annotations

import h5py
from typer.testing import CliRunner

from dvi.cli import app
from dvi.data.schema import write_scenarios
from tests.data.helpers import small_scenarios, solid_scenarios, write_scenarios_v1

runner = CliRunner(env={"DVI_NO_PROGRESS": "1", "COLUMNS": "400"})


def _lines(res) -> list[str]:
    return [ln.strip() for ln in res.output.splitlines()]


def test_inspect_counts_tasks_per_kind_and_obstacles_per_shape(tmp_path):
    path = tmp_path / "sc.h5"
    write_scenarios(path, solid_scenarios())
    res = runner.invoke(app, ["inspect", str(path)])
    assert res.exit_code == 0, res.output
    lines = _lines(res)
    assert lines[0] == f"{path}  schema dvi.scenarios/2"
    assert lines[1] == "tasks 3: static 1, flying 1, joint goal 1"
    assert lines[2] == "obstacles 4 in 6 slots: sphere 2, box 1, cylinder 1"
    assert "obstacle_shape" in res.output and "task_name" in res.output and "goal_tolerance" in res.output


def test_inspect_reads_a_v1_file_as_spheres(tmp_path):
    path = tmp_path / "old.h5"
    write_scenarios_v1(path, small_scenarios())
    res = runner.invoke(app, ["inspect", str(path)])
    assert res.exit_code == 0, res.output
    assert _lines(res)[:3] == [
        f"{path}  schema dvi.scenarios/1",
        "tasks 3: static 1, flying 2, joint goal 0",
        "obstacles 3 in 6 slots: sphere 3, box 0, cylinder 0",
    ]


def test_inspect_still_shows_a_scenarios_file_the_readers_refuse(tmp_path):
    """inspect is how a refused file is looked at: the counts give way to the readers' reason."""
    path = tmp_path / "sc.h5"
    write_scenarios(path, solid_scenarios())
    with h5py.File(path, "r+") as f:
        f.attrs["goal_tolerance"] = 0.0
    res = runner.invoke(app, ["inspect", str(path)])
    assert res.exit_code == 0, res.output
    assert _lines(res)[1] == (
        f"tasks not counted: {path}: attribute 'goal_tolerance' must be a finite number > 0 and <= 1, got 0.0"
    )
    assert "provenance" in res.output
