from dataclasses import replace

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from dvi.tracking.camera import Camera, Frame
from dvi.tracking.ekf import BallEKF, process_jacobian, process_model, process_noise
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


def test_process_noise_is_the_integrated_white_acceleration():
    """Q = int_0^dt Phi(s) G q G^T Phi(s)^T ds, Phi the constant-velocity transition, G = (0, I)."""
    dt, q = 0.1, 2.0
    g_mat = np.vstack([np.zeros((3, 3)), np.eye(3)])

    def integrand(s):
        phi = np.eye(6)
        phi[:3, 3:] = s * np.eye(3)
        return phi @ g_mat @ (q * g_mat.T) @ phi.T

    # Simpson's rule is exact here: the integrand is quadratic in s
    ref = dt / 6 * (integrand(0.0) + 4 * integrand(dt / 2) + integrand(dt))
    np.testing.assert_allclose(process_noise(dt, q), ref, rtol=1e-12, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(process_noise(dt, q)) >= -1e-15)


def test_a_step_is_the_ekf_in_information_form(throws):
    """predict: x = f(x), P = F P F^T + Q; update (derived apart from filterpy's gain form):
    P+^-1 = P^-1 + H^T R^-1 H, x+ = x + P+ H^T R^-1 (z - h(x))."""
    cam = Camera.of(throws)
    ekf = BallEKF(cam, G, K, q=0.3)
    x0 = np.array([2.0, 0.1, 1.3, -4.0, 0.5, 2.5])
    p0 = np.diag([0.01, 0.02, 0.03, 0.5, 0.4, 0.3])
    ekf.x, ekf.P = x0.copy(), p0.copy()
    dt = 1 / 60
    ekf.predict(dt)
    f = process_jacobian(x0, dt, G, K)  # both Jacobians are checked against finite differences above
    x_prior = process_model(x0, dt, G, K)
    p_prior = f @ p0 @ f.T + process_noise(dt, 0.3)
    np.testing.assert_allclose(ekf.x, x_prior, atol=1e-12)
    np.testing.assert_allclose(ekf.P, p_prior, rtol=1e-12, atol=1e-15)
    z = cam.project(x_prior[:3]) + np.array([0.7, -0.4, 0.01])
    assert ekf.update(z)
    h = cam.measurement_jacobian(x_prior)
    r = np.diag([cam.pixel_noise**2, cam.pixel_noise**2, (cam.depth_a + cam.depth_b * z[2] ** 2) ** 2])
    info = np.linalg.inv(p_prior) + h.T @ np.linalg.inv(r) @ h
    p_post = np.linalg.inv(info)
    x_post = x_prior + p_post @ h.T @ np.linalg.inv(r) @ (z - cam.project(x_prior[:3]))
    np.testing.assert_allclose(ekf.R, r, rtol=1e-12)
    np.testing.assert_allclose(ekf.x, x_post, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ekf.P, p_post, rtol=1e-7, atol=1e-14)
    seen = cam.back_project(z)  # the update pulls the ball toward what the camera saw
    assert np.linalg.norm(ekf.x[:3] - seen) < np.linalg.norm(x_prior[:3] - seen)


def test_ekf_on_noise_free_frames_converges_to_the_truth(throws):
    sc = replace(throws, pixel_noise=0.0, depth_noise=np.array([1e-9, 0.0]))
    cam = Camera.of(sc)
    ekf = make_estimator("ekf", sc, 0)
    assert isinstance(ekf.ekf, ExtendedKalmanFilter)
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
    assert ekf.mahalanobis**2 > ekf.gate  # filterpy's mahalanobis is the distance, the gate its square
    np.testing.assert_array_equal(ekf.x, x_before)
    np.testing.assert_array_equal(ekf.P, p_before)
    assert ekf.update(cam.project(ekf.x[:3]) + np.array([0.5, 0.5, 0.005]))
