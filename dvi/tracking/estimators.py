"""Ball estimators behind one interface: the EKF, three regression baselines and the oracle.

Every estimator eats camera `Frame`s one at a time (`update`, invalid frames skipped),
says when it can answer (`ready`), and gives the ball centre at the latest frame's
capture time (`position`) and at any absolute times (`predict`). The baselines fit the
back-projected 3-D points of the last `window` valid frames (0 = every frame so far):

- `ols`: a straight line per axis (ordinary least squares),
- `poly`: a quadratic per axis (ordinary least squares),
- `bspline`: a cubic smoothing B-spline per axis (scipy `make_splrep`, weights from the
  camera noise model, smoothing s = number of points), extrapolated past the last frame.

`oracle` knows the true flight but still waits for the camera: it is ready from the first
valid frame and its clock is that frame's capture time.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from dvi.errors import InputError
from dvi.tracking.camera import Camera, Frame
from dvi.tracking.ekf import GATE, BallEKF
from dvi.tracking.flight import Flight, flight_of, propagate
from dvi.tracking.workspace import crossing

ESTIMATORS = ("ekf", "ols", "poly", "bspline", "oracle")
INIT_FLOOR = 1e-4  # m, std floor of a back-projected point in the EKF's initial fit
BASELINE_WINDOW = 20  # frames (1/3 s at 60 Hz) the regression baselines fit by default


@runtime_checkable
class Estimator(Protocol):
    name: str

    def reset(self) -> None: ...

    def update(self, frame: Frame) -> None: ...

    def ready(self) -> bool: ...

    def position(self) -> np.ndarray: ...

    def predict(self, t: np.ndarray) -> np.ndarray: ...


def _not_ready(name: str):
    return InputError(f"estimator {name!r} is not ready: it needs more valid camera frames")


def back_projection_cov(camera: Camera, p: np.ndarray, depth: float) -> np.ndarray:
    """Covariance (3, 3) m^2 of a back-projected point at world position p, from the pixel/depth noise."""
    j_inv = np.linalg.inv(camera.jacobian(p))
    return j_inv @ camera.noise_cov(depth) @ j_inv.T


class EkfEstimator:
    """`BallEKF` started from a gravity-aware weighted fit of its first `n_init` frames.

    n_init = 6 (0.1 s at 60 Hz): a 4-frame start (0.05 s) leaves a velocity std of ~0.7 m/s, whose
    early predictions of the catch region are 10-30 cm off and send the arm the wrong way; 6 frames
    measured better closed-loop interception on dev scenario sets (seeds 5-7)."""

    name = "ekf"

    def __init__(self, camera: Camera, g: float, k: float, q: float = 0.01, n_init: int = 6,
                 gate: float = GATE, max_rejects: int = 5, max_step: float = 0.02) -> None:  # fmt: skip
        self.camera, self.g, self.k = camera, float(g), float(k)
        self.q, self.n_init, self.gate, self.max_rejects, self.max_step = q, n_init, gate, max_rejects, max_step
        self.reset()

    def reset(self) -> None:
        self.ekf = BallEKF(self.camera, self.g, self.k, self.q, self.gate)
        self.t = np.nan
        self._pending: list[Frame] = []
        self._rejected: list[Frame] = []
        self.initialised = False
        self.rejections = 0

    def _fit(self, frames: list[Frame]):
        """Weighted least squares of p(t) = p0 + v0 tau + a tau^2 / 2 (tau from the last frame).

        a is gravity plus the drag at the fitted velocity (two passes), held constant over the
        few frames; a 0.1 mm floor on each point's std covers what that leaves out.
        Returns (x (6,), covariance (6, 6), chi-square of each frame's residual (n,)).
        """
        t_ref = frames[-1].t_capture
        pts, weights, taus = [], [], []
        for f in frames:
            p = self.camera.back_project(f.z)
            pts.append(p)
            weights.append(np.linalg.inv(back_projection_cov(self.camera, p, f.depth) + INIT_FLOOR**2 * np.eye(3)))
            taus.append(f.t_capture - t_ref)
        acc = np.array([0.0, 0.0, -self.g])
        for _ in range(2):
            n_mat, rhs, rows = np.zeros((6, 6)), np.zeros(6), []
            for p, w, tau in zip(pts, weights, taus):
                a = np.hstack([np.eye(3), tau * np.eye(3)])
                y = p - 0.5 * acc * tau**2
                n_mat += a.T @ w @ a
                rhs += a.T @ w @ y
                rows.append((a, w, y))
            cov = np.linalg.inv(n_mat)
            x = cov @ rhs
            acc = np.array([0.0, 0.0, -self.g]) - self.k * np.linalg.norm(x[3:]) * x[3:]
        chi2 = np.array([(y - a @ x) @ w @ (y - a @ x) for a, w, y in rows])
        return x, cov, chi2

    def _initialise(self, frames: list[Frame]) -> None:
        """Start from the fit of `frames` if it is consistent; else drop the worst frame and wait for more."""
        x, cov, chi2 = self._fit(frames)
        if chi2.max() > self.gate:  # an outlier among the first frames: do not start from it
            del frames[int(np.argmax(chi2))]
            return
        self.ekf.x = x
        self.ekf.P = 4.0 * cov + np.diag([0, 0, 0, 0.1, 0.1, 0.1])  # inflated: drag ignored, few frames
        self.t = frames[-1].t_capture
        self.initialised = True
        self._pending, self._rejected = [], []

    def update(self, frame: Frame) -> None:
        if not frame.valid:
            return
        if not self.initialised:
            self._pending.append(frame)
            self._pending = self._pending[-2 * self.n_init:]  # only recent frames describe the ball now
            if len(self._pending) >= self.n_init:
                self._initialise(self._pending)
            return
        dt = frame.t_capture - self.t
        if dt <= 0:
            return  # late or repeated frame
        steps = max(1, int(np.ceil(dt / self.max_step - 1e-9)))
        for _ in range(steps):
            self.ekf.predict(dt / steps)
        self.t = frame.t_capture
        if self.ekf.update(frame.z):
            self.rejections, self._rejected = 0, []
            return
        self.rejections += 1
        self._rejected.append(frame)
        if self.rejections >= self.max_rejects:  # the track is lost: start again from what we see now
            frames = self._rejected[-self.n_init:]
            self.reset()
            self._pending = list(frames)
            if len(self._pending) >= self.n_init:
                self._initialise(self._pending)

    def ready(self) -> bool:
        return self.initialised

    def position(self) -> np.ndarray:
        if not self.initialised:
            raise _not_ready(self.name)
        return self.ekf.x[:3].copy()

    def velocity(self) -> np.ndarray:
        if not self.initialised:
            raise _not_ready(self.name)
        return self.ekf.x[3:].copy()

    def predict(self, t: np.ndarray) -> np.ndarray:
        if not self.initialised:
            raise _not_ready(self.name)
        return _predict_flight(self.ekf.x[:3], self.ekf.x[3:], self.t, t, self.g, self.k)


def _predict_flight(p: np.ndarray, v: np.ndarray, t0: float, t, g: float, k: float) -> np.ndarray:
    """Drag-ballistic flight from (p, v) at t0 evaluated at absolute times t (H,) -> (H, 3)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    dt = t - t0
    out = np.empty((len(t), 3))
    ahead = dt >= 0
    if ahead.any():
        flight = Flight(p, v, g, k, horizon=float(dt[ahead].max()), step=0.01)
        out[ahead] = flight.state(dt[ahead])[0]
    for j in np.flatnonzero(~ahead):
        out[j] = propagate(p, v, float(dt[j]), g, k, step=0.005)[0]
    return out


class RegressionEstimator:
    """Polynomial least squares (degree 1 = `ols`, 2 = `poly`) on the last `window` back-projected points."""

    def __init__(self, name: str, camera: Camera, degree: int, window: int = BASELINE_WINDOW,
                 min_points: int | None = None) -> None:  # fmt: skip
        self.name, self.camera, self.degree, self.window = name, camera, degree, window
        self.min_points = min_points or degree + 2
        self.reset()

    def reset(self) -> None:
        self._t: list[float] = []
        self._p: list[np.ndarray] = []
        self._coef: np.ndarray | None = None
        self.t = np.nan

    def update(self, frame: Frame) -> None:
        if not frame.valid or (self._t and frame.t_capture <= self._t[-1]):
            return
        self._t.append(frame.t_capture)
        self._p.append(self.camera.back_project(frame.z))
        if self.window and len(self._t) > self.window:
            del self._t[0], self._p[0]
        self.t = frame.t_capture
        self._coef = None
        if self.ready():
            self._fit()

    def _fit(self) -> None:
        tau = np.asarray(self._t) - self.t
        a = np.vander(tau, self.degree + 1, increasing=True)
        self._coef = np.linalg.lstsq(a, np.asarray(self._p), rcond=None)[0]  # (degree + 1, 3)

    def ready(self) -> bool:
        return len(self._t) >= self.min_points

    def position(self) -> np.ndarray:
        return self.predict(np.array([self.t]))[0]

    def predict(self, t: np.ndarray) -> np.ndarray:
        if not self.ready():
            raise _not_ready(self.name)
        tau = np.atleast_1d(np.asarray(t, dtype=float)) - self.t
        return np.vander(tau, self.degree + 1, increasing=True) @ self._coef


class BsplineEstimator(RegressionEstimator):
    """Cubic smoothing B-spline per axis, weighted by the noise model, extrapolated past the last frame."""

    def __init__(self, camera: Camera, window: int = BASELINE_WINDOW, min_points: int = 6) -> None:
        super().__init__("bspline", camera, degree=3, window=window, min_points=min_points)

    def reset(self) -> None:
        super().reset()
        self._sd: list[np.ndarray] = []
        self._splines = None

    def update(self, frame: Frame) -> None:
        if frame.valid and not (self._t and frame.t_capture <= self._t[-1]):
            p = self.camera.back_project(frame.z)
            self._sd.append(np.sqrt(np.diag(back_projection_cov(self.camera, p, frame.depth))))
            if self.window and len(self._sd) > self.window:
                del self._sd[0]
        super().update(frame)

    def _fit(self) -> None:
        import warnings

        from scipy.interpolate import make_splrep

        t = np.asarray(self._t)
        p = np.asarray(self._p)
        sd = np.asarray(self._sd)
        with warnings.catch_warnings():  # FITPACK warns when s is not met exactly; the approximation is kept
            warnings.simplefilter("ignore", RuntimeWarning)
            self._splines = [make_splrep(t, p[:, a], w=1.0 / sd[:, a], k=3, s=float(len(t))) for a in range(3)]

    def predict(self, t: np.ndarray) -> np.ndarray:
        if not self.ready():
            raise _not_ready(self.name)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.stack([s(t, extrapolate=True) for s in self._splines], axis=-1)


class OracleEstimator:
    """The true flight, on the camera's clock: ready from the first valid frame."""

    name = "oracle"

    def __init__(self, flight: Flight) -> None:
        self.flight = flight
        self.reset()

    def reset(self) -> None:
        self.t = np.nan

    def update(self, frame: Frame) -> None:
        if frame.valid and not frame.t_capture <= self.t:
            self.t = frame.t_capture

    def ready(self) -> bool:
        return bool(np.isfinite(self.t))

    def position(self) -> np.ndarray:
        return self.predict(np.array([self.t]))[0]

    def predict(self, t: np.ndarray) -> np.ndarray:
        if not self.ready():
            raise _not_ready(self.name)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return self.flight.state(np.maximum(t, 0.0))[0]


def make_estimator(name: str, scenarios, task: int, window: int = BASELINE_WINDOW, q: float = 0.01) -> Estimator:
    """A fresh estimator `name` (one of `ESTIMATORS`) for flying task `task` of `scenarios`.

    `window` (frames, 0 = all) applies to the regression baselines, `q` ((m/s^2)^2 s) to the EKF.
    """
    if name not in ESTIMATORS:
        raise InputError(f"unknown estimator {name!r}; valid: {', '.join(ESTIMATORS)}")
    if not 0 <= task < len(scenarios.kind):
        raise InputError(f"task {task} is out of range: the scenarios file has {len(scenarios.kind)} tasks")
    if int(scenarios.kind[task]) != 1:
        raise InputError(f"task {task} is a static task; estimators track flying balls only")
    camera = Camera.of(scenarios)
    if name == "ekf":
        return EkfEstimator(camera, float(scenarios.gravity), float(scenarios.ball_drag), q=q)
    if name == "ols":
        return RegressionEstimator("ols", camera, degree=1, window=window)
    if name == "poly":
        return RegressionEstimator("poly", camera, degree=2, window=window)
    if name == "bspline":
        return BsplineEstimator(camera, window=window)
    return OracleEstimator(flight_of(scenarios, task))


def predicted_crossing(estimator: Estimator, t_from: float, horizon: float = 1.5, dt: float = 0.01):
    """Where the predicted path first enters the catch region after `t_from` (s).

    Returns (t_enter s, p_enter (3,) m, t_leave s) or None if it does not within `horizon` s.
    """
    times = t_from + np.arange(0.0, horizon + 1e-9, dt)
    pts = estimator.predict(times)
    window = crossing(times, pts)
    if window is None:
        return None
    t_in, t_out = window
    return t_in, pts[int(np.searchsorted(times, t_in))].copy(), t_out
