from dataclasses import replace

import numpy as np
import pytest

from dvi.data.camera import default_camera_pose, look_at
from dvi.errors import InputError
from dvi.tracking.camera import Camera, camera_frames
from dvi.tracking.flight import ball_state


def _camera(**kw):
    args = {
        "pose": default_camera_pose(),
        "intrinsics": [385, 385, 320, 240],
        "resolution": [640, 480],
        "rate": 60,
        "latency": 0.02,
        "pixel_noise": 1.0,
        "depth_noise": [0.001, 0.0025],
    }
    args.update(kw)
    return Camera(**args)


def test_look_at_uses_opencv_axes():
    pose = look_at((0, -3, 1), (0, 0, 1))
    np.testing.assert_allclose(pose[:3, 2], [0, 1, 0], atol=1e-12)  # z forward
    np.testing.assert_allclose(pose[:3, 0], [1, 0, 0], atol=1e-12)  # x right
    np.testing.assert_allclose(pose[:3, 1], [0, 0, -1], atol=1e-12)  # y down
    cam = _camera(pose=pose)
    u, v, z = cam.project(np.array([0.0, 0.0, 1.0]))
    assert (u, v, z) == pytest.approx((320, 240, 3.0))
    u, v, _ = cam.project(np.array([0.1, 0.0, 1.2]))  # right and up of the centre
    assert u > 320 and v < 240


def test_project_and_back_project_are_inverse():
    cam = _camera()
    p = np.array([[0.5, 0.0, 0.5], [2.0, 0.4, 1.3], [1.0, -1.0, 0.2]])
    np.testing.assert_allclose(cam.back_project(cam.project(p)), p, atol=1e-12)


def _fd(fun, x, eps=1e-6):
    return np.stack([(fun(x + eps * e) - fun(x - eps * e)) / (2 * eps) for e in np.eye(len(x))], axis=1)


def test_measurement_jacobian_matches_finite_differences():
    cam = _camera()
    p = np.array([1.2, 0.3, 0.9])
    np.testing.assert_allclose(cam.jacobian(p), _fd(cam.project, p), rtol=1e-6, atol=1e-6)
    x = np.array([1.1, 0.3, 0.9, -4.0, 0.2, 1.0])  # the EKF's state (p, v): h sees only p
    np.testing.assert_array_equal(cam.measurement(x), cam.project(x[:3]))
    np.testing.assert_allclose(cam.measurement_jacobian(x), _fd(cam.measurement, x), rtol=1e-6, atol=1e-6)
    assert not cam.measurement_jacobian(x)[:, 3:].any()


def test_noise_cov_is_the_depth_model_with_floors():
    cam = _camera()
    np.testing.assert_allclose(cam.noise_cov(2.0), np.diag([1.0, 1.0, (0.001 + 0.0025 * 4.0) ** 2]), rtol=1e-12)
    quiet = _camera(pixel_noise=0.0, depth_noise=[0.0, 0.0])  # still invertible for the filters
    np.testing.assert_allclose(np.diag(quiet.noise_cov(2.0)), [1e-6, 1e-6, 1e-10], rtol=1e-12)


def test_bad_camera_is_refused():
    with pytest.raises(InputError, match="camera attributes must be finite"):
        _camera(rate=np.nan)
    with pytest.raises(InputError, match="not orthonormal"):
        _camera(pose=np.diag([2.0, 1, 1, 1]))


def test_frames_timing_noise_and_seed(throws):
    frames = camera_frames(throws, 0)
    times = np.array([f.t_capture for f in frames])
    np.testing.assert_allclose(np.diff(times), 1 / 60)
    assert times[0] == 0.0 and times[-1] <= throws.time_limit[0]
    np.testing.assert_allclose([f.t_available - f.t_capture for f in frames], 0.02)
    assert sum(f.valid for f in frames) > 0.8 * len(frames)
    again = camera_frames(throws, 0)
    assert [f.u for f in frames if f.valid] == [f.u for f in again if f.valid]  # seeded by the task's seed
    other = replace(throws, seed=throws.seed + 1)
    assert [f.u for f in camera_frames(other, 0) if f.valid] != [f.u for f in frames if f.valid]


def test_frame_noise_has_the_files_statistics(throws):
    cam = Camera.of(throws)
    du, dz = [], []
    many = replace(throws, time_limit=np.full(len(throws), 1.0))
    for i in range(len(throws)):
        for f in camera_frames(many, i):
            if f.valid:
                true = cam.project(ball_state(many, i, f.t_capture)[0])
                du += [f.u - true[0], f.v - true[1]]
                dz.append((f.depth - true[2]) / cam.depth_std(true[2]))
    assert np.std(du) == pytest.approx(1.0, rel=0.1)
    assert np.std(dz) == pytest.approx(1.0, rel=0.15)


def test_ball_behind_the_camera_gives_missing_frames(throws):
    flipped = look_at((1.6, -2.6, 1.2), (1.6, -5.0, 0.8))  # facing away from the throw
    sc = replace(throws, camera_pose=flipped)
    frames = camera_frames(sc, 0)
    assert not any(f.valid for f in frames)
    assert all(np.isnan(f.u) and np.isnan(f.depth) for f in frames)


def test_first_seen_is_the_first_point_inside_the_view():
    cam = _camera(pose=look_at((0, -3, 1), (0, 0, 1)))
    times = np.array([0.0, 0.1, 0.2, 0.3])
    behind = [0.0, -4.0, 1.0]  # behind the camera
    aside = [10.0, 0.0, 1.0]  # in front, far outside the image
    centre = [0.0, 0.0, 1.0]
    assert cam.first_seen(times, np.array([behind, aside, centre, centre])) == 0.2
    assert cam.first_seen(times, np.array([behind, aside, aside, behind])) is None
