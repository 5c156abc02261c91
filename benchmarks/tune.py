"""Tune every method's free parameters on dev throws and print each grid and its choice (the rule and the
grids: docs/tracking.md, "Tuning").

Run:  .venv/bin/python benchmarks/tune.py [--tuners ekf,ols,poly,bspline] [--count 40]
      [--seeds 5,6,7,8,9] [--check-seeds 10,11,12,13,14]

It generates its dev throws itself (`dvi scenarios --kind flying --count 40 --seed S`, seeded,
never the evaluation seeds 4242 / 4343), so a fresh clone reproduces the defaults: for each
tuner it prints the grid (mean criterion, one standard error of the paired difference to the
best, the choice), the choice's figure on the check seeds, and whether the choice is the
default in the code; it exits 1 if any choice differs from the code's defaults. The rule
(`dvi.tuning`): the first candidate in the grid's order (simplest first) within one standard
error, or 1%, of the best. About 4 minutes on one core for the four estimators.

The OMPL baselines' per-call budgets are tuned by closed-loop catches of dev throws (seeds 5, 6, 20
throws each by default; about 6 minutes on 2 cores for the four planners): `--tuners rrt,rrtstar,...`.

To add a tuner:
write a function `tune_<x>(args) -> Tuned` like `tune_estimators` below (a `dvi.tuning.Grid`
with `higher_is_better=True`, `run_grid` with a score that returns one number per task, and
the defaults it must reproduce) and register it in `TUNERS`.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dvi.tuning import GridResult


@dataclass
class Tuned:
    """One tuner's outcome: the grid's scores, the check figure of the choice, and the code's defaults."""

    result: GridResult
    criterion: str  # e.g. "D @ 0.3 s (m), mean per throw, 200 dev throws (seeds 5-9)"
    defaults: dict  # what the code uses now
    check: str = ""  # one line: the choice (and the old default) on the check items


def _fmt_params(p: dict) -> str:
    from dvi.tracking.estimators import describe_parameters

    return describe_parameters(p)


def print_grid(t: Tuned) -> None:
    r = t.result
    g = r.grid
    print(f"\n== {g.name}: {t.criterion}; {'higher' if g.higher_is_better else 'lower'} is better")
    print(f"   order of preference: {g.order}" + (f"; {g.note}" if g.note else ""))
    width = max(len(_fmt_params(p)) for p in g.candidates)
    for params, mean, se, mark in r.rows():
        print(f"   {_fmt_params(params):<{width}}  {mean:9.4f}  +{se:7.4f}  {mark}")
    for (label, _), s in zip(g.references, r.reference_scores):
        print(f"   reference, not eligible: {label}: {np.nanmean(s):.4f}")
    print(f"   choice: {_fmt_params(r.chosen)}  (best: {_fmt_params(g.candidates[r.best])}, {r.mean[r.best]:.4f})")
    if t.check:
        print(f"   check: {t.check}")
    same = r.chosen == t.defaults
    print(f"   the code's default: {_fmt_params(t.defaults)}  -> {'matches' if same else 'DIFFERS'}")


def tune_estimators(args) -> list[Tuned]:
    from dvi.tracking.estimators import DEFAULTS, RELEASE_FRAMES
    from dvi.tuning.estimators import GRIDS, ThrowSet, dev_throws, per_throw_d, tune_estimator

    names = [n for n in args.tuners if n in GRIDS]
    if not names:
        return []
    t0 = time.perf_counter()
    tune = ThrowSet(dev_throws(args.seeds, args.count))
    check = ThrowSet(dev_throws(args.check_seeds, args.count))
    print(
        f"dev throws: {len(tune)} to tune (seeds {_seeds(args.seeds)}), {len(check)} to check "
        f"(seeds {_seeds(args.check_seeds)}), generated in {time.perf_counter() - t0:.0f} s"
    )
    # The original defaults (the EKF's start clamped to the release frame, so that it answers there too).
    old = {
        "ekf": {"n_init": min(6, RELEASE_FRAMES), "q": 0.01},
        "ols": {"degree": 1, "window": 20},
        "poly": {"degree": 2, "window": 20},
    }
    out = []
    for name in names:
        t0 = time.perf_counter()
        result = tune_estimator(name, tune)
        chosen = result.chosen
        line = f"D @ 0.3 s {np.nanmean(per_throw_d(name, chosen, check)):.4f} (choice)"
        if name in old and old[name] != chosen:
            line += f", {np.nanmean(per_throw_d(name, old[name], check)):.4f} (before tuning: {_fmt_params(old[name])})"
        crit = f"D @ 0.3 s (m), mean per throw over {len(tune)} dev throws; {time.perf_counter() - t0:.0f} s"
        out.append(Tuned(result, crit, dict(DEFAULTS[name]), f"{line}, {len(check)} throws"))
        print_grid(out[-1])
    return out


#: Per-call budgets (s) tried for each OMPL planner in the closed loop, smallest first (a tie keeps the faster).
OMPL_GRID = (0.05, 0.1, 0.2, 0.5)


def tune_ompl(args) -> list[Tuned]:
    """Each OMPL baseline's per-call budget: the one that maximises catches of dev throws in the closed loop
    (its own planner + the EKF, as in `dvi evaluate`), not the largest."""
    import tempfile
    from pathlib import Path

    from dvi.data.schema import write_scenarios
    from dvi.evaluation.methods import OMPL_BUDGETS
    from dvi.evaluation.run import EvaluateConfig, evaluate
    from dvi.tuning import Grid, run_grid
    from dvi.tuning.estimators import dev_throws

    names = [n for n in args.tuners if n in OMPL_BUDGETS and n != "rrtconnect-st"]
    if not names:
        return []
    tmp = Path(tempfile.mkdtemp(prefix="dvi-tune-"))
    files = []
    for s, sc in zip(args.ompl_seeds, dev_throws(args.ompl_seeds, args.ompl_count)):
        files.append(tmp / f"throws-{s}.h5")
        write_scenarios(files[-1], sc)
    out = []
    for name in names:
        t0 = time.perf_counter()

        def catches(params: dict, name=name) -> np.ndarray:
            got = []
            for f in files:
                cfg = EvaluateConfig(
                    scenarios=f,
                    methods=(name,),
                    workers=args.workers,
                    seed=0,
                    ompl_budget_s=float(params["budget_s"]),
                    recheck=False,
                )
                got.append(evaluate(cfg)[name].success.astype(float))
            return np.concatenate(got)

        grid = Grid(
            f"{name} budget",
            tuple({"budget_s": b} for b in OMPL_GRID),
            "smallest budget first",
            higher_is_better=True,
            rel_tol=0.0,
        )
        result = run_grid(grid, catches)
        crit = (
            f"catches per throw, closed loop with the EKF, {len(result.scores[0])} dev throws "
            f"(seeds {_seeds(args.ompl_seeds)}); {time.perf_counter() - t0:.0f} s"
        )
        out.append(Tuned(result, crit, {"budget_s": OMPL_BUDGETS[name]}))
        print_grid(out[-1])
    return out


#: name -> (tuner function, the names it handles).
TUNERS: dict[str, tuple[Callable, tuple[str, ...]]] = {
    "estimators": (tune_estimators, ("ekf", "ols", "poly", "bspline")),
    "ompl": (tune_ompl, ("rrt", "rrtstar", "rrtconnect", "bitstar")),
}


def _seeds(s) -> str:
    return ",".join(str(x) for x in s)


def _ints(text: str) -> tuple[int, ...]:
    return tuple(int(x) for x in text.split(",") if x.strip())


def main() -> None:
    known = [n for _, names in TUNERS.values() for n in names]
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tuners", default=",".join(known), help=f"comma list of: {', '.join(known)}")
    ap.add_argument("--count", type=int, default=40, help="flying tasks per dev seed")
    ap.add_argument("--seeds", type=_ints, default=(5, 6, 7, 8, 9), help="dev seeds that choose")
    ap.add_argument("--check-seeds", type=_ints, default=(10, 11, 12, 13, 14), help="dev seeds that check")
    ap.add_argument("--ompl-seeds", type=_ints, default=(5, 6), help="dev seeds of the OMPL budget tuning")
    ap.add_argument("--ompl-count", type=int, default=20, help="flying tasks per dev seed for the OMPL tuning")
    ap.add_argument("--workers", type=int, default=2, help="episode workers of the OMPL tuning")
    args = ap.parse_args()
    args.tuners = [n.strip() for n in args.tuners.split(",") if n.strip()]
    unknown = sorted(set(args.tuners) - set(known))
    if unknown:
        ap.error(f"unknown tuner {unknown[0]!r}; valid: {', '.join(known)}")
    warnings.filterwarnings("ignore")
    t0 = time.perf_counter()
    results = []
    for fn, names in TUNERS.values():
        if set(names) & set(args.tuners):
            results += fn(args)
    print("\n== summary (choices; `matches` = the default in the code)")
    for t in results:
        same = t.result.chosen == t.defaults
        print(
            f"   {t.result.grid.name:8s} {_fmt_params(t.result.chosen):50s} "
            f"{t.result.mean[t.result.choice]:.4f}  {'matches' if same else 'DIFFERS from ' + _fmt_params(t.defaults)}"
        )
    print(f"total {time.perf_counter() - t0:.0f} s")
    sys.exit(0 if all(t.result.chosen == t.defaults for t in results) else 1)


if __name__ == "__main__":
    main()
