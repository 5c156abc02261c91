"""`dvi track`: run every estimator over every flying task's camera frames and score it.

At each valid frame (the time it becomes available, t = capture time + latency) an estimator
that is ready records its current estimate p_est(t) (its state carried forward over the
latency, so it is comparable with the true ball at t) and its predictions p_pred(t + h)
for each lookahead h.

Scores (against the true flight), over the frames where every estimator being compared is
ready and t + h <= time limit (later predictions cannot be used for a catch):
- `err[h]`: mean Euclidean prediction error (m) over frames and throws;
- `D[h]`: the paper's D = ||tau_oracle - tau_pred||_2 per throw, i.e. the L2 norm (m) of the
  stacked prediction errors of one throw, averaged over throws (`D_task` keeps each throw's).

Every estimator but the oracle answers from its 4th valid frame on (`RELEASE_FRAMES`), so the
scored frames are the same whichever estimators are compared, and `dvi.tuning.estimators` scores
one estimator alone with the same numbers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from dvi.data.schema import Scenarios, Track
from dvi.errors import InputError
from dvi.tracking.camera import Camera, Frame, camera_frames
from dvi.tracking.estimators import ESTIMATORS, Estimator, make_estimator
from dvi.tracking.flight import flight_of

DEFAULT_LOOKAHEAD = (0.1, 0.2, 0.3, 0.5)
COMPARED = ("ekf", "ols", "poly", "bspline")  # what `all` runs (the oracle is exact by definition)


@dataclass(frozen=True)
class TrackConfig:
    estimators: tuple[str, ...] = COMPARED
    lookahead: tuple[float, ...] = DEFAULT_LOOKAHEAD  # s
    window: int | None = None  # frames the regression baselines fit (0 = all; None = each one's tuned default)
    q: float | None = None  # EKF process noise, (m/s^2)^2 s (None = the tuned default)
    outlier_rate: float = 0.0  # fraction of frames the camera corrupts

    def __post_init__(self) -> None:
        for name in self.estimators:
            if name not in ESTIMATORS:
                raise InputError(f"unknown estimator {name!r}; valid: {', '.join(ESTIMATORS)}, all")
        if not self.estimators:
            raise InputError("no estimator given")
        la = np.asarray(self.lookahead, dtype=float)
        if la.size == 0 or not np.all(np.isfinite(la)) or (la < 0).any() or (la > 5).any():
            raise InputError(f"lookahead times must be in [0, 5] s, got {self.lookahead}")
        if self.window is not None and not 0 <= self.window <= 100_000:
            raise InputError(f"--window must be 0 (all frames) or a number of frames, got {self.window}")
        if self.q is not None and not (np.isfinite(self.q) and self.q > 0):
            raise InputError(f"--process-noise must be > 0, got {self.q}")
        if not 0.0 <= self.outlier_rate < 1.0:
            raise InputError(f"--outlier-rate must be in [0, 1), got {self.outlier_rate}")


@dataclass
class TrackResult:
    lookahead: np.ndarray  # (H,) s
    tracks: dict[str, dict[int, Track]]
    err: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (H,) mean error, m
    err_now: dict[str, float] = field(default_factory=dict)  # name -> mean error of p_est, m
    D: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (H,) mean per-throw D, m
    D_task: dict[str, dict[int, np.ndarray]] = field(default_factory=dict)  # name -> task -> (H,) D, m (NaN: none)
    params: dict[str, dict] = field(default_factory=dict)  # name -> the estimator's parameters
    frames_scored: int = 0
    tasks: list[int] = field(default_factory=list)


def validate_scenarios(sc: Scenarios) -> list[int]:
    """Flying task indices of `sc`, after refusing non-finite values and unseeable throws (InputError)."""
    try:
        Camera.of(sc)
    except InputError as exc:
        raise InputError(f"scenarios file: {exc}") from None
    for name in ("gravity", "ball_drag", "ball_radius", "catch_radius"):
        value = float(getattr(sc, name))
        if not np.isfinite(value) or value < 0:
            raise InputError(f"scenarios file: attribute {name!r} must be finite and >= 0, got {value}")
    kind = np.asarray(sc.kind)
    if not np.isin(kind, (0, 1)).all():
        raise InputError("scenarios file: 'kind' must be 0 (static) or 1 (flying)")
    for i in range(len(kind)):
        if not np.all(np.isfinite(sc.start_q[i])) or not np.isfinite(sc.time_limit[i]) or sc.time_limit[i] <= 0:
            raise InputError(f"task {i}: start_q and time_limit must be finite (time_limit > 0 s)")
        r = sc.obstacle_radius[i]
        used = ~np.isnan(r)
        if not (
            np.all(np.isfinite(sc.obstacle_p0[i][used]))
            and np.all(np.isfinite(sc.obstacle_v[i][used]))
            and np.all(r[used] > 0)
            and np.all(np.isfinite(r[used]))
        ):
            raise InputError(f"task {i}: an obstacle has a non-finite centre, velocity or radius")
        if kind[i] == 0 and not np.all(np.isfinite(sc.target[i])):
            raise InputError(f"task {i}: a static task needs a finite target")
        if kind[i] == 1 and not (np.all(np.isfinite(sc.ball_p0[i])) and np.all(np.isfinite(sc.ball_v0[i]))):
            raise InputError(f"task {i}: a flying task needs a finite ball_p0 and ball_v0")
    flying = [int(i) for i in np.flatnonzero(kind == 1)]
    cam = Camera.of(sc)
    for i in flying:
        times = np.arange(0.0, float(sc.time_limit[i]) + 1e-9, 1.0 / cam.rate)
        p, _ = flight_of(sc, i).state(times)
        if not cam.visible(p).any():
            depth = cam.to_camera(p)[:, 2]
            where = "behind the camera" if (depth <= 0).all() else "outside the camera's view"
            raise InputError(f"task {i}: the ball is {where} for its whole flight; nothing to track")
    return flying


def run_tracking(sc: Scenarios, cfg: TrackConfig, progress: Callable[[int], None] | None = None) -> TrackResult:
    """Tracks of every estimator on every flying task, and their scores."""
    flying = validate_scenarios(sc)
    if not flying:
        raise InputError("the scenarios file has no flying task to track")
    lookahead = np.asarray(cfg.lookahead, dtype=float)
    tracks: dict[str, dict[int, Track]] = {name: {} for name in cfg.estimators}
    params: dict[str, dict] = {}
    for i in flying:
        frames = camera_frames(sc, i, outlier_rate=cfg.outlier_rate)
        for name in cfg.estimators:
            est = make_estimator(name, sc, i, window=cfg.window, q=cfg.q)
            params.setdefault(name, est.params)
            tracks[name][i] = track_frames(est, frames, lookahead)
        if progress:
            progress(1)
    result = TrackResult(lookahead, tracks, tasks=flying, params=params)
    score(sc, result)
    return result


def track_frames(est: Estimator, frames: Sequence[Frame], lookahead: np.ndarray) -> Track:
    """Feed `frames` to `est`; at each valid frame it is ready for, its estimate at the time the frame
    becomes available (t = capture + latency) and its predictions at t + lookahead."""
    t, p_est, p_pred = [], [], []
    for f in frames:
        if not f.valid:
            continue
        est.update(f)
        if not est.ready():
            continue
        now = f.t_available
        pts = est.predict(np.concatenate([[now], now + lookahead]))
        t.append(now)
        p_est.append(pts[0])
        p_pred.append(pts[1:])
    return Track(np.asarray(t), np.asarray(p_est).reshape(-1, 3), np.asarray(p_pred).reshape(-1, len(lookahead), 3))


def score(sc: Scenarios, result: TrackResult) -> None:
    """Fill result.err, err_now and D (see the module docstring) from its tracks."""
    names = list(result.tracks)
    la = result.lookahead
    sq = {n: [[] for _ in la] for n in names}
    now_err = {n: [] for n in names}
    d_throw = {n: [[] for _ in la] for n in names}
    d_task = {n: {} for n in names}
    frames = 0
    for i in result.tasks:
        per = [result.tracks[n][i] for n in names]
        if any(len(tr.t) == 0 for tr in per):
            continue
        start = max(tr.t[0] for tr in per)  # every estimator is ready from here on
        limit = float(sc.time_limit[i])
        flight = flight_of(sc, i)
        for n, tr in zip(names, per):
            sel = tr.t >= start - 1e-9
            t = tr.t[sel]
            if n == names[0]:
                frames += len(t)
            now_err[n].extend(np.linalg.norm(tr.p_est[sel] - flight.state(t)[0], axis=1))
            d_task[n][i] = np.full(len(la), np.nan)
            for h, dh in enumerate(la):
                ok = t + dh <= limit + 1e-9
                if not ok.any():
                    continue
                e = np.linalg.norm(tr.p_pred[sel][ok, h] - flight.state(t[ok] + dh)[0], axis=1)
                sq[n][h].extend(e)
                d_throw[n][h].append(float(np.sqrt(np.sum(e**2))))
                d_task[n][i][h] = d_throw[n][h][-1]
    result.frames_scored = frames
    result.D_task = d_task
    for n in names:
        result.err[n] = np.array([np.mean(x) if x else np.nan for x in sq[n]])
        result.D[n] = np.array([np.mean(x) if x else np.nan for x in d_throw[n]])
        result.err_now[n] = float(np.mean(now_err[n])) if now_err[n] else np.nan


def error_vs_time(sc: Scenarios, result: TrackResult, h_index: int, bins: Sequence[float]) -> dict[str, np.ndarray]:
    """Mean prediction error (m) at lookahead h_index per bin of time-to-deadline (s), per estimator."""
    out = {}
    for n, per in result.tracks.items():
        sums, counts = np.zeros(len(bins) - 1), np.zeros(len(bins) - 1)
        dh = result.lookahead[h_index]
        for i, tr in per.items():
            if len(tr.t) == 0:
                continue
            limit = float(sc.time_limit[i])
            ok = tr.t + dh <= limit + 1e-9
            e = np.linalg.norm(tr.p_pred[ok, h_index] - flight_of(sc, i).state(tr.t[ok] + dh)[0], axis=1)
            b = np.digitize(tr.t[ok], bins) - 1
            inside = (b >= 0) & (b < len(sums))
            np.add.at(sums, b[inside], e[inside])
            np.add.at(counts, b[inside], 1)
        with np.errstate(invalid="ignore"):
            out[n] = sums / counts
    return out


def plot_tracking(sc: Scenarios, result: TrackResult, path, h_index: int | None = None) -> None:
    """Error vs time for each estimator (left) and one throw in 3-D with each estimator's prediction (right)."""
    import matplotlib  # matplotlib: slow to import, only for figures

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    la = result.lookahead
    if h_index is None:
        h_index = int(np.argmin(np.abs(la - 0.3)))
    fig = plt.figure(figsize=(12, 5))
    ax = fig.add_subplot(1, 2, 1)
    bins = np.arange(0.0, 1.3, 0.05)
    curves = error_vs_time(sc, result, h_index, bins)
    mid = 0.5 * (bins[1:] + bins[:-1])
    for n, c in curves.items():
        ax.plot(mid, c, marker=".", label=n)
    ax.set_yscale("log")
    ax.set_xlabel("time since release (s)")
    ax.set_ylabel(f"mean error of the {la[h_index]:.2f} s prediction (m)")
    ax.set_title(f"prediction error over {len(result.tasks)} throws")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()

    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    i = result.tasks[0]
    limit = float(sc.time_limit[i])
    flight = flight_of(sc, i)
    tt = np.linspace(0, limit, 200)
    p = flight.state(tt)[0]
    ax3.plot(p[:, 0], p[:, 1], p[:, 2], "k-", lw=2, label="true flight")
    cam = Camera.of(sc)
    pts = np.array([cam.back_project(f.z) for f in camera_frames(sc, i) if f.valid])
    if len(pts):
        ax3.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=4, c="grey", label="camera (back-projected)")
    for n, tr in result.tracks.items():
        tr = tr[i]
        if len(tr.t) == 0:
            continue
        j = int(np.searchsorted(tr.t, 0.5 * (tr.t[0] + limit)))  # a frame mid-way through the tracked flight
        j = min(j, len(tr.t) - 1)
        seg = np.vstack([tr.p_est[j], tr.p_pred[j]])
        ax3.plot(seg[:, 0], seg[:, 1], seg[:, 2], marker="o", ms=3, label=f"{n} at t={tr.t[j]:.2f} s")
    ax3.scatter([0], [0], [0], c="r", marker="^", s=40, label="robot base")
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_title(f"task {i}: predictions {', '.join(f'{h:g}' for h in la)} s ahead")
    ax3.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
