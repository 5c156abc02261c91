"""`dvi scenarios` and `dvi track` end to end, through the CLI."""

from __future__ import annotations

import shutil
from dataclasses import replace

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from dvi.cli import app
from dvi.data.camera import look_at
from dvi.data.layouts import CAMERA_ATTRS
from dvi.data.schema import TASK_FIELDS, read_scenarios, read_tracks, write_scenarios
from dvi.tasks.scenarios import ScenarioConfig, generate

runner = CliRunner()


def _run(*args):
    return runner.invoke(app, [str(a) for a in args], env={"DVI_NO_PROGRESS": "1", "COLUMNS": "200"})


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("sc") / "scenarios.h5"
    r = _run("scenarios", "--kind", "mixed", "--count", 4, "--seed", 8, "--out", out)
    assert r.exit_code == 0, r.output
    assert "wrote" in r.output and "2 static, 2 flying" in r.output
    return out


def test_scenario_file_round_trip(scenario_file, tmp_path):
    sc = read_scenarios(scenario_file)
    again = generate(ScenarioConfig(kind="mixed", count=4, seed=8))
    for name in (*TASK_FIELDS, *CAMERA_ATTRS[:3], "depth_noise"):
        np.testing.assert_array_equal(getattr(sc, name), getattr(again, name), err_msg=name)
    for name in ("gravity", "ball_radius", "ball_drag", "catch_radius", "camera_rate", "camera_latency", "pixel_noise"):
        assert getattr(sc, name) == getattr(again, name)
    copy = tmp_path / "copy.h5"
    write_scenarios(copy, sc)
    back = read_scenarios(copy)
    np.testing.assert_array_equal(back.obstacle_p0, sc.obstacle_p0)
    with h5py.File(scenario_file) as f:
        assert f.attrs["schema"] == "dvi.scenarios/2"
        assert f["kind"].dtype == np.int8 and f["seed"].dtype == np.int64


def test_track_writes_tracks_and_the_figure(scenario_file, tmp_path):
    out = tmp_path / "artifacts" / "tracks.h5"
    r = _run("track", "--scenarios", scenario_file, "--out", out)
    assert r.exit_code == 0, r.output
    for name in ("ekf", "ols", "poly", "bspline"):
        assert name in r.output
    assert (tmp_path / "artifacts" / "figures" / "tracking.png").stat().st_size > 10_000
    lookahead, tracks = read_tracks(out)
    np.testing.assert_array_equal(lookahead, [0.1, 0.2, 0.3, 0.5])
    flying = np.flatnonzero(read_scenarios(scenario_file).kind == 1).tolist()
    assert sorted(tracks) == ["bspline", "ekf", "ols", "poly"]
    for per in tracks.values():
        assert sorted(per) == flying
        tr = per[flying[0]]
        assert tr.p_pred.shape == (len(tr.t), 4, 3)


def test_one_estimator_only(scenario_file, tmp_path):
    out = tmp_path / "t.h5"
    r = _run("track", "--scenarios", scenario_file, "--out", out, "--estimator", "ekf")
    assert r.exit_code == 0, r.output
    assert sorted(read_tracks(out)[1]) == ["ekf"]


def _error_line(result) -> str:
    lines = [ln for ln in result.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, result.output
    return lines[0]


def test_a_file_of_another_schema_is_refused(tmp_path):
    other = tmp_path / "samples.h5"
    with h5py.File(other, "w") as f:
        f.attrs["schema"] = "dvi.samples/1"
    out = tmp_path / "tracks.h5"
    r = _run("track", "--scenarios", other, "--out", out)
    assert r.exit_code == 2
    assert "has schema 'dvi.samples/1'; expected dvi.scenarios/2 or dvi.scenarios/1" in _error_line(r)
    assert not out.exists() and not (tmp_path / "figures").exists()


def test_a_ball_behind_the_camera_is_refused(scenario_file, tmp_path):
    sc = read_scenarios(scenario_file)
    bad = tmp_path / "behind.h5"
    write_scenarios(bad, replace(sc, camera_pose=look_at((1.6, -2.6, 1.2), (1.6, -6.0, 1.2))))
    out = tmp_path / "tracks.h5"
    r = _run("track", "--scenarios", bad, "--out", out)
    assert r.exit_code == 2
    assert "the ball is behind the camera for its whole flight; nothing to track" in _error_line(r)
    assert not out.exists()


def test_non_finite_values_are_refused(scenario_file, tmp_path):
    sc = read_scenarios(scenario_file)
    p0 = sc.ball_p0.copy()
    i = int(np.flatnonzero(sc.kind == 1)[0])
    p0[i, 2] = np.nan
    bad = tmp_path / "nan.h5"
    write_scenarios(bad, replace(sc, ball_p0=p0))
    out = tmp_path / "tracks.h5"
    r = _run("track", "--scenarios", bad, "--out", out)
    assert r.exit_code == 2
    assert f"task {i}: a flying task needs a finite ball_p0 and ball_v0" in _error_line(r)
    assert not out.exists()


def test_bad_options_are_refused(scenario_file, tmp_path):
    out = tmp_path / "x.h5"
    r = _run("track", "--scenarios", scenario_file, "--out", out, "--estimator", "lstm")
    assert r.exit_code == 2 and "unknown estimator 'lstm'" in _error_line(r)
    r = _run("scenarios", "--count", 2, "--kind", "juggle", "--out", out)
    assert r.exit_code == 2 and "unknown scenario kind 'juggle'; valid: static, flying, mixed" in _error_line(r)
    r = _run("scenarios", "--count", 2, "--ball-speed", "fast", "--out", out)
    assert r.exit_code == 2 and "--ball-speed must be 2 comma-separated numbers" in _error_line(r)
    assert not out.exists()


def test_help_states_units():
    r = _run("scenarios", "--help")
    assert r.exit_code == 0
    for unit in ("m/s", "Hz", "degrees", "px"):
        assert unit in r.output


def test_the_figure_obeys_force_and_is_checked_before_the_tracks(scenario_file, tmp_path):
    out = tmp_path / "a" / "tracks.h5"
    (tmp_path / "a" / "figures").mkdir(parents=True)
    (tmp_path / "a" / "figures" / "tracking.png").write_bytes(b"keep me")
    r = _run("track", "--scenarios", scenario_file, "--out", out, "--estimator", "ekf")
    assert r.exit_code == 2
    assert (
        _error_line(r)
        == f"error: figure {tmp_path / 'a' / 'figures' / 'tracking.png'} exists; pass --force to overwrite it"
    )
    assert not out.exists() and (tmp_path / "a" / "figures" / "tracking.png").read_bytes() == b"keep me"
    r = _run("track", "--scenarios", scenario_file, "--out", out, "--estimator", "ekf", "--force")
    assert r.exit_code == 0, r.output
    assert out.is_file() and (tmp_path / "a" / "figures" / "tracking.png").stat().st_size > 10_000
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "figures").write_text("a file where the folder goes")
    r = _run("track", "--scenarios", scenario_file, "--out", tmp_path / "b" / "t.h5", "--estimator", "ekf")
    assert r.exit_code == 2 and "is not a folder" in _error_line(r)
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["figures"]


def test_out_onto_its_own_input_is_refused(scenario_file, tmp_path):
    copy = tmp_path / "sc.h5"
    shutil.copy(scenario_file, copy)
    before = copy.read_bytes()
    r = _run("track", "--scenarios", copy, "--out", copy, "--force")
    assert r.exit_code == 2
    assert _error_line(r) == f"error: {copy} is the input scenarios ({copy}); write the output to another path"
    assert copy.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["sc.h5"]


@pytest.mark.parametrize(
    "edit, text",
    [
        ({"kind": 7}, "dataset 'kind' row 0 is 7; expected 0 (static), 1 (flying) or 2 (joint goal)"),
        ({"time_limit": -1.0}, "dataset 'time_limit' row 0 is -1 s; values must be > 0 and <= 120 s"),
        ({"camera_rate": 0.0}, "attribute 'camera_rate' must be a finite number > 0 and <= 1000, got 0.0"),
    ],
)
def test_track_plan_and_evaluate_refuse_the_same_invalid_tasks_with_one_line(scenario_file, tmp_path, edit, text):
    bad = tmp_path / "bad.h5"
    shutil.copy(scenario_file, bad)
    with h5py.File(bad, "r+") as f:
        for name, value in edit.items():
            if name in f:
                arr = f[name][()]
                arr[0] = value
                f[name][...] = arr
            else:
                f.attrs[name] = value
    graph = tmp_path / "no-graph.h5"  # plan reads the scenarios before the graph
    for args in (
        ["track", "--scenarios", bad],
        ["plan", "--graph", graph, "--scenarios", bad],
        ["evaluate", "--scenarios", bad, "--methods", "direct"],
    ):
        r = _run(*args, "--out", tmp_path / "out" / "o.h5")
        assert r.exit_code == 2, r.output
        assert _error_line(r) == f"error: {bad}: {text}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.h5"]
