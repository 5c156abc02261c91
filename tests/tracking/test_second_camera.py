"""The second-camera what-if of `benchmarks/estimate_limit.py` (and `frozen_clock.py`): another camera's
frames, fused by the EKF, with their own noise."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from dvi.tracking.camera import Camera, camera_frames
from dvi.tracking.estimators import make_estimator
from dvi.tracking.flight import ball_state

_SPEC = importlib.util.spec_from_file_location(
    "estimate_limit", Path(__file__).resolve().parents[2] / "benchmarks" / "estimate_limit.py"
)
estimate_limit = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(estimate_limit)

BEHIND = (np.array([-1.5, 0.0, 2.0]), np.array([1.7, 0.0, 0.8]))  # depth along the front throws


def _errors_at(sc, second, lag: float) -> np.ndarray:
    """Per throw, the EKF's position error (m) at the frame `lag` s after its first answer."""
    out = []
    for i in range(len(sc.kind)):
        est, frames = make_estimator("ekf", sc, i), camera_frames(sc, i)
        others = camera_frames(second, i) if second is not None else [None] * len(frames)
        cam2 = Camera.of(second) if second is not None else None
        t_ready = None
        for frame, other in zip(frames, others):
            est.update(frame)
            if other is not None:
                estimate_limit.fuse(est, cam2, other)
            if est.ready() and t_ready is None:
                t_ready = frame.t_capture
            if t_ready is not None and frame.t_capture >= t_ready + lag - 1e-9:
                out.append(np.linalg.norm(est.position() - ball_state(sc, i, np.array([frame.t_capture]))[0][0]))
                break
    return np.array(out)


def test_the_second_camera_has_its_own_pose_and_noise(throw_scenarios):
    sc = throw_scenarios(2)
    two = estimate_limit.second_camera(sc, *BEHIND)
    assert np.allclose(Camera.of(two).origin, BEHIND[0])
    assert np.all(np.asarray(two.seed) != np.asarray(sc.seed))
    assert np.array_equal(two.ball_p0, sc.ball_p0) and np.array_equal(two.ball_v0, sc.ball_v0)
    a, b = camera_frames(sc, 0), camera_frames(two, 0)
    assert [f.t_capture for f in a] == [f.t_capture for f in b]
    noise_a = np.array([f.z for f in a if f.valid]) - Camera.of(sc).project(
        ball_state(sc, 0, np.array([f.t_capture for f in a if f.valid]))[0]
    )
    noise_b = np.array([f.z for f in b if f.valid]) - Camera.of(two).project(
        ball_state(two, 0, np.array([f.t_capture for f in b if f.valid]))[0]
    )
    k = min(len(noise_a), len(noise_b))
    assert abs(np.corrcoef(noise_a[:k, 0], noise_b[:k, 0])[0, 1]) < 0.5  # not the same draws


def test_a_crossing_second_camera_shrinks_the_ekf_error(throw_scenarios):
    sc = throw_scenarios(8, seed=3)
    one = _errors_at(sc, None, 0.1)
    two = _errors_at(sc, estimate_limit.second_camera(sc, *BEHIND), 0.1)
    assert len(one) == len(two) == 8
    assert np.median(two) < 0.8 * np.median(one), (one, two)


def test_fusing_a_frame_of_an_earlier_time_or_before_the_start_changes_nothing(throw_scenarios):
    sc = throw_scenarios(1)
    est, frames = make_estimator("ekf", sc, 0), camera_frames(sc, 0)
    cam = Camera.of(sc)
    estimate_limit.fuse(est, cam, frames[0])  # the filter has not started
    assert not est.initialised
    for f in frames[:8]:
        est.update(f)
    x, p = est.ekf.x.copy(), est.ekf.P.copy()
    estimate_limit.fuse(est, cam, frames[2])  # older than the filter's time
    assert np.array_equal(est.ekf.x, x) and np.array_equal(est.ekf.P, p)
    estimate_limit.fuse(est, cam, frames[7])  # a second look at the filter's own time: P shrinks
    assert np.trace(est.ekf.P) < np.trace(p)
