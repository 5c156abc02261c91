"""Choosing a method's free parameters from a grid: the rule every tuning in dvi uses.

A grid is a list of candidates (parameter dicts) written in order of preference, the simplest or
most conservative first. Each candidate is scored on the same items (throws, tasks): one number
per item. The choice is Breiman's one-standard-error rule (Hastie, Tibshirani, Friedman, *The
Elements of Statistical Learning*, 7.10) with a floor: find the best mean; every candidate whose
mean is worse by less than one standard error of its paired per-item difference to the best, or
by less than `rel_tol` (1%) of the best mean, is as good as the best on this data; of those, take
the first in the grid's order. The standard error covers the noise of the items; the 1% floor
covers differences that are consistent but too small to matter (on the estimators' dev throws a
smaller EKF process noise lowers D by 0.05% with a paired standard error of 0.01%, while the same
candidate's D differs by 2.5-4% between two sets of 200 dev throws). So a parameter moves from the
simplest value only when the data say so beyond their noise and by a margin that matters, and the
same code and seeds give the same choice.

`dvi.tuning.estimators` tunes the estimators with it (on generated dev throws, lower D is better);
`benchmarks/tune.py` uses it for the planners' per-call budgets too (catches per task,
`higher_is_better=True`). The package sits above tracking and tasks. Why baselines are tuned this way:
docs/tracking.md, "Tuning".
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from dvi.errors import InputError


@dataclass(frozen=True)
class Grid:
    """A named grid: candidates in order of preference (simplest first) and what the order means."""

    name: str
    candidates: tuple[dict, ...]
    order: str  # e.g. "more start frames first, then more process noise"
    higher_is_better: bool = False
    note: str = ""
    rel_tol: float = 0.01  # differences below this fraction of the best mean count as ties
    references: tuple[tuple[str, dict], ...] = ()  # (label, params) scored for comparison, never chosen

    def __post_init__(self) -> None:
        if not self.candidates:
            raise InputError(f"grid {self.name!r} has no candidates")


@dataclass
class GridResult:
    """Scores of every candidate (and reference) of `grid` and the one-standard-error choice."""

    grid: Grid
    scores: list[np.ndarray]  # per candidate, (n_items,) per-item scores
    mean: np.ndarray  # (n_candidates,)
    se: np.ndarray  # (n_candidates,) standard error of the paired difference to the best (0 for the best)
    best: int  # index of the best mean
    choice: int  # index of the chosen candidate
    tied: np.ndarray  # (n_candidates,) bool: within one standard error of the best
    reference_scores: list[np.ndarray] = field(default_factory=list)

    @property
    def chosen(self) -> dict:
        return dict(self.grid.candidates[self.choice])

    def rows(self) -> list[tuple[dict, float, float, str]]:
        """(params, mean, se, mark) per candidate; mark is 'chosen', 'best', 'tie' or ''."""
        out = []
        for j, params in enumerate(self.grid.candidates):
            mark = "chosen" if j == self.choice else "best" if j == self.best else "tie" if self.tied[j] else ""
            out.append((dict(params), float(self.mean[j]), float(self.se[j]), mark))
        return out


def one_se_choice(scores: Sequence[np.ndarray], higher_is_better: bool = False, rel_tol: float = 0.0):
    """(choice, best, mean, se, tied) of the one-standard-error rule over per-item score vectors.

    A candidate ties with the best when its mean is worse by at most max(one paired standard error,
    rel_tol * |best mean|). Items where any candidate has no score (NaN) are left out of every comparison.
    """
    s = np.asarray([np.asarray(x, dtype=float) for x in scores])
    if s.ndim != 2 or s.shape[1] == 0:
        raise InputError("every candidate needs a score for the same items")
    keep = np.all(np.isfinite(s), axis=0)
    if not keep.any():
        raise InputError("no item has a finite score for every candidate")
    s = s[:, keep]
    sign = -1.0 if higher_is_better else 1.0
    loss = sign * s  # lower is better from here on
    mean = loss.mean(axis=1)
    best = int(np.argmin(mean))
    diff = loss - loss[best]
    n = loss.shape[1]
    se = diff.std(axis=1, ddof=1) / np.sqrt(n) if n > 1 else np.zeros(len(loss))
    tied = diff.mean(axis=1) <= np.maximum(se, rel_tol * abs(mean[best])) + 1e-12
    choice = int(np.flatnonzero(tied)[0])
    return choice, best, sign * mean, se, tied


def run_grid(
    grid: Grid,
    score: Callable[[dict], np.ndarray],
    progress: Callable[[str], None] | None = None,
) -> GridResult:
    """Score every candidate and reference of `grid` with `score(params) -> (n_items,)` and choose."""
    scores = []
    for params in grid.candidates:
        scores.append(np.asarray(score(dict(params)), dtype=float))
        if progress:
            progress(f"{grid.name} {params}")
    refs = [np.asarray(score(dict(params)), dtype=float) for _, params in grid.references]
    choice, best, mean, se, tied = one_se_choice(scores, grid.higher_is_better, grid.rel_tol)
    return GridResult(grid, scores, mean, se, best, choice, tied, refs)
