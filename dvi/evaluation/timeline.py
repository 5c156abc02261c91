"""The timeline of one episode: what happened when.

Against time, from the stored t, q and the task's truth only: the catch point's distance to
the ball (or target), with the catch radius; the smallest robot-obstacle clearance (exact
pybullet mesh distance to each obstacle sphere at its true position, at every stored step),
with the loop's replan threshold lambda_obs; each joint's speed as a fraction of its
datasheet limit (finite differences of q); and a vertical line at every planning call,
numbered, with its reason and route listed under the plots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dvi.control.truth import target_positions
from dvi.evaluation.episode import EpisodeView
from dvi.world.kinematics import catch_point
from dvi.world.limits import V_MAX
from dvi.world.panda import shared_world

#: Calls listed by name under the figure at most (the rest are counted).
MAX_LISTED = 24


@dataclass(frozen=True)
class TimelineSeries:
    """The curves of the timeline figure."""

    t: np.ndarray  # (T,) s
    distance: np.ndarray  # (T,) m, catch point to ball centre / target
    clearance: np.ndarray  # (T,) m, smallest robot-obstacle mesh distance; NaN without obstacles
    speed_t: np.ndarray  # (T-1,) s, midpoints of the steps
    speed_fraction: np.ndarray  # (T-1, 7) |dq/dt| / V_MAX


def timeline_series(ep: EpisodeView, world=None) -> TimelineSeries:
    """Distance, clearance and joint-speed fraction over the episode (exact mesh clearance, ~0.05 ms a pair)."""

    t, q = ep.t, ep.q
    dist = np.linalg.norm(catch_point(q) - target_positions(ep.scenarios, ep.task, t), axis=1)
    obstacles = ep.scenarios.obstacles(ep.task)
    centres = obstacles.centres_at(t)
    radii = obstacles.radii
    clear = np.full(len(t), np.nan)
    if len(radii):
        world = world or shared_world()
        for k in range(len(t)):
            world.set_q(q[k])
            clear[k] = min(world.sphere_distance(centres[k, m], float(radii[m])) for m in range(len(radii)))
    if len(t) > 1:
        h = np.maximum(np.diff(t), 1e-12)
        frac = np.abs(np.diff(q, axis=0)) / h[:, None] / V_MAX[None]
        mid = 0.5 * (t[1:] + t[:-1])
    else:
        frac, mid = np.zeros((0, 7)), np.zeros(0)
    return TimelineSeries(t, dist, clear, mid, frac)


def _stagger(xs: np.ndarray, min_gap: float) -> np.ndarray:
    """Row (0, 1, 2) of each label so that labels closer than min_gap in x do not overlap."""
    rows = np.zeros(len(xs), int)
    last = [-np.inf, -np.inf, -np.inf]
    for k, x in enumerate(xs):
        free = [r for r in range(3) if x - last[r] >= min_gap]
        rows[k] = free[0] if free else int(np.argmin(last))
        last[rows[k]] = x
    return rows


def make_timeline_figure(ep: EpisodeView, series: TimelineSeries | None = None):
    """The timeline figure of `ep` (three panels sharing the time axis: distance, clearance, joint speed), still
    open, and its series; the caller saves and closes it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    s = series or timeline_series(ep)
    calls = ep.calls
    timed = np.flatnonzero(np.isfinite(calls.t))
    listed = min(len(calls), MAX_LISTED)
    n_rows = (listed + 1) // 2 + (len(calls) > listed) + 1
    list_in = 0.15 * n_rows + 0.15  # inches under the plots for the list of calls
    height = 6.0 + list_in
    fig = plt.figure(figsize=(9, height))
    gs = fig.add_gridspec(
        3,
        1,
        height_ratios=[1.15, 1, 1],
        hspace=0.12,
        left=0.1,
        right=0.98,
        top=1 - 0.55 / height,
        bottom=(list_in + 0.5) / height,
    )
    axes = [fig.add_subplot(gs[k]) for k in range(3)]
    for ax in axes[1:]:
        ax.sharex(axes[0])
    t_end = max(ep.duration, 1e-3)
    what = "ball" if ep.flying else "target"
    radius = float(ep.scenarios.catch_radius)

    a = axes[0]
    a.plot(s.t, np.maximum(s.distance, 1e-3), color="tab:blue", lw=1.6, label=f"catch point to {what}")
    a.axhline(radius, color="tab:green", ls="--", lw=1, label=f"catch radius {100 * radius:.0f} cm")
    a.set_yscale("log")
    a.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    a.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    a.yaxis.set_minor_formatter(NullFormatter())
    a.set_ylabel(f"distance to {what} (m)")
    if np.isfinite(ep.catch_time):
        a.axvline(ep.catch_time, color="tab:green", lw=2, alpha=0.6)
        a.plot(
            [ep.catch_time],
            [max(float(np.interp(ep.catch_time, s.t, s.distance)), 1e-3)],
            "*",
            ms=14,
            color="tab:green",
            label=f"catch at {ep.catch_time:.2f} s",
        )
    a.legend(loc="upper right", fontsize=8)

    b = axes[1]
    if np.isfinite(s.clearance).any():
        b.plot(s.t, s.clearance, color="tab:red", lw=1.6, label="smallest robot-obstacle clearance")
        lam = ep.method_attrs.get("control_lambda_obs")
        if lam is not None and np.isfinite(float(lam)):
            b.axhline(float(lam), color="tab:orange", ls="--", lw=1, label=f"lambda_obs {100 * float(lam):.0f} cm")
        b.axhline(0.0, color="k", lw=0.8)
        hit = s.clearance < 0
        if hit.any():
            b.plot(s.t[hit], s.clearance[hit], "x", color="k", ms=4, label="contact")
        top = float(np.nanmax(s.clearance))
        b.set_ylim(min(-0.01, float(np.nanmin(s.clearance)) - 0.01), min(max(top, 0.1) * 1.05, 0.6))
        b.legend(loc="upper right", fontsize=8)
    else:
        b.text(0.5, 0.5, "no obstacles in this task", transform=b.transAxes, ha="center", va="center", color="0.4")
    b.set_ylabel("clearance (m)")

    c = axes[2]
    if len(s.speed_t):
        for j in range(7):
            c.plot(s.speed_t, s.speed_fraction[:, j], lw=0.7, alpha=0.55, label=f"q{j + 1}")
        c.plot(s.speed_t, s.speed_fraction.max(axis=1), color="k", lw=1.4, label="fastest joint")
        c.legend(loc="upper right", fontsize=7, ncol=4)
    c.axhline(1.0, color="tab:red", ls="--", lw=1)
    c.set_ylim(0, 1.1)
    c.set_ylabel("joint speed / limit")
    c.set_xlabel("time (s)")

    for ax in axes:
        for k in timed:
            ax.axvline(calls.t[k], color="tab:orange" if calls.success[k] else "tab:red", lw=0.8, alpha=0.7)
        if ep.time_limit <= t_end * 1.02:
            ax.axvline(ep.time_limit, color="0.3", ls=":", lw=1)
        ax.set_xlim(0, t_end * 1.01)
        ax.grid(alpha=0.25)
    for ax in axes[:2]:
        ax.tick_params(labelbottom=False)
    if len(timed):  # numbers above the top plot, staggered where calls come close together
        rows = _stagger(calls.t[timed], 0.035 * t_end)
        for k, row in zip(timed, rows):
            axes[0].annotate(
                str(k + 1),
                (calls.t[k], 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(0, 2 + 9 * row),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize=7,
                color="tab:orange" if calls.success[k] else "tab:red",
            )
    kind = "flying ball" if ep.flying else "static target"
    fig.suptitle(f"{ep.method}, task {ep.task} ({kind}): {ep.outcome()}", fontsize=11, y=0.995)

    if len(calls):
        entries = [
            f"{k + 1:>2}  {calls.t[k]:5.2f} s  {calls.label(k)}"
            if np.isfinite(calls.t[k])
            else f"{k + 1:>2}  (time not stored)  {calls.label(k)}"
            for k in range(listed)
        ]
        if len(calls) > listed:
            entries.append(f"... and {len(calls) - listed} more calls")
        half = (len(entries) + 1) // 2
        y = list_in / height
        fig.text(0.02, y, f"planning calls ({len(calls)}): time, reason -> route", fontsize=9, va="bottom")
        for col, chunk in enumerate((entries[:half], entries[half:])):
            fig.text(
                0.02 + 0.49 * col,
                y - 0.05 / height,
                "\n".join(chunk),
                va="top",
                ha="left",
                fontsize=7.5,
                family="monospace",
            )
    else:
        fig.text(0.02, list_in / height, "no planning calls recorded", fontsize=9, va="bottom")
    return fig, s


def timeline_figure(ep: EpisodeView, path, series: TimelineSeries | None = None, fmt: str = "png") -> TimelineSeries:
    """Write the timeline figure of `ep` to `path` (format `fmt`, so `path` may be a temporary name)."""
    import matplotlib.pyplot as plt  # matplotlib: slow to import

    fig, s = make_timeline_figure(ep, series)
    fig.savefig(path, dpi=100, format=fmt)
    plt.close(fig)
    return s
