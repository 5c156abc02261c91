"""Extended Kalman filter of a thrown ball from pinhole (u, v, Z) features, in filterpy's conventions.

State x = (p, v) (6,): ball centre (m) and velocity (m/s) in the world frame. The names
follow `filterpy.kalman.ExtendedKalmanFilter` (x, P, F, H, Q, R, y, S, K; `predict`,
`update`), and one step gives the same numbers as filterpy's (tests check it), but it is
written out for 6-D so that predict + update stays well under 50 us, and `predict(dt)`
propagates the drag-ballistic model itself (filterpy's `predict()` only applies F).

Process model: one explicit-midpoint step of a = (0, 0, -g) - k |v| v over dt (exact for
gravity; F is its exact Jacobian); long predictions use the RK4 flight of `flight.py`. Process noise: white acceleration of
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

from dvi.tracking.camera import DEPTH_FLOOR, PIXEL_FLOOR, Camera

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
    jv = [[(1.0 if r == col else 0.0) + dt * (d[r][0] * j[0][col] + d[r][1] * j[1][col] + d[r][2] * j[2][col])
           for col in range(3)] for r in range(3)]  # fmt: skip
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

    def __init__(self, camera: Camera, g: float, k: float, q: float = 0.01, gate: float = GATE) -> None:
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
        self._q_dt, self._q_cache = None, self.Q

    def predict(self, dt: float) -> None:
        """Propagate x by the drag-ballistic model over dt (s) and P by F, Q."""
        x = self.x
        dp, v_new, jp, jv = process_step(x[3:], dt, self.g, self.k)
        self.x = np.array([x[0] + dp[0], x[1] + dp[1], x[2] + dp[2], v_new[0], v_new[1], v_new[2]])
        f = self.F
        f[:3, 3:] = jp
        f[3:, 3:] = jv
        if self._q_dt is None or abs(dt - self._q_dt) > 1e-9:  # Q depends on dt only: frames come at one rate
            self._q_cache, self._q_dt = process_noise(dt, self.q), dt
        self.Q = self._q_cache
        self.P = f @ self.P @ f.T + self.Q

    def update(self, z: np.ndarray, R: np.ndarray | None = None) -> bool:
        """Fuse one measurement z = (u, v, Z); False (and x, P unchanged) when the gate rejects it."""
        cam = self.camera
        X, Y, Z = ((self.x[:3] - cam.origin) @ cam.rot).tolist()
        iz = 1.0 / Z
        fx, fy = cam.fx, cam.fy
        dc = np.array([[fx * iz, 0.0, -fx * X * iz * iz], [0.0, fy * iz, -fy * Y * iz * iz], [0.0, 0.0, 1.0]])
        h3 = dc @ self._rot_t  # H's velocity columns are zero
        self.H[:, :3] = h3
        if R is None:
            sd = max(cam.depth_a + cam.depth_b * float(z[2]) ** 2, DEPTH_FLOOR)
            px = max(cam.pixel_noise, PIXEL_FLOOR) ** 2
            R = np.array([[px, 0.0, 0.0], [0.0, px, 0.0], [0.0, 0.0, sd * sd]])
        self.R = R
        self.y = y = np.array([z[0] - (fx * X * iz + cam.cx), z[1] - (fy * Y * iz + cam.cy), z[2] - Z])
        P = self.P
        pht = P[:, :3] @ h3.T
        self.S = S = h3 @ pht[:3] + R
        s_inv = _inv3(S)
        self.mahalanobis = float(y @ s_inv @ y)
        if self.mahalanobis > self.gate:
            return False
        self.K = K = pht @ s_inv
        self.x = self.x + K @ y
        # P - K S K^T (= filterpy's Joseph form for this optimal K, at a third of the cost), kept symmetric
        p_new = P - K @ pht.T
        self.P = 0.5 * (p_new + p_new.T)
        return True


def _inv3(m: np.ndarray) -> np.ndarray:
    """Inverse of a 3x3 matrix by its adjugate (np.linalg.inv costs ~5 us of overhead here)."""
    (a, b, c), (d, e, f), (g, h, i) = m.tolist()
    co0, co1, co2 = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * co0 + b * co1 + c * co2
    r = 1.0 / det
    return np.array([
        [co0 * r, (c * h - b * i) * r, (b * f - c * e) * r],
        [co1 * r, (a * i - c * g) * r, (c * d - a * f) * r],
        [co2 * r, (b * g - a * h) * r, (a * e - b * d) * r],
    ])
