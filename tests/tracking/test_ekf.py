from dataclasses import replace

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from dvi.tracking.camera import Camera, Frame
from dvi.tracking.ekf import (
    BallEKF, measurement_jacobian, measurement_model, process_jacobian, process_model, process_noise,
)  # fmt: skip
from dvi.tracking.estimators import make_estimator
from dvi.tracking.flight import ball_state, simulate

G, K = 9.81, 0.02


def _fd(fun, x, eps=1e-6):
    return np.stack([(fun(x + eps * e) - fun(x - eps * e)) / (2 * eps) for e in np.eye(len(x))], axis=1)


@pytest.mark.parametrize("x", [np.array([2.0, 0.1, 1.3, -4.0, 0.5, 2.5]), np.array([0.5, -0.2, 0.6, -3.0, 1.0, -4.0])])
@pytest.mark.parametrize("dt", [1 / 60, 0.05])
def test_process_jacobian_matches_finite_differences(x, dt):
    fd = _fd(lambda y: process_model(y, dt, G, K), x)
    np.testing.assert_allclose(process_jacobian(x, dt, G, K), fd, rtol=1e-7, atol=1e-9)


def test_process_model_tracks_the_reference_flight():
    """The filter's midpoint step drifts < 5e-6 m per 1/60 s step from the RK4 truth at throw speeds."""
    x = np.array([3.0, 0.2, 1.5, -5.0, 0.4, 3.0])
    y = x.copy()
    for _ in range(60):
        y = process_model(y, 1 / 60, G, K)
    p, v = simulate(x[:3], x[3:], [1.0], G, K, step=1e-4)
    assert np.linalg.norm(y[:3] - p[0]) < 60 * 5e-6
    assert np.linalg.norm(y[3:] - v[0]) < 60 * 5e-6


def test_measurement_jacobian_matches_finite_differences(throws):
    cam = Camera.of(throws)
    x = np.array([1.1, 0.3, 0.9, -4.0, 0.2, 1.0])
    fd = _fd(lambda y: measurement_model(y, cam), x)
    np.testing.assert_allclose(measurement_jacobian(x, cam), fd, rtol=1e-6, atol=1e-6)


def test_process_noise_is_the_white_acceleration_model():
    q = process_noise(0.1, 2.0)
    np.testing.assert_allclose(q[0, 0], 2.0 * 0.1**3 / 3)
    np.testing.assert_allclose(q[0, 3], 2.0 * 0.1**2 / 2)
    np.testing.assert_allclose(q[3, 3], 2.0 * 0.1)
    assert np.all(np.linalg.eigvalsh(q) >= -1e-15)


def test_one_step_equals_filterpys_extended_kalman_filter(throws):
    cam = Camera.of(throws)
    ours = BallEKF(cam, G, K, q=0.3)
    x0 = np.array([2.0, 0.1, 1.3, -4.0, 0.5, 2.5])
    p0 = np.diag([0.01, 0.02, 0.03, 0.5, 0.4, 0.3])
    ours.x, ours.P = x0.copy(), p0.copy()
    ref = ExtendedKalmanFilter(dim_x=6, dim_z=3)
    ref.x, ref.P = x0.reshape(6, 1).copy(), p0.copy()
    dt = 1 / 60
    ours.predict(dt)
    ref.F = process_jacobian(x0, dt, G, K)
    ref.Q = process_noise(dt, 0.3)
    ref.predict()  # filterpy applies x = F x: replace by the nonlinear propagation, as its docs advise
    ref.x = process_model(x0, dt, G, K).reshape(6, 1)
    np.testing.assert_allclose(ours.x, ref.x[:, 0], atol=1e-12)
    np.testing.assert_allclose(ours.P, ref.P, rtol=1e-10, atol=1e-14)
    z = cam.project(ours.x[:3]) + np.array([0.7, -0.4, 0.01])
    R = cam.noise_cov(z[2])
    assert ours.update(z, R)
    ref.update(z.reshape(3, 1), lambda x: measurement_jacobian(x[:, 0], cam),
               lambda x: measurement_model(x[:, 0], cam).reshape(3, 1), R=R)  # fmt: skip
    np.testing.assert_allclose(ours.x, ref.x[:, 0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ours.P, ref.P, rtol=1e-8, atol=1e-14)
    np.testing.assert_allclose(ours.y, ref.y[:, 0], atol=1e-10)


def test_ekf_on_noise_free_frames_converges_to_the_truth(throws):
    sc = replace(throws, pixel_noise=0.0, depth_noise=np.array([1e-9, 0.0]))
    cam = Camera.of(sc)
    ekf = make_estimator("ekf", sc, 0)
    ekf.ekf.P  # attribute names as filterpy's
    errors = []
    for t in np.arange(0.0, 0.9, 1 / 60):
        p, _ = ball_state(sc, 0, t)
        u, v, z = cam.project(p)
        ekf.update(Frame(t, t + 0.02, u, v, z, True))
        if ekf.ready():
            errors.append(np.linalg.norm(ekf.position() - p))
    assert errors[-1] < 1e-4
    _, v_true = ball_state(sc, 0, ekf.t)
    assert np.linalg.norm(ekf.velocity() - v_true) < 1e-3
    p_pred = ekf.predict(np.array([ekf.t + 0.3]))[0]
    assert np.linalg.norm(p_pred - ball_state(sc, 0, ekf.t + 0.3)[0]) < 1e-3


def test_gate_rejects_an_outlier_and_keeps_the_state(throws):
    cam = Camera.of(throws)
    ekf = BallEKF(cam, G, K)
    ekf.x = np.array([1.5, 0.0, 1.0, -4.0, 0.0, 1.0])
    ekf.P = np.diag([1e-4] * 3 + [1e-2] * 3)
    z = cam.project(ekf.x[:3]) + np.array([40.0, 0.0, 0.0])  # 40 px off: a wrong detection
    x_before, p_before = ekf.x.copy(), ekf.P.copy()
    assert not ekf.update(z)
    assert ekf.mahalanobis > ekf.gate
    np.testing.assert_array_equal(ekf.x, x_before)
    np.testing.assert_array_equal(ekf.P, p_before)
    assert ekf.update(cam.project(ekf.x[:3]) + np.array([0.5, 0.5, 0.005]))
