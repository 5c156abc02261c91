"""An evaluation's results as pandas tables: one row per episode, one row per planning call.

`episodes_frame` and `calls_frame` are built from the stored `MethodResult`s (`read_evaluation`); the report's
tables are group-bys of them, and `dvi evaluate --report DIR` writes them as `episodes.csv` and `calls.csv`
(columns and units in docs/evaluation.md). A method written by older dvi versions lacks some per-episode or
per-call arrays: those cells are empty (NaN), never guessed, except that `judge_success` and
`recheck_success` default to `success` (older files recorded confirmed successes only).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from dvi.data.schema import MethodResult
from dvi.evaluation.methods import spec_of

KINDS = ("static", "flying")  # scenario kind 0, 1


def _methods(results: dict[str, MethodResult]) -> pd.CategoricalDtype:
    return pd.CategoricalDtype(list(results), ordered=True)  # the evaluation's order, not alphabetical


def _cells(v: np.ndarray | None, n: int, dtype=object):
    """v, or n empty cells where the file did not store it (None)."""
    if v is None:
        return np.full(n, None if dtype is object else np.nan, dtype=dtype)
    return np.asarray(v)


def _or(v: np.ndarray | None, default: np.ndarray) -> np.ndarray:
    return default if v is None else v


def episodes_frame(results: dict[str, MethodResult], kind: np.ndarray) -> pd.DataFrame:
    """One row per (method, task): `kind` (static/flying), `run` (False: the task was not run), `success`,
    `collided`, `catch_time_s`, `min_clearance_m`, `closest_m`, `plans` (planning calls), `failure_class`,
    `failure_reason`, `judge_success`, `recheck_success`, `episode_wall_s`, `episode_sim_s`, and the method's
    `planner` (its name without the estimator) and `estimator` from the registry."""
    kind = np.asarray(kind)
    parts = []
    for name, r in results.items():
        s = len(r.success)
        spec = spec_of(name)
        parts.append(
            pd.DataFrame(
                {
                    "method": name,
                    "task": np.arange(s),
                    "kind": np.asarray(KINDS)[kind[:s].astype(int)],
                    "planner": spec.stem if spec else name,
                    "estimator": spec.estimator if spec else None,
                    "run": np.asarray(r.ran, bool),
                    "success": np.asarray(r.success, bool),
                    "collided": np.asarray(r.collided, bool),
                    "catch_time_s": np.asarray(r.catch_time, float),
                    "min_clearance_m": np.asarray(r.min_clearance, float),
                    "closest_m": _cells(r.closest, s, float),
                    "plans": np.asarray(r.replans, np.int64),
                    "failure_class": _cells(r.failure_class, s),
                    "failure_reason": _cells(r.failure_reason, s),
                    "judge_success": np.asarray(_or(r.judge_success, r.success), bool),
                    "recheck_success": np.asarray(_or(r.recheck_success, r.success), bool),
                    "episode_wall_s": _cells(r.episode_wall_s, s, float),
                    "episode_sim_s": _cells(r.episode_sim_s, s, float),
                }
            )
        )
    out = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=["method", "task", "kind"])
    out["method"] = out["method"].astype(_methods(results))
    out["kind"] = out["kind"].astype(pd.CategoricalDtype(KINDS, ordered=True))
    return out


def calls_frame(results: dict[str, MethodResult]) -> pd.DataFrame:
    """One row per planning call: `method`, `task`, `t_s` (simulated time of the call), `plan_ms` (its wall
    time), `reason` (what triggered it), `route` (what answered it, `dvi.planners.base.Route`, or why it
    failed) and `success`."""
    parts = []
    for name, r in results.items():
        n = len(r.plan_ms)
        ok = r.plan_success
        parts.append(
            pd.DataFrame(
                {
                    "method": name,
                    "task": np.asarray(r.plan_episode, np.int64),
                    "t_s": _cells(r.plan_t, n, float),
                    "plan_ms": np.asarray(r.plan_ms, float),
                    "reason": _cells(r.plan_reason, n),
                    "route": _cells(r.plan_route, n),
                    "success": pd.array(np.asarray(ok, bool) if ok is not None else [pd.NA] * n, dtype="boolean"),
                }
            )
        )
    out = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=["method", "task", "plan_ms"])
    out["method"] = out["method"].astype(_methods(results))
    return out


def success_rates(episodes: pd.DataFrame, mask: pd.Series | None = None) -> pd.DataFrame:
    """Per (method, kind): `rate` (success ratio over the tasks run; NaN where none) and `n` (tasks run)."""
    e = episodes[episodes["run"] & (True if mask is None else mask)]
    g = e.groupby(["method", "kind"], observed=False)["success"]
    return pd.DataFrame({"rate": g.mean().astype(float), "n": g.size()})


def method_summary(episodes: pd.DataFrame, calls: pd.DataFrame) -> pd.DataFrame:
    """Per method: success and tasks run per kind, planning time median / p95 (ms), calls per episode run,
    median catch time of successes (s), re-check agreement and counts."""
    rates = success_rates(episodes).unstack("kind")
    out = pd.DataFrame(index=episodes["method"].cat.categories)
    out.index.name = "method"
    for k in KINDS:
        out[f"{k}_n"] = rates["n"][k].astype(int)
        out[f"{k}_success"] = rates["rate"][k]
    ms = calls.groupby("method", observed=False)["plan_ms"]
    out["calls"] = ms.size()
    out["plan_ms_median"] = ms.median()
    out["plan_ms_p95"] = ms.quantile(0.95)  # linear interpolation, as np.percentile
    run = episodes[episodes["run"]].groupby("method", observed=False)
    out["replans_mean"] = run["plans"].mean()
    out["collided"] = run["collided"].sum().astype(int)
    caught = episodes[episodes["run"] & episodes["success"]].groupby("method", observed=False)
    out["catch_time_median_s"] = caught["catch_time_s"].median()
    by = episodes.assign(agree=episodes["judge_success"] & episodes["recheck_success"]).groupby(
        "method", observed=False
    )
    out["judged_successes"] = by["judge_success"].sum().astype(int)
    out["recheck_agree"] = by["agree"].sum().astype(int)  # successes by the loop's judge the re-check confirms
    out["successes"] = by["success"].sum().astype(int)
    return out


def markdown(frame: pd.DataFrame) -> str:
    """A GitHub markdown table of `frame`'s columns (cells as str; the index is not written)."""
    header = [str(c) for c in frame.columns]
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join(out)


def write_frames(results: dict[str, MethodResult], kind: np.ndarray, folder: Path) -> tuple[Path, Path]:
    """Write `episodes.csv` and `calls.csv` into `folder`; returns their paths."""
    paths = Path(folder) / "episodes.csv", Path(folder) / "calls.csv"
    episodes_frame(results, kind).to_csv(paths[0], index=False)
    calls_frame(results).to_csv(paths[1], index=False)
    return paths
