"""The episode renderer: camera maths against pybullet's, frame count and size, the arm fills the frame."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from dvi.errors import DviError
from dvi.evaluation.episode import load_episode
from dvi.evaluation.render import (
    Camera,
    EncoderError,
    NoDisplayError,
    RenderOptions,
    display_problem,
    frame_camera,
    frame_times,
    play_gui,
    render_frames,
    write_frames,
)

SMALL = RenderOptions(width=160, height=120, fps=10, speed=1.0)


@pytest.fixture(scope="module")
def episodes(tmp_path_factory, make_tiny_evaluation):
    ev, _ = make_tiny_evaluation(tmp_path_factory.mktemp("render"))
    return load_episode(ev, "dvae", 0), load_episode(ev, "dvae", 1)


def test_camera_matrices_are_pybullets():
    import pybullet

    cam = Camera(np.array([1.8, -1.2, 1.1]), np.array([0.3, 0.1, 0.4]), 40.0, 160, 120)
    view = pybullet.computeViewMatrix(cam.eye.tolist(), cam.target.tolist(), [0, 0, 1])
    proj = pybullet.computeProjectionMatrixFOV(40.0, 160 / 120, cam.near, cam.far)
    assert np.allclose(cam.gl(cam.view), view, atol=1e-5) and np.allclose(cam.gl(cam.projection), proj, atol=1e-5)
    px, front = cam.project(cam.target[None])
    assert front.all() and np.allclose(px, [[80, 60]])
    yaw, pitch, dist = cam.yaw_pitch_distance()  # the GUI's camera from the same eye and target
    gui = pybullet.computeViewMatrixFromYawPitchRoll(cam.target.tolist(), dist, yaw, pitch, 0, 2)
    assert np.allclose(gui, view, atol=1e-4)


def test_frame_times_cover_the_episode(episodes):
    ep = episodes[0]
    times = frame_times(ep, SMALL)
    assert times[0] == 0 and times[-1] == pytest.approx(ep.duration)
    assert len(times) == int(np.ceil(ep.duration / 0.1 - 1e-9)) + 1 and np.all(np.diff(times) > 0)
    slow = frame_times(ep, RenderOptions(fps=10, speed=0.5))
    assert len(slow) == 2 * len(times) - 1


def test_frames_have_the_size_and_the_arm_fills_them(episodes):
    for ep in episodes:
        times = [0.0, ep.duration]
        frames = render_frames(ep, SMALL, times=times)
        assert len(frames) == 2 and all(f.shape == (120, 160, 3) and f.dtype == np.uint8 for f in frames)
        bare = RenderOptions(width=160, height=120, overlays=False)
        with_arm = render_frames(ep, bare, times=times)
        empty = render_frames(ep, RenderOptions(width=160, height=120, overlays=False, show_arm=False), times=times)
        for a, b in zip(with_arm, empty):
            differ = np.abs(a.astype(int) - b.astype(int)).sum(axis=2) > 30
            assert differ.mean() > 0.05, differ.mean()  # the arm covers a sizeable part of the frame
        assert any(np.abs(f.astype(int) - a.astype(int)).sum() > 0 for f, a in zip(frames, with_arm))  # overlays


def test_ball_is_drawn_where_the_camera_projects_it(episodes):
    """The overlays (drawn with Camera.project) line up with what TinyRenderer draws."""
    from dvi.control.truth import target_positions
    from dvi.evaluation.render import EpisodeScene

    ep = episodes[1]
    cam = frame_camera(ep, 320, 240)
    scene = EpisodeScene(ep)
    try:
        for t in (0.4, 0.5):
            scene.pose(t)
            seg = np.asarray(
                scene.client.getCameraImage(
                    320, 240, cam.gl(cam.view), cam.gl(cam.projection), renderer=scene.p.ER_TINY_RENDERER
                )[4]
            ).reshape(240, 320)
            ys, xs = np.nonzero((seg & 0xFFFFFF) == scene.ball)
            assert len(xs) > 5
            (px,), front = cam.project(target_positions(ep.scenarios, ep.task, np.array([t])))
            assert front.all() and np.hypot(xs.mean() + 0.5 - px[0], ys.mean() + 0.5 - px[1]) < 1.5
    finally:
        scene.close()


def test_write_gif_png_and_mp4(episodes, tmp_path, monkeypatch):
    ep = episodes[0]
    frames = render_frames(ep, SMALL, times=[0.0, 0.2, 0.5])
    write_frames(frames, tmp_path / ".a.tmp", ".gif", fps=10)
    with Image.open(tmp_path / ".a.tmp") as im:
        assert im.format == "GIF" and im.n_frames == 3 and im.size == (160, 120)
    write_frames(frames, tmp_path / "a.png", ".png", fps=10)
    with Image.open(tmp_path / "a.png") as im:
        assert im.format == "PNG" and im.size == (160, 120)
    from dvi.evaluation import render

    monkeypatch.setattr(render, "find_ffmpeg", lambda: None)
    with pytest.raises(EncoderError, match="needs ffmpeg"):
        write_frames(frames, tmp_path / "a.mp4", ".mp4", fps=10)
    monkeypatch.undo()
    if render.find_ffmpeg() is not None:
        write_frames(frames, tmp_path / "b.mp4", ".mp4", fps=10)
        assert (tmp_path / "b.mp4").stat().st_size > 500


def test_gui_without_a_display_says_so(episodes, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    assert "needs a display" in display_problem()
    with pytest.raises(NoDisplayError, match="needs a display") as err:
        play_gui(episodes[0])
    assert isinstance(err.value, DviError) and err.value.exit_code != 0


@pytest.mark.skipif(display_problem() != "", reason="no display")
def test_gui_plays_where_there_is_a_display(episodes):
    assert play_gui(episodes[1], RenderOptions(speed=4.0, hold_s=0.0), loops=1) == 1


def test_bad_render_options():
    with pytest.raises(DviError, match="frame size"):
        RenderOptions(width=8, height=8)
    with pytest.raises(DviError, match="--speed"):
        RenderOptions(speed=0)
