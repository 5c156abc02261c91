"""Extended Kalman filter of a thrown ball from pinhole (u, v, Z) features, in filterpy's conventions.

State x = (p, v) (6,): ball centre (m) and velocity (m/s) in the world frame. The names
follow `filterpy.kalman.ExtendedKalmanFilter` (x, P, F, H, Q, R, y, S, K; `predict`,
`update`), and one step gives the same numbers as filterpy's (tests check it), but it is
written out for 6-D so that predict + update stays well under 50 us, and `predict(dt)`
propagates the drag-ballistic model itself (filterpy's `predict()` only applies F).

Process model: one RK4 step of a = (0, 0, -g) - k |v| v over dt; F is the exact Jacobian
of that step (chain rule through the four stages). Process noise: white acceleration of
spectral density `q` ((m/s^2)^2 s), for unmodelled spin, wind and drag error.
Measurement model: h(x) = (fx X/Z + cx, fy Y/Z + cy, Z) with (X, Y, Z) the centre in the
camera frame; H = dh/dx. R = diag(px^2, px^2, (a + b Z^2)^2).
Gating: an update whose Mahalanobis distance y^T S^-1 y exceeds `gate` (chi-square, 3 dof)
is rejected as an outlier; `max_rejects` rejections in a row mean the track is lost and
the filter re-initialises from the next frames.
"""

from __future__ import annotations

import math

import numpy as np

from dvi.tracking.camera import Camera

#: chi-square(3) quantile 0.9995: an honest frame is rejected once in 2000.
GATE = 17.73


def process_jacobian_blocks(v: np.ndarray, dt: float, g: float, k: float):
    """One RK4 step's velocity update and its Jacobians, for the velocity-only ODE v' = a(v).

    Returns (dp, v_new, Jp, Jv): p_new = p + dp, with d p_new / d v = Jp and d v_new / d v = Jv (3, 3).
    """
    eye = np.eye(3)

    def acc_and_jac(u):
        s = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
        a = -k * s * u
        a[2] -= g
        jac = -k * (s * eye + np.outer(u, u) / s) if s > 0 else np.zeros((3, 3))
        return a, jac

    h2 = 0.5 * dt
    a1, d1 = acc_and_jac(v)
    v2 = v + h2 * a1
    a2, d2 = acc_and_jac(v2)
    j2 = eye + h2 * d1  # d v2 / d v
    da2 = d2 @ j2
    v3 = v + h2 * a2
    a3, d3 = acc_and_jac(v3)
    j3 = eye + h2 * da2
    da3 = d3 @ j3
    v4 = v + dt * a3
    a4, d4 = acc_and_jac(v4)
    j4 = eye + dt * da3
    da4 = d4 @ j4
    dp = dt / 6.0 * (v + 2 * v2 + 2 * v3 + v4)
    v_new = v + dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
    jp = dt / 6.0 * (eye + 2 * j2 + 2 * j3 + j4)
    jv = eye + dt / 6.0 * (d1 + 2 * da2 + 2 * da3 + da4)
    return dp, v_new, jp, jv


def process_model(x: np.ndarray, dt: float, g: float, k: float) -> np.ndarray:
    """f(x, dt): the state (6,) after one RK4 step of dt s."""
    dp, v_new, _, _ = process_jacobian_blocks(np.asarray(x[3:], dtype=float), dt, g, k)
    return np.concatenate([x[:3] + dp, v_new])


def process_jacobian(x: np.ndarray, dt: float, g: float, k: float) -> np.ndarray:
    """F = df/dx (6, 6) of `process_model`."""
    _, _, jp, jv = process_jacobian_blocks(np.asarray(x[3:], dtype=float), dt, g, k)
    f = np.eye(6)
    f[:3, 3:] = jp
    f[3:, 3:] = jv
    return f


def process_noise(dt: float, q: float) -> np.ndarray:
    """Q (6, 6) of white acceleration with spectral density q over dt."""
    eye = np.eye(3)
    return q * np.block([[dt**3 / 3 * eye, dt**2 / 2 * eye], [dt**2 / 2 * eye, dt * eye]])


def measurement_model(x: np.ndarray, camera: Camera) -> np.ndarray:
    """h(x) (3,): u, v (px), Z (m) of the ball centre."""
    return camera.project(np.asarray(x[:3], dtype=float))


def measurement_jacobian(x: np.ndarray, camera: Camera) -> np.ndarray:
    """H = dh/dx (3, 6)."""
    h = np.zeros((3, 6))
    h[:, :3] = camera.jacobian(np.asarray(x[:3], dtype=float))
    return h


class BallEKF:
    """EKF of the ball state; attribute names as in filterpy's ExtendedKalmanFilter (x is (6,), not (6, 1))."""

    dim_x = 6
    dim_z = 3

    def __init__(self, camera: Camera, g: float, k: float, q: float = 0.5, gate: float = GATE) -> None:
        self.camera, self.g, self.k, self.q, self.gate = camera, float(g), float(k), float(q), float(gate)
        self.x = np.zeros(6)
        self.P = np.eye(6)
        self.F = np.eye(6)
        self.H = np.zeros((3, 6))
        self.Q = np.zeros((6, 6))
        self.R = np.eye(3)
        self.y = np.zeros(3)
        self.S = np.eye(3)
        self.K = np.zeros((6, 3))
        self.mahalanobis = 0.0
        self._rot_t = camera.rot.T.copy()
        self._eye6 = np.eye(6)

    def predict(self, dt: float) -> None:
        """Propagate x by the drag-ballistic model over dt (s) and P by F, Q."""
        v = self.x[3:]
        dp, v_new, jp, jv = process_jacobian_blocks(v, dt, self.g, self.k)
        self.x = np.concatenate([self.x[:3] + dp, v_new])
        f = self.F
        f[:3, 3:] = jp
        f[3:, 3:] = jv
        self.Q = process_noise(dt, self.q)
        self.P = f @ self.P @ f.T + self.Q

    def update(self, z: np.ndarray, R: np.ndarray | None = None) -> bool:
        """Fuse one measurement z = (u, v, Z); False (and no change) when the gate rejects it."""
        cam = self.camera
        c = (self.x[:3] - cam.origin) @ cam.rot
        X, Y, Z = c
        iz = 1.0 / Z
        hx = np.array([cam.fx * X * iz + cam.cx, cam.fy * Y * iz + cam.cy, Z])
        dc = np.array([[cam.fx * iz, 0.0, -cam.fx * X * iz * iz], [0.0, cam.fy * iz, -cam.fy * Y * iz * iz],
                       [0.0, 0.0, 1.0]])  # fmt: skip
        self.H[:, :3] = dc @ self._rot_t
        self.R = cam.noise_cov(z[2]) if R is None else R
        self.y = np.asarray(z, dtype=float) - hx
        H, P = self.H, self.P
        pht = P[:, :3] @ H[:, :3].T  # H has zeros in its velocity columns
        self.S = H[:, :3] @ pht[:3] + self.R
        s_inv = np.linalg.inv(self.S)
        self.mahalanobis = float(self.y @ s_inv @ self.y)
        if self.mahalanobis > self.gate:
            return False
        self.K = pht @ s_inv
        self.x = self.x + self.K @ self.y
        i_kh = self._eye6 - self.K @ H
        self.P = i_kh @ P @ i_kh.T + self.K @ self.R @ self.K.T  # Joseph form, as filterpy
        return True
