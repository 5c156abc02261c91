"""`dvi show`: a GIF (or one PNG frame) and a timeline for any (method, task); one-line errors, nothing half-written."""

from __future__ import annotations

import pytest
from PIL import Image
from typer.testing import CliRunner

from dvi.cli import app

runner = CliRunner()
TINY = ["--size", "128x96", "--fps", "8", "--speed", "1"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory, make_tiny_evaluation):
    return make_tiny_evaluation(tmp_path_factory.mktemp("show"))


def _run(*args):
    return runner.invoke(app, ["show", *map(str, args)])


def _one_error_line(r, code: int = 2) -> str:
    assert r.exit_code == code, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), r.output
    return lines[0]


def test_gif_and_timeline_beside_the_evaluation(tiny):
    ev, _ = tiny
    r = _run("--evaluation", ev, "--method", "dvae", "--task", 1, *TINY)
    assert r.exit_code == 0, r.output
    gif, timeline = ev.with_name("ev-dvae-task1.gif"), ev.with_name("ev-dvae-task1-timeline.png")
    assert f"wrote {gif}" in r.output and f"wrote {timeline}" in r.output and "failed: missed the ball" in r.output
    n = 1 + 7  # 0.8 s at 8 frames per simulated second: 0, 0.125, ..., 0.75, and the end
    assert f"({n} frames, 128x96)" in r.output
    with Image.open(gif) as im:
        assert im.n_frames == n and im.size == (128, 96)
    assert timeline.stat().st_size > 10_000
    assert not list(ev.parent.glob(".*tmp*"))  # no temporary left behind
    r = _run("--evaluation", ev, "--method", "dvae", "--task", 1, *TINY)  # exists: refused without --force
    assert "exists; pass --force" in _one_error_line(r)


def test_png_frame_of_an_older_file(tiny, tmp_path):
    ev, _ = tiny
    out = tmp_path / "still.png"
    r = _run("-e", ev, "-m", "old", "-t", 0, "-o", out, "--at", 0.25, "--no-timeline", *TINY)
    assert r.exit_code == 0, r.output
    assert "(1 frame, 128x96)" in r.output and "no plan_reason" in r.output
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size == (128, 96)
    assert not (tmp_path / "still-timeline.png").exists()


def test_bad_method_or_task_lists_the_valid_ones(tiny, tmp_path):
    ev, _ = tiny
    out = tmp_path / "x.gif"
    line = _one_error_line(_run("-e", ev, "-m", "warp", "-t", 0, "-o", out))
    assert line == f"error: no method 'warp' in {ev}; its methods: dvae, old"
    line = _one_error_line(_run("-e", ev, "-m", "dvae", "-t", 5, "-o", out))
    assert line == f"error: no episode 5 of method 'dvae' in {ev}; its tasks: 0-1"
    assert not out.exists() and not list(tmp_path.iterdir())


def test_other_bad_input_is_one_line(tiny, tmp_path, monkeypatch):
    ev, sc = tiny
    assert "has schema 'dvi.scenarios/2'" in _one_error_line(_run("-e", sc, "-m", "dvae", "-t", 0))
    assert "--size must be WIDTHxHEIGHT" in _one_error_line(_run("-e", ev, "-m", "dvae", "-t", 0, "--size", "big"))
    assert "--out must end in .gif" in _one_error_line(_run("-e", ev, "-m", "dvae", "-t", 0, "-o", tmp_path / "a.avi"))
    from dvi.evaluation import render

    monkeypatch.setattr(render, "find_ffmpeg", lambda: None)
    line = _one_error_line(_run("-e", ev, "-m", "dvae", "-t", 0, "-o", tmp_path / "a.mp4"))
    assert "needs ffmpeg" in line and not (tmp_path / "a.mp4").exists()


def test_gui_without_a_display_is_one_line(tiny, monkeypatch):
    ev, _ = tiny
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    line = _one_error_line(_run("-e", ev, "-m", "dvae", "-t", 0, "--gui"))
    assert "--gui needs a display" in line


def test_help_has_units():
    r = runner.invoke(app, ["show", "--help"])
    assert r.exit_code == 0 and "pixels" in r.output and "real time" in r.output
