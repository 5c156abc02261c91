"""The estimators' grids and their criterion: where `DEFAULTS` in `estimators.py` come from
(docs/tracking.md, "Tuning").

Dev throws only: `dvi scenarios --kind flying --count 40 --seed S` for S in `TUNE_SEEDS` (5-9,
200 throws) choose, S in `CHECK_SEEDS` (10-14) check; the evaluation seeds (4242, 4343) are
refused. The criterion is the number `dvi track` reports: each throw's D at 0.3 s ahead (the L2
norm of its stacked prediction errors, `dvi.tracking.track.score`), over the frames from the 4th
valid one on (`RELEASE_FRAMES`: every candidate answers from there, so all are scored on the
same frames). The choice is the rule of `dvi.tuning` over the per-throw D: the first candidate,
in the grid's order (simplest or most conservative first), whose mean D is within one paired
standard error, or 1%, of the best.

What is not in a grid, and why:
- the release (4 frames): it decides which frames D scores, so D cannot choose it (fewer scored
  frames always give a smaller D); it is the EKF start measured closed loop;
- `ols` is the straight line by definition (the paper's "OLS linear regression") and `poly` has
  degree >= 2 (degree 1 is `ols`); the B-spline likewise has degree >= 2, so that it can
  represent the flight's constant gravity at all (a degree-1 spline is a piecewise `ols`; it is
  scored as a reference, never chosen);
- the EKF's gate and restart rule (outlier handling: these throws have no outliers).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from dvi.data.schema import Scenarios
from dvi.errors import InputError
from dvi.tasks.scenarios import ScenarioConfig, generate
from dvi.tracking.camera import Frame, camera_frames
from dvi.tracking.estimators import DEFAULTS, RELEASE_FRAMES, make_estimator
from dvi.tracking.track import TrackResult, score, track_frames
from dvi.tuning import Grid, GridResult, run_grid

TUNE_SEEDS = (5, 6, 7, 8, 9)
CHECK_SEEDS = (10, 11, 12, 13, 14)
DEV_COUNT = 40  # flying tasks per seed
EVALUATION_SEEDS = (4242, 4343)  # never used to choose anything
LOOKAHEAD = 0.3  # s, the horizon of the criterion D


def _product(**axes) -> tuple[dict, ...]:
    """Every combination of the axes, the first axis varying slowest (lexicographic preference)."""
    out = [{}]
    for key, values in axes.items():
        out = [{**c, key: v} for c in out for v in values]
    return tuple(out)


GRIDS: dict[str, Grid] = {
    "ekf": Grid(
        "ekf",
        _product(n_init=tuple(range(RELEASE_FRAMES, 2, -1)), q=(0.1, 0.03, 0.01, 0.003, 0.001, 0.0001)),
        order="more start frames first, then more process noise (trusts the model less)",
        note=f"n_init <= {RELEASE_FRAMES}: the filter must have started by the release frame",
    ),
    "ols": Grid(
        "ols",
        _product(degree=(1,), window=(0, 30, 20, 15, 10, 8, 6, 5, 4, 3)),
        order="longer window first (0 = all frames)",
        note="degree 1 by definition (degree >= 2 is poly)",
    ),
    "poly": Grid(
        "poly",
        _product(degree=(2, 3, 4), window=(0, 30, 20, 15, 10, 8, 6)),
        order="lower degree first, then longer window (0 = all frames)",
        note="degree >= 2 (degree 1 is ols)",
    ),
    "bspline": Grid(
        "bspline",
        _product(degree=(2, 3), knot_spacing=(0.8, 0.4, 0.2, 0.1, 0.05), window=(0, 30, 20, 10)),
        order="lower degree first, then fewer knots (wider spacing), then longer window",
        note="degree >= 2: a spline must be able to represent constant gravity",
        references=(
            ("degree 1, knots every 0.1 s", {"degree": 1, "knot_spacing": 0.1, "window": 0}),
            ("degree 1, knots every 0.05 s", {"degree": 1, "knot_spacing": 0.05, "window": 0}),
        ),
    ),
}


def dev_throws(
    seeds: Sequence[int],
    count: int = DEV_COUNT,
    progress: Callable[[int], None] | None = None,
) -> list[Scenarios]:
    """The tasks of `dvi scenarios --kind flying --count {count} --seed S` for each S (generated, not read)."""
    bad = sorted(set(seeds) & set(EVALUATION_SEEDS))
    if bad:
        raise InputError(f"seed {bad[0]} is an evaluation seed; tune on dev seeds only")
    out = []
    for s in seeds:
        out.append(generate(ScenarioConfig(kind="flying", count=count, seed=int(s))))
        if progress:
            progress(1)
    return out


@dataclass
class ThrowSet:
    """Scenario sets and their camera frames (computed once), in (set, task) order."""

    scenarios: list[Scenarios]
    frames: list[dict[int, list[Frame]]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.frames:
            self.frames = [
                {int(i): camera_frames(sc, int(i)) for i in np.flatnonzero(sc.kind == 1)} for sc in self.scenarios
            ]

    def __len__(self) -> int:
        return sum(len(f) for f in self.frames)


def per_throw_d(name: str, params: dict, throws: ThrowSet, lookahead: float = LOOKAHEAD) -> np.ndarray:
    """D at `lookahead` (m) of estimator `name` with `params`, per throw of `throws` (NaN: no frame scored).

    The same numbers as `dvi track --estimator name` with those parameters gives (`score`).
    """
    la = np.array([float(lookahead)])
    out = []
    for sc, frames in zip(throws.scenarios, throws.frames):
        tracks = {i: track_frames(make_estimator(name, sc, i, **params), f, la) for i, f in frames.items()}
        result = TrackResult(la, {name: tracks}, tasks=list(frames))
        score(sc, result)
        out.extend(result.D_task[name].get(i, np.full(1, np.nan))[0] for i in frames)
    return np.asarray(out, dtype=float)


def tune_estimator(name: str, throws: ThrowSet, progress: Callable[[str], None] | None = None) -> GridResult:
    """Score `GRIDS[name]` on `throws` and choose (one-standard-error rule)."""
    if name not in GRIDS:
        raise InputError(f"no grid for estimator {name!r}; valid: {', '.join(GRIDS)}")
    return run_grid(GRIDS[name], lambda params: per_throw_d(name, params, throws), progress)


def defaults_match(name: str, chosen: dict) -> bool:
    """Whether `chosen` equals the defaults in `estimators.DEFAULTS` (the values the code uses)."""
    return {k: DEFAULTS[name][k] for k in chosen} == chosen and set(DEFAULTS[name]) == set(chosen)
