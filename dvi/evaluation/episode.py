"""One recorded episode of an evaluation, with everything needed to look at it (no re-simulation).

`load_episode(path, method, task)` reads one method's episode `task` from a `dvi.evaluation/1`
file (only that episode, not the whole file) and the scenarios file the evaluation names;
`episode_from_result` does the same from a `MethodResult` already in memory (the report).
The planning calls come from the per-method arrays `plan_t`, `plan_reason`, `plan_route`,
`plan_success` and `plan_goal` of `MethodResult` (see `dvi.evaluation.run.collect_result`); a file
written before one of them existed gives empty reasons / routes, NaN times or NaN goals, never an error.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dvi.data.artifact import open_h5, sha256_file
from dvi.data.schema import EVALUATION, MethodResult, Scenarios, method_datasets, method_result, read_scenarios
from dvi.errors import ArtifactError, InputError
from dvi.evaluation.records import PlanCalls


@dataclass(frozen=True)
class EpisodeView:
    """One executed episode: t (T,) s, q (T, 7) rad, its task's truth, outcome and planning calls."""

    method: str
    task: int
    scenarios: Scenarios
    t: np.ndarray
    q: np.ndarray
    success: bool
    collided: bool
    catch_time: float  # s, NaN if never
    failure_reason: str
    calls: PlanCalls
    method_attrs: dict

    @property
    def flying(self) -> bool:
        return int(self.scenarios.kind[self.task]) == 1

    @property
    def time_limit(self) -> float:
        return float(self.scenarios.time_limit[self.task])

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    def outcome(self) -> str:
        """'caught at 0.85 s' / 'reached at 1.20 s' or 'failed: <reason>'."""
        if self.success:
            verb = "caught" if self.flying else "reached"
            return f"{verb} at {self.catch_time:.2f} s" if np.isfinite(self.catch_time) else verb
        return f"failed: {self.failure_reason}" if self.failure_reason else "failed"

    def q_at(self, times: np.ndarray) -> np.ndarray:
        """(N, 7) rad: the executed configuration at times (N,) s (linear between stored samples)."""
        times = np.clip(np.asarray(times, float).reshape(-1), self.t[0], self.t[-1])
        return np.stack([np.interp(times, self.t, self.q[:, j]) for j in range(7)], axis=1)


def format_ids(ids) -> str:
    """[0, 1, 2, 5, 7, 8] -> '0-2, 5, 7-8'."""
    ids = sorted(int(i) for i in ids)
    if not ids:
        return "none"
    runs, start, prev = [], ids[0], ids[0]
    for i in ids[1:] + [None]:
        if i is not None and i == prev + 1:
            prev = i
            continue
        runs.append(str(start) if start == prev else f"{start}-{prev}")
        if i is not None:
            start = prev = i
    return ", ".join(runs)


def _or(value, n: int, fill, dtype) -> np.ndarray:
    """value as an array, or n copies of `fill` where the file did not store it (None)."""
    return np.asarray(value, dtype=dtype) if value is not None else np.full((n,) + np.shape(fill), fill, dtype=dtype)


def plan_calls(r: MethodResult, task: int) -> PlanCalls:
    """The planning calls of episode `task` of one method's results."""
    n = len(r.plan_episode)
    sel = np.asarray(r.plan_episode) == task
    t = _or(r.plan_t, n, np.nan, float)[sel]
    reason = _or(r.plan_reason, n, "", str)[sel]
    route = _or(r.plan_route, n, "", str)[sel]
    ok = _or(r.plan_success, n, True, bool)[sel]
    goal = _or(r.plan_goal, n, (np.nan,) * 3, float).reshape(-1, 3)[sel]
    ms = np.asarray(r.plan_ms, float)[sel] if len(r.plan_ms) == n else np.full(int(sel.sum()), np.nan)
    order = np.argsort(np.where(np.isfinite(t), t, np.inf), kind="stable")
    return PlanCalls(
        t[order],
        tuple(str(x) for x in reason[order]),
        tuple(str(x) for x in route[order]),
        ok[order],
        goal[order],
        ms[order],
    )


def episode_from_result(sc: Scenarios, name: str, r: MethodResult, task: int) -> EpisodeView:
    """The episode `task` of method `name` from results in memory; InputError listing the valid tasks."""
    if task not in r.episodes:
        raise InputError(f"method {name!r} has no episode {task}; its episodes: {format_ids(r.episodes)}")
    t, q = r.episodes[task]
    reason = str(r.failure_reason[task]) if r.failure_reason is not None else ""
    return EpisodeView(
        method=name,
        task=int(task),
        scenarios=sc,
        t=np.asarray(t, float).reshape(-1),
        q=np.asarray(q, float).reshape(-1, 7),
        success=bool(r.success[task]),
        collided=bool(r.collided[task]),
        catch_time=float(r.catch_time[task]),
        failure_reason=reason,
        calls=plan_calls(r, task),
        method_attrs=dict(r.attrs),
    )


def resolve_scenarios(evaluation: Path, named: str, override: Path | None, sha256: str) -> Path:
    """The scenarios file of an evaluation: `override`, else the path it names (as given, or beside the
    evaluation file or its folder's parent); its SHA-256 must be the one the evaluation recorded."""

    if override is not None:
        candidates = [Path(override)]
    else:
        p = Path(named)
        candidates = (
            [p]
            if p.is_absolute()
            else [p, evaluation.parent / p, evaluation.parent.parent / p, evaluation.parent / p.name]
        )
    found = next((c for c in candidates if c.is_file()), None)
    if found is None:
        raise ArtifactError(
            f"the scenarios file {candidates[0]} that {evaluation} names is missing; pass it with --scenarios"
        )
    if sha256 and sha256_file(found) != sha256:
        raise ArtifactError(f"{found} is not the scenarios file {evaluation} was made from (its SHA-256 differs)")
    return found


def load_episode(evaluation, method: str, task: int, scenarios=None) -> EpisodeView:
    """Episode `task` of `method` from a dvi.evaluation/1 file, reading that episode only.

    An unknown method or an episode that is not stored is an `InputError` whose one line lists
    the valid methods or tasks.
    """

    evaluation = Path(evaluation)
    with open_h5(evaluation, EVALUATION, check_stale=False) as f:
        methods = list(f["methods"])
        if method not in methods:
            raise InputError(f"no method {method!r} in {evaluation}; its methods: {', '.join(methods) or 'none'}")
        g = f["methods"][method]
        stored = [int(k) for k in g["episodes"]] if "episodes" in g else []
        if task not in stored:
            raise InputError(f"no episode {task} of method {method!r} in {evaluation}; its tasks: {format_ids(stored)}")

        e = g["episodes"][str(task)]
        result = method_result(method_datasets(g), {task: (e["t"][()], e["q"][()])}, dict(g.attrs))
        named = str(f.attrs.get("scenarios", ""))
        sha = str(f.attrs.get("scenarios_sha256", ""))
    sc_path = resolve_scenarios(evaluation, named, Path(scenarios) if scenarios is not None else None, sha)
    sc = read_scenarios(sc_path)
    if task >= len(sc):
        raise ArtifactError(f"{sc_path} has {len(sc)} tasks; {evaluation} has an episode {task}")
    return episode_from_result(sc, method, result, task)


def pick_failure(r: MethodResult, kind: np.ndarray) -> int | None:
    """A failed episode that ran (a flying one if any; the one with the most planning calls), else None."""
    failed = [
        int(i)
        for i in np.flatnonzero(~np.asarray(r.success, bool) & np.asarray(r.ran, bool))
        if int(i) in r.episodes and len(r.episodes[int(i)][0]) > 1
    ]
    if not failed:
        return None
    return max(failed, key=lambda i: (int(kind[i]) == 1, min(int(r.replans[i]), 8), -i))
