"""Extended Kalman filter of a thrown ball from pinhole (u, v, Z) features, on filterpy's `ExtendedKalmanFilter`.

State x = (p, v) (6,): ball centre (m) and velocity (m/s) in the world frame. `BallEKF` is
filterpy's `ExtendedKalmanFilter` (x, P, F, H, Q, R, y, S, K; `predict`, `update`) with the
drag-ballistic process model plugged into `predict_x` (filterpy's own applies x = F x), a
gate on `update`, and x kept as (6,) rather than (6, 1).

Process model: one explicit-midpoint step of a = (0, 0, -g) - k |v| v over dt (exact for
gravity; F is its exact Jacobian); long predictions use the RK4 flight of `flight.py`. Process noise: white acceleration of
spectral density `q` ((m/s^2)^2 s), for unmodelled spin, wind and drag error.
Measurement model: the camera's (`Camera.measurement`, `measurement_jacobian`, `noise_cov`):
h(x) = (fx X/Z + cx, fy Y/Z + cy, Z) with (X, Y, Z) the centre in the camera frame, H = dh/dx,
R = diag(px^2, px^2, (a + b Z^2)^2) at the measured depth.
Gating: an update whose squared Mahalanobis distance y^T S^-1 y exceeds `gate` (chi-square, 3 dof)
is rejected as an outlier; `max_rejects` rejections in a row mean the track is lost and
the filter re-initialises from the next frames.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from dvi.tracking.camera import Camera

#: chi-square(3) quantile 0.9995: an honest frame is rejected once in 2000.
GATE = 17.73


def _drag_jac(a: float, b: float, c: float, k: float):
    """The 6 distinct entries of d a / d v = -k (|v| I + v v^T / |v|) (symmetric), as floats."""
    s = math.sqrt(a * a + b * b + c * c)
    if s == 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    m = -k / s
    return s, m * (s * s + a * a), m * (s * s + b * b), m * (s * s + c * c), m * a * b, m * a * c, m * b * c


def process_step(v: np.ndarray, dt: float, g: float, k: float):
    """One explicit-midpoint step of v' = a(v), p' = v, and its exact Jacobians, in plain floats.

    Returns (dp, v_new, Jp, Jv) with p_new = p + dp, d p_new / d v = Jp, d v_new / d v = Jv (3x3
    nested lists). The midpoint rule is exact for the gravity part; its drag error is ~1e-6 m
    per 1/60 s step at throw speeds (tests measure it), far below the camera noise.
    """
    a, b, c = float(v[0]), float(v[1]), float(v[2])
    h2 = 0.5 * dt
    s, xx, yy, zz, xy, xz, yz = _drag_jac(a, b, c, k)
    # midpoint velocity and its Jacobian J1 = I + dt/2 D(v) (symmetric)
    am, bm, cm = a - h2 * k * s * a, b - h2 * k * s * b, c - h2 * (k * s * c + g)
    j = ((1 + h2 * xx, h2 * xy, h2 * xz), (h2 * xy, 1 + h2 * yy, h2 * yz), (h2 * xz, h2 * yz, 1 + h2 * zz))
    sm, mxx, myy, mzz, mxy, mxz, myz = _drag_jac(am, bm, cm, k)
    d = ((mxx, mxy, mxz), (mxy, myy, myz), (mxz, myz, mzz))
    dv = (a + dt * (-k * sm * am) - a, b + dt * (-k * sm * bm) - b, c + dt * (-k * sm * cm - g) - c)
    jv = [
        [
            (1.0 if r == col else 0.0) + dt * (d[r][0] * j[0][col] + d[r][1] * j[1][col] + d[r][2] * j[2][col])
            for col in range(3)
        ]
        for r in range(3)
    ]
    jp = [[dt * j[r][col] for col in range(3)] for r in range(3)]
    return (dt * am, dt * bm, dt * cm), (a + dv[0], b + dv[1], c + dv[2]), jp, jv


def process_model(x: np.ndarray, dt: float, g: float, k: float) -> np.ndarray:
    """f(x, dt): the state (6,) after one step of dt s."""
    dp, v_new, _, _ = process_step(x[3:], dt, g, k)
    return np.array([x[0] + dp[0], x[1] + dp[1], x[2] + dp[2], *v_new])


def process_jacobian(x: np.ndarray, dt: float, g: float, k: float) -> np.ndarray:
    """F = df/dx (6, 6) of `process_model`."""
    _, _, jp, jv = process_step(x[3:], dt, g, k)
    f = np.eye(6)
    f[:3, 3:] = jp
    f[3:, 3:] = jv
    return f


def process_noise(dt: float, q: float) -> np.ndarray:
    """Q (6, 6) of white acceleration with spectral density q over dt."""
    out = np.zeros((6, 6))
    i = np.arange(3)
    out[i, i] = q * dt**3 / 3
    out[i, i + 3] = out[i + 3, i] = q * dt**2 / 2
    out[i + 3, i + 3] = q * dt
    return out


class BallEKF(ExtendedKalmanFilter):
    """filterpy's EKF of the ball state (x is (6,), not (6, 1)); `predict(dt)` and a gated `update(z)`."""

    def __init__(self, camera: Camera, g: float, k: float, q: float = 0.01, gate: float = GATE) -> None:
        super().__init__(dim_x=6, dim_z=3)
        self.camera, self.g, self.k, self.q, self.gate = camera, float(g), float(k), float(q), float(gate)
        self.x = np.zeros(6)
        self.y = np.zeros(3)
        self._dt = 0.0
        self._q_dt, self._q_cache = None, self.Q

    def predict(self, dt: float) -> None:
        """Propagate x by the drag-ballistic model over dt (s) and P by F, Q (dt takes the place of filterpy's u)."""
        self._dt = float(dt)
        self.F = process_jacobian(self.x, dt, self.g, self.k)
        if self._q_dt is None or abs(dt - self._q_dt) > 1e-9:  # Q depends on dt only: frames come at one rate
            self._q_cache, self._q_dt = process_noise(dt, self.q), dt
        self.Q = self._q_cache
        super().predict()

    def predict_x(self, u=0) -> None:
        """x = f(x, dt), the hook filterpy's `predict` calls (its own is the linear x = F x)."""
        self.x = process_model(self.x, self._dt, self.g, self.k)

    def update(self, z: np.ndarray, R: np.ndarray | None = None) -> bool:
        """Fuse one measurement z = (u, v, Z) (R defaults to the camera's at Z); False, x and P unchanged, if gated out."""
        z = np.asarray(z, dtype=float)
        self.R = self.camera.noise_cov(float(z[2])) if R is None else R
        x, P = self.x, self.P  # filterpy replaces them, never writes into them
        super().update(z, self.camera.measurement_jacobian, self.camera.measurement, R=self.R)
        if float(self.y @ self.SI @ self.y) > self.gate:
            self.x, self.P = x, P
            self.x_post, self.P_post = x.copy(), P.copy()
            return False
        return True
