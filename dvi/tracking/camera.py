"""A fixed RGB-D camera: pinhole (u, v, Z) features of the ball, with noise, rate and latency.

Camera axes are OpenCV's (x right, y down, z forward); `pose` = world_T_camera (4x4).
A feature is the ball centre's pixel (u, v) and the depth Z (m) of the centre along the
optical axis (a detector reports the surface depth; adding the known ball radius along
the ray gives the centre's depth, so the model works with the centre throughout).
Noise: u and v get N(0, pixel_noise^2) px, Z gets N(0, (a + b Z^2)^2) m.
This is the EKF's measurement model, defined once: h = `Camera.measurement`, H =
`Camera.measurement_jacobian`, R = `Camera.noise_cov`. The task camera's numbers and the
`look_at` pose maths live one layer down, in `dvi.data.camera`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dvi.errors import InputError
from dvi.tracking.flight import flight_of

#: Depths (m) the camera measures: nearer or farther is a missing frame.
MIN_DEPTH = 0.1
MAX_DEPTH = 10.0
#: Smallest noise (px, m) the filters assume, so a noise-free camera still gives an invertible R.
PIXEL_FLOOR = 1e-3
DEPTH_FLOOR = 1e-5


@dataclass(frozen=True)
class Frame:
    """One camera frame: capture time and availability time (s), ball pixel (px) and depth (m).

    `valid` is False when the ball was out of the image or depth range; u, v, depth are NaN then.
    """

    t_capture: float
    t_available: float
    u: float
    v: float
    depth: float
    valid: bool

    @property
    def z(self) -> np.ndarray:
        """The measurement vector (u, v, Z), (3,)."""
        return np.array([self.u, self.v, self.depth])


class Camera:
    """Pinhole model of a scenarios file's camera."""

    def __init__(self, pose, intrinsics, resolution, rate: float, latency: float, pixel_noise: float, depth_noise):
        self.pose = np.asarray(pose, dtype=float).reshape(4, 4)
        self.fx, self.fy, self.cx, self.cy = (float(a) for a in np.asarray(intrinsics, dtype=float).reshape(4))
        self.width, self.height = (int(a) for a in np.asarray(resolution).reshape(2))
        self.rate, self.latency = float(rate), float(latency)
        self.pixel_noise = float(pixel_noise)
        self.depth_a, self.depth_b = (float(a) for a in np.asarray(depth_noise, dtype=float).reshape(2))
        values = [
            *self.pose.ravel(),
            self.fx,
            self.fy,
            self.cx,
            self.cy,
            self.rate,
            self.latency,
            self.pixel_noise,
            self.depth_a,
            self.depth_b,
        ]
        if not np.all(np.isfinite(values)):
            raise InputError("camera attributes must be finite")
        if self.rate <= 0 or self.latency < 0 or self.pixel_noise < 0 or min(self.depth_a, self.depth_b) < 0:
            raise InputError("camera_rate must be > 0 Hz; latency, pixel_noise and depth_noise must be >= 0")
        if self.fx <= 0 or self.fy <= 0 or self.width <= 0 or self.height <= 0:
            raise InputError("camera focal lengths and resolution must be > 0")
        self.rot = self.pose[:3, :3]  # world_R_camera
        self.origin = self.pose[:3, 3]
        if not np.allclose(self.rot.T @ self.rot, np.eye(3), atol=1e-6):
            raise InputError("camera_pose's rotation is not orthonormal")

    @classmethod
    def of(cls, scenarios) -> Camera:
        s = scenarios
        return cls(
            s.camera_pose,
            s.camera_intrinsics,
            s.camera_resolution,
            s.camera_rate,
            s.camera_latency,
            s.pixel_noise,
            s.depth_noise,
        )

    def to_camera(self, p: np.ndarray) -> np.ndarray:
        """World points (..., 3) -> camera-frame points (..., 3), m."""
        return (np.asarray(p, dtype=float) - self.origin) @ self.rot

    def project(self, p: np.ndarray) -> np.ndarray:
        """World points (..., 3) m -> features (..., 3): u, v (px), Z (m)."""
        c = self.to_camera(p)
        z = c[..., 2]
        return np.stack([self.fx * c[..., 0] / z + self.cx, self.fy * c[..., 1] / z + self.cy, z], axis=-1)

    def jacobian(self, p: np.ndarray) -> np.ndarray:
        """d(u, v, Z)/d(world position) at one point (3,) -> (3, 3)."""
        x, y, z = self.to_camera(p)
        d = np.array([[self.fx / z, 0.0, -self.fx * x / z**2], [0.0, self.fy / z, -self.fy * y / z**2], [0, 0, 1.0]])
        return d @ self.rot.T

    def measurement(self, x: np.ndarray) -> np.ndarray:
        """h(x) (3,): features (u, v px, Z m) of a state x (n,) whose first 3 entries are the ball centre (m)."""
        return self.project(np.asarray(x, dtype=float)[:3])

    def measurement_jacobian(self, x: np.ndarray) -> np.ndarray:
        """H = dh/dx (3, n) of `measurement`: `jacobian` in the position columns, 0 in the others."""
        x = np.asarray(x, dtype=float)
        h = np.zeros((3, len(x)))
        h[:, :3] = self.jacobian(x[:3])
        return h

    def back_project(self, features: np.ndarray) -> np.ndarray:
        """Features (..., 3) (u px, v px, Z m) -> world points (..., 3) m."""
        f = np.asarray(features, dtype=float)
        z = f[..., 2]
        c = np.stack([(f[..., 0] - self.cx) * z / self.fx, (f[..., 1] - self.cy) * z / self.fy, z], axis=-1)
        return c @ self.rot.T + self.origin

    def depth_std(self, z) -> np.ndarray:
        return self.depth_a + self.depth_b * np.asarray(z, dtype=float) ** 2

    def noise_cov(self, z: float) -> np.ndarray:
        """Measurement covariance R (3, 3) at depth z (m); floored (1e-3 px, 1e-5 m) so it stays invertible."""
        px = max(self.pixel_noise, PIXEL_FLOOR) ** 2
        return np.diag([px, px, max(float(self.depth_std(z)), DEPTH_FLOOR) ** 2])

    def first_seen(self, times: np.ndarray, p: np.ndarray) -> float | None:
        """The first of `times` (T,) s whose point of `p` (T, 3) m the camera sees; None if it sees none."""
        seen = np.flatnonzero(self.visible(p))
        return float(np.asarray(times)[seen[0]]) if len(seen) else None

    def visible(self, p: np.ndarray) -> np.ndarray:
        """World points (..., 3) -> (...) bool: inside the image and the depth range."""
        f = self.project(p)
        return (
            (f[..., 2] > MIN_DEPTH)
            & (f[..., 2] <= MAX_DEPTH)
            & (f[..., 0] >= 0)
            & (f[..., 0] < self.width)
            & (f[..., 1] >= 0)
            & (f[..., 1] < self.height)
        )


def frame_times(scenarios, task: int) -> np.ndarray:
    """Capture times (F,) s of task `task`: k / camera_rate for every k with t <= time_limit."""
    limit = float(scenarios.time_limit[task])
    rate = float(scenarios.camera_rate)
    if not (np.isfinite(limit) and limit > 0):
        raise InputError(f"task {task}: time_limit must be finite and > 0 s, got {limit}")
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(f"camera_rate must be finite and > 0 Hz, got {rate}")
    return np.arange(int(np.floor(limit * rate + 1e-9)) + 1) / rate


def camera_frames(scenarios, task: int, outlier_rate: float = 0.0) -> list[Frame]:
    """Every camera frame of flying task `task` from t = 0 to its time limit.

    Noise is seeded by `scenarios.seed[task]` alone. With `outlier_rate` > 0 that fraction of the
    valid frames is corrupted (depth from the background, or the detector locking onto
    something 20-60 px away), drawn from a separate stream so the ordinary noise is unchanged.
    """
    if not 0.0 <= outlier_rate < 1.0:
        raise InputError(f"outlier rate must be in [0, 1), got {outlier_rate}")
    cam = Camera.of(scenarios)
    times = frame_times(scenarios, task)
    p, _ = flight_of(scenarios, task).state(times)
    true = cam.project(p)
    ok = cam.visible(p)
    seed = int(scenarios.seed[task])
    rng = np.random.default_rng(seed)
    noise = rng.normal(size=(len(times), 3))
    meas = true.copy()
    meas[:, :2] += cam.pixel_noise * noise[:, :2]
    meas[:, 2] += cam.depth_std(true[:, 2]) * noise[:, 2]
    if outlier_rate > 0:
        orng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
        bad = orng.random(len(times)) < outlier_rate
        depth_bad = orng.random(len(times)) < 0.5
        scale = orng.uniform(1.3, 2.0, len(times))
        angle = orng.uniform(0, 2 * np.pi, len(times))
        jump = orng.uniform(20, 60, len(times))
        for j in np.flatnonzero(bad):
            if depth_bad[j]:
                meas[j, 2] = true[j, 2] * scale[j]
            else:
                meas[j, :2] += jump[j] * np.array([np.cos(angle[j]), np.sin(angle[j])])
    frames = []
    for j, t in enumerate(times):
        if ok[j]:
            frames.append(Frame(float(t), float(t + cam.latency), *map(float, meas[j]), True))
        else:
            frames.append(Frame(float(t), float(t + cam.latency), np.nan, np.nan, np.nan, False))
    return frames
