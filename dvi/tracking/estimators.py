"""Ball estimators behind one interface: the EKF, three regression baselines and the oracle.

Every estimator eats camera `Frame`s one at a time (`update`, invalid frames skipped),
says when it can answer (`ready`), and gives the ball centre at the latest frame's
capture time (`position`) and at any absolute times (`predict`). Every estimator but the
oracle gives its first answer after `RELEASE_FRAMES` (4) valid frames, 0.067 s at 60 Hz: the
EKF's start measured closed loop on dev throws (docs/tracking.md), and where `dvi track` starts comparing. The
baselines fit the back-projected 3-D points of the last `window` valid frames (0 = every
frame so far):

- `ols`: a straight line per axis (ordinary least squares; the paper's "OLS linear regression"),
- `poly`: a polynomial of degree >= 2 per axis (ordinary least squares),
- `bspline`: a least-squares B-spline per axis (weights from the camera noise model, interior
  knots every `knot_spacing` s counted back from the latest frame), continued past the latest
  frame by its second-order Taylor polynomial there, so an extrapolation grows at most like a
  ballistic flight (a cubic term extrapolated 0.3 s ahead amplifies the noise without bound).

Every free parameter's default is in `DEFAULTS`, chosen by `benchmarks/tune.py` on dev throws
(`dvi.tuning.estimators`; docs/tracking.md has the grids); `estimator_parameters(name)` returns
them for the records.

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
from dvi.world.workspace import crossing

ESTIMATORS = ("ekf", "ols", "poly", "bspline", "oracle")
INIT_FLOOR = 1e-4  # m, std floor of a back-projected point in the EKF's initial fit
#: Valid frames every estimator but the oracle waits for before its first answer (0.067 s at 60 Hz): it
#: sets which frames D scores, so it is not tuned by D (how it was chosen: docs/tracking.md).
RELEASE_FRAMES = 4

#: The defaults of every estimator's free parameters: what `benchmarks/tune.py` picks on dev throws
#: (criterion and rule in `dvi.tuning.estimators`; the grids and their figures in docs/tracking.md).
#: Units: q (m/s^2)^2 s, window frames (0 = all so far), knot_spacing s.
DEFAULTS: dict[str, dict] = {
    "ekf": {"n_init": 4, "q": 0.01},
    "ols": {"degree": 1, "window": 5},
    "poly": {"degree": 2, "window": 0},
    "bspline": {"degree": 2, "knot_spacing": 0.8, "window": 0},
    "oracle": {},
}
#: Where the defaults come from (for the records beside `estimator_parameters`).
PARAMETER_SOURCE = (
    "benchmarks/tune.py: dev throws dvi scenarios --kind flying --count 40 --seed 5..9, "
    "mean per-throw D at 0.3 s, simplest candidate within one standard error or 1% of the best"
)


def estimator_parameters(name: str) -> dict:
    """The default free parameters of estimator `name` (scalars: ints, floats, str), plus `release_frames`.

    What `make_estimator(name, ...)` uses when given no overrides; meant to be stored beside a
    method's results and printed in reports (`PARAMETER_SOURCE` says where they come from).
    """
    if name not in ESTIMATORS:
        raise InputError(f"unknown estimator {name!r}; valid: {', '.join(ESTIMATORS)}")
    out = dict(DEFAULTS[name])
    if name != "oracle":
        out["release_frames"] = RELEASE_FRAMES
    return out


def describe_parameters(params: dict) -> str:
    """'degree=2, window=all' style text of an estimator's parameters, for tables."""
    parts = []
    for k, v in params.items():
        if k == "window" and v == 0:
            v = "all"
        elif k == "knot_spacing":
            v = f"{v:g} s"
        elif isinstance(v, float):
            v = f"{v:g}"
        parts.append(f"{k}={v}")
    return ", ".join(parts)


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
    """`BallEKF` started from a gravity-aware weighted fit of its first `n_init` frames, with that fit's
    covariance, then filtering every frame; it answers (`ready`) from the `release_frames`-th valid frame
    on (`RELEASE_FRAMES`). Defaults: `DEFAULTS["ekf"]`; how they were chosen: docs/tracking.md.
    """

    name = "ekf"

    def __init__(
        self,
        camera: Camera,
        g: float,
        k: float,
        q: float | None = None,
        n_init: int | None = None,
        gate: float = GATE,
        max_rejects: int = 5,
        max_step: float = 0.02,
        release_frames: int = RELEASE_FRAMES,
    ) -> None:
        self.camera, self.g, self.k = camera, float(g), float(k)
        q = DEFAULTS["ekf"]["q"] if q is None else float(q)
        n_init = DEFAULTS["ekf"]["n_init"] if n_init is None else int(n_init)
        if not (np.isfinite(q) and q > 0):
            raise InputError(f"EKF process noise q must be > 0 (m/s^2)^2 s, got {q}")
        if not 3 <= n_init <= 100:
            raise InputError(f"EKF start frames n_init must be in 3..100, got {n_init}")
        self.q, self.n_init, self.gate, self.max_rejects, self.max_step = q, n_init, gate, max_rejects, max_step
        self.release = int(release_frames)
        self.reset()

    @property
    def params(self) -> dict:
        return {"n_init": self.n_init, "q": self.q, "release_frames": self.release}

    def reset(self) -> None:
        self.ekf = BallEKF(self.camera, self.g, self.k, self.q, self.gate)
        self.t = np.nan
        self._pending: list[Frame] = []
        self._rejected: list[Frame] = []
        self.initialised = False
        self.rejections = 0
        self.seen = 0  # valid frames since reset()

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
        self.ekf.P = cov  # the weighted fit's own covariance: the filter then continues that fit
        self.t = frames[-1].t_capture
        self.initialised = True
        self._pending, self._rejected = [], []

    def update(self, frame: Frame) -> None:
        if not frame.valid:
            return
        self.seen += 1
        if not self.initialised:
            self._pending.append(frame)
            self._pending = self._pending[-2 * self.n_init :]  # only recent frames describe the ball now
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
            frames, seen = self._rejected[-self.n_init :], self.seen
            self.reset()
            self._pending, self.seen = list(frames), seen
            if len(self._pending) >= self.n_init:
                self._initialise(self._pending)

    def ready(self) -> bool:
        return self.initialised and self.seen >= self.release

    def position(self) -> np.ndarray:
        if not self.ready():
            raise _not_ready(self.name)
        return self.ekf.x[:3].copy()

    def velocity(self) -> np.ndarray:
        if not self.ready():
            raise _not_ready(self.name)
        return self.ekf.x[3:].copy()

    def predict(self, t: np.ndarray) -> np.ndarray:
        if not self.ready():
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
    """Polynomial least squares (degree 1 = `ols`, >= 2 = `poly`) on the last `window` back-projected points.

    Ready after `release_frames` valid frames (and at least degree + 1 points in the window).
    """

    def __init__(
        self,
        name: str,
        camera: Camera,
        degree: int | None = None,
        window: int | None = None,
        release_frames: int = RELEASE_FRAMES,
    ) -> None:
        defaults = DEFAULTS.get(name, DEFAULTS["poly"])
        degree = defaults["degree"] if degree is None else int(degree)
        window = defaults["window"] if window is None else int(window)
        if not 1 <= degree <= 10:
            raise InputError(f"{name}: degree must be in 1..10, got {degree}")
        if window != 0 and not degree + 1 <= window <= 100_000:
            raise InputError(
                f"{name}: window must be 0 (all frames) or >= degree + 1 = {degree + 1} frames, got {window}"
            )
        self.name, self.camera, self.degree, self.window, self.release = (
            name,
            camera,
            degree,
            window,
            int(release_frames),
        )
        self.reset()

    @property
    def params(self) -> dict:
        return {"degree": self.degree, "window": self.window, "release_frames": self.release}

    def reset(self) -> None:
        self._t: list[float] = []
        self._p: list[np.ndarray] = []
        self._coef: np.ndarray | None = None
        self.t = np.nan
        self.seen = 0

    def _add(self, frame: Frame) -> np.ndarray | None:
        """Append the frame's back-projected point (None if the frame is invalid or not newer)."""
        if not frame.valid or (self._t and frame.t_capture <= self._t[-1]):
            return None
        p = self.camera.back_project(frame.z)
        self._t.append(frame.t_capture)
        self._p.append(p)
        if self.window and len(self._t) > self.window:
            del self._t[0], self._p[0]
        self.t = frame.t_capture
        self.seen += 1
        return p

    def update(self, frame: Frame) -> None:
        if self._add(frame) is not None and self.ready():
            self._fit()

    def _fit(self) -> None:
        tau = np.asarray(self._t) - self.t
        a = np.vander(tau, self.degree + 1, increasing=True)
        self._coef = np.linalg.lstsq(a, np.asarray(self._p), rcond=None)[0]  # (degree + 1, 3)

    def ready(self) -> bool:
        return self.seen >= self.release and len(self._t) >= self.degree + 1

    def position(self) -> np.ndarray:
        return self.predict(np.array([self.t]))[0]

    def predict(self, t: np.ndarray) -> np.ndarray:
        if not self.ready():
            raise _not_ready(self.name)
        tau = np.atleast_1d(np.asarray(t, dtype=float)) - self.t
        return np.vander(tau, self.degree + 1, increasing=True) @ self._coef


def end_anchored_knots(t0: float, t1: float, spacing: float, degree: int) -> np.ndarray:
    """Clamped knot vector on [t0, t1] with interior knots at t1 - spacing, t1 - 2 spacing, ... (> t0).

    Counting the knots back from the latest frame keeps the last piece `spacing` long, however many
    frames came before; the first piece is what is left (at least spacing / 2: a shorter remainder is
    merged into its neighbour).
    """
    n = int(np.floor((t1 - t0) / spacing - 0.5))  # interior knots, each leaving >= spacing / 2 before it
    inner = t1 - spacing * np.arange(max(n, 0), 0, -1)
    return np.concatenate([np.full(degree + 1, t0), inner, np.full(degree + 1, t1)])


def bspline_basis(x: np.ndarray, knots: np.ndarray, degree: int) -> np.ndarray:
    """B-spline basis (n, len(knots) - degree - 1) at x (n,) for a clamped knot vector (Cox-de Boor).

    The same numbers as `scipy.interpolate.BSpline.design_matrix` inside [knots[0], knots[-1]] (tested);
    outside, each x gets the polynomial of the nearest piece continued (scipy's `extrapolate=True`).
    """
    x = np.asarray(x, dtype=float)
    k = degree
    m = len(knots) - k - 1
    i = np.clip(np.searchsorted(knots, x, side="right") - 1, k, m - 1)  # knots[i] <= x < knots[i + 1]
    n_val = np.zeros((len(x), k + 1))
    n_val[:, 0] = 1.0
    left = np.empty((len(x), k + 1))
    right = np.empty((len(x), k + 1))
    for d in range(1, k + 1):
        left[:, d] = x - knots[i + 1 - d]
        right[:, d] = knots[i + d] - x
        saved = np.zeros(len(x))
        for r in range(d):
            temp = n_val[:, r] / (right[:, r + 1] + left[:, d - r])
            n_val[:, r] = saved + right[:, r + 1] * temp
            saved = left[:, d - r] * temp
        n_val[:, d] = saved
    out = np.zeros((len(x), m))
    rows = np.arange(len(x))[:, None]
    out[rows, i[:, None] - k + np.arange(k + 1)] = n_val
    return out


def end_derivatives(knots: np.ndarray, coef: np.ndarray, degree: int, order: int = 2) -> np.ndarray:
    """(order + 1, 3): value and derivatives up to `order` at the right end of a clamped spline.

    A clamped spline's value at its right end is its last coefficient; so is each derivative's, from
    the derivative's coefficients k (c[j+1] - c[j]) / (t[j+k+1] - t[j+1]) on the inner knots.
    """
    out = np.zeros((order + 1, coef.shape[1]))
    c, t, k = coef, knots, degree
    out[0] = c[-1]
    for d in range(1, order + 1):
        if k == 0:
            break
        c = k * (c[1:] - c[:-1]) / (t[k + 1 : k + len(c)] - t[1 : len(c)])[:, None]
        t, k = t[1:-1], k - 1
        out[d] = c[-1]
    return out


class BsplineEstimator(RegressionEstimator):
    """Weighted least-squares B-spline per axis, continued past the latest frame by a quadratic.

    Weights 1 / std of each back-projected coordinate (camera noise model). Interior knots every
    `knot_spacing` s counted back from the latest frame (`end_anchored_knots`). Beyond the latest
    frame t1 the prediction is p(t1) + p'(t1) dt + p''(t1) dt^2 / 2: for degree <= 2 that is the
    spline's own last piece, for degree 3 the cubic term is dropped, so the extrapolation stays
    bounded (it grows at most quadratically, like a ballistic flight). Defaults: `DEFAULTS["bspline"]`.
    """

    def __init__(
        self,
        camera: Camera,
        degree: int | None = None,
        knot_spacing: float | None = None,
        window: int | None = None,
        release_frames: int = RELEASE_FRAMES,
    ) -> None:
        d = DEFAULTS["bspline"]
        degree = d["degree"] if degree is None else int(degree)
        spacing = d["knot_spacing"] if knot_spacing is None else float(knot_spacing)
        if not 1 <= degree <= 5:
            raise InputError(f"bspline: degree must be in 1..5, got {degree}")
        if not (np.isfinite(spacing) and spacing > 0):
            raise InputError(f"bspline: knot_spacing must be > 0 s, got {spacing}")
        self.knot_spacing = spacing
        super().__init__("bspline", camera, degree=degree, window=window, release_frames=release_frames)

    @property
    def params(self) -> dict:
        return {
            "degree": self.degree,
            "knot_spacing": self.knot_spacing,
            "window": self.window,
            "release_frames": self.release,
        }

    def reset(self) -> None:
        super().reset()
        self._w: list[np.ndarray] = []
        self._knots: np.ndarray | None = None
        self._coef: np.ndarray | None = None  # (n_coef, 3)
        self._end: np.ndarray | None = None  # (3, 3): position, velocity, acceleration at self.t

    def update(self, frame: Frame) -> None:
        p = self._add(frame)
        if p is None:
            return
        self._w.append(1.0 / np.sqrt(np.diag(back_projection_cov(self.camera, p, frame.depth))))
        if self.window and len(self._w) > self.window:
            del self._w[0]
        if self.ready():
            self._fit()

    def _fit(self) -> None:
        t, p, w = np.asarray(self._t), np.asarray(self._p), np.asarray(self._w)
        k = self.degree
        knots = end_anchored_knots(float(t[0]), float(t[-1]), self.knot_spacing, k)
        basis = bspline_basis(t, knots, k)  # (n, n_coef)
        bw = basis[None] * w.T[:, :, None]  # (3, n, n_coef): each axis's weighted design
        a = np.swapaxes(bw, 1, 2) @ bw
        b = np.swapaxes(bw, 1, 2) @ (p.T * w.T)[:, :, None]
        try:
            coef = np.linalg.solve(a, b)[:, :, 0].T
        except np.linalg.LinAlgError:  # a knot span without frames: minimum-norm least squares
            coef = np.stack([np.linalg.lstsq(bw[j], p[:, j] * w[:, j], rcond=None)[0] for j in range(3)], axis=1)
        self._knots, self._coef = knots, coef
        self._end = end_derivatives(knots, coef, k, order=2)

    def predict(self, t: np.ndarray) -> np.ndarray:
        if not self.ready():
            raise _not_ready(self.name)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        dt = (t - self.t)[:, None]
        out = self._end[0] + self._end[1] * dt + 0.5 * self._end[2] * dt * dt
        inside = t < self.t  # within the data (or before it: the first piece continued)
        if inside.any():
            out[inside] = bspline_basis(t[inside], self._knots, self.degree) @ self._coef
        return out


class OracleEstimator:
    """The true flight, on the camera's clock: ready from the first valid frame."""

    name = "oracle"

    def __init__(self, flight: Flight) -> None:
        self.flight = flight
        self.reset()

    @property
    def params(self) -> dict:
        return {}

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


def make_estimator(
    name: str, scenarios, task: int, window: int | None = None, q: float | None = None, **params
) -> Estimator:
    """A fresh estimator `name` (one of `ESTIMATORS`) for flying task `task` of `scenarios`.

    Parameters not given take their tuned defaults (`DEFAULTS`, `estimator_parameters`): `window`
    (frames, 0 = all) applies to the regression baselines, `q` ((m/s^2)^2 s) to the EKF, and `params`
    to the named estimator only (ekf: n_init, q; ols / poly: degree, window; bspline: degree,
    knot_spacing, window; any but the oracle: release_frames), so `make_estimator(name, sc, i,
    **estimator_parameters(name))` is the default estimator; an unknown one is an InputError.
    """
    if name not in ESTIMATORS:
        raise InputError(f"unknown estimator {name!r}; valid: {', '.join(ESTIMATORS)}")
    if not 0 <= task < len(scenarios.kind):
        raise InputError(f"task {task} is out of range: the scenarios file has {len(scenarios.kind)} tasks")
    if int(scenarios.kind[task]) != 1:
        raise InputError(f"task {task} is a static task; estimators track flying balls only")
    params = dict(params)
    if window is not None and name in ("ols", "poly", "bspline"):
        params.setdefault("window", window)
    if q is not None and name == "ekf":
        params.setdefault("q", q)
    allowed = set(DEFAULTS[name]) | ({"release_frames"} if name != "oracle" else set())
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise InputError(
            f"estimator {name!r} has no parameter {', '.join(map(repr, unknown))}; "
            f"valid: {', '.join(sorted(allowed)) or 'none'}"
        )
    camera = Camera.of(scenarios)
    if name == "ekf":
        return EkfEstimator(camera, float(scenarios.gravity), float(scenarios.ball_drag), **params)
    if name in ("ols", "poly"):
        if name == "ols" and params.get("degree", 1) != 1:
            raise InputError("ols is the straight line (degree 1); use poly for degree >= 2")
        if name == "poly" and params.get("degree", 2) < 2:
            raise InputError("poly needs degree >= 2; degree 1 is ols")
        return RegressionEstimator(name, camera, **params)
    if name == "bspline":
        return BsplineEstimator(camera, **params)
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
