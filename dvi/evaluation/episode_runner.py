"""One closed-loop episode of one task, judged (and optionally re-checked): the one way to run an episode.

`run_task` builds (or reuses) the method's planner, enters the loop through
`dvi.control.loop.run_episode`, judges the executed motion with `dvi.control.truth.judge`, re-checks a
success independently (`dvi.evaluation.recheck`) when asked, and returns an `EpisodeRecord`; an episode
that raises is recorded as a failure with its reason, never dropped. `dvi.evaluation.run.evaluate` and
the what-if benchmarks (`benchmarks/variants.py`, `benchmarks/frozen_clock.py`) all run through it.

Planners and scenario files are cached per process: a planner under everything that builds it (method,
graph files, settings, attribute overrides, clock), so a variant gets its own planner and no cached one is
ever changed; `clear_caches` empties both (a worker reused by another evaluation).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from dvi.control.loop import ControlOptions, run_episode
from dvi.control.truth import judge
from dvi.data.schema import read_scenarios
from dvi.errors import InputError
from dvi.evaluation.methods import MethodSpec, PlannerSettings, build_planner
from dvi.evaluation.recheck import recheck as recheck_episode
from dvi.evaluation.records import EpisodeRecord, PlanCalls, failure_class
from dvi.tracking.camera import camera_frames
from dvi.tracking.estimators import make_estimator

Clock = Callable[[], float]


def frozen_clock() -> float:
    """A planning clock that never advances: every planning call takes no simulated time."""
    return 0.0


@functools.cache
def load_scenarios(path: str):
    """The scenarios of file `path`, read once per process."""
    return read_scenarios(path)


_PLANNERS: dict[tuple, object] = {}


def _planner_key(
    spec: MethodSpec, graphs: Mapping[str, Path], settings: PlannerSettings, overrides: Mapping[str, Any], clock
) -> tuple:
    frozen = lambda d: tuple(sorted((k, repr(v)) for k, v in d.items()))  # noqa: E731
    return (
        spec.stem,
        frozen({k: str(v) for k, v in graphs.items()}),
        settings.ompl_budget_s,
        settings.graph_budget_s,
        settings.seed,
        settings.graph_edge_cost,
        frozen(settings.extra),
        frozen(overrides),
        clock,
    )


def planner_for(
    spec: MethodSpec,
    graphs: Mapping[str, Path],
    settings: PlannerSettings | None = None,
    overrides: Mapping[str, Any] | None = None,
    clock: Clock = time.perf_counter,
):
    """The planner of `spec` (settings default `PlannerSettings()`) with attributes `overrides` set (e.g.
    {"goal_alternatives": 16}), built once per process for each distinct set of arguments; an override the
    planner lacks is an InputError."""
    settings = settings or PlannerSettings()
    overrides = dict(overrides or {})
    key = _planner_key(spec, graphs, settings, overrides, clock)
    if key not in _PLANNERS:
        planner = build_planner(spec, dict(graphs), settings, clock)
        for name, value in overrides.items():
            if not hasattr(planner, name):
                raise InputError(f"planner {spec.stem!r} has no option {name!r}")
            setattr(planner, name, value)
        _PLANNERS[key] = planner
    return _PLANNERS[key]


def clear_caches() -> None:
    """Forget every cached planner and scenarios file of this process."""
    _PLANNERS.clear()
    load_scenarios.cache_clear()


def run_task(
    scenarios_path: str | Path,
    task: int,
    spec: MethodSpec,
    graphs: Mapping[str, Path],
    settings: PlannerSettings | None = None,
    options: ControlOptions = ControlOptions(),
    *,
    planner=None,
    planner_overrides: Mapping[str, Any] | None = None,
    estimator=None,
    frames=None,
    clock: Clock = time.perf_counter,
    recheck: bool = True,
) -> EpisodeRecord:
    """Episode `task` of the scenarios file under method `spec`, judged and (with `recheck`, if it succeeded)
    re-checked; never raises.

    `planner`: a planner object to use instead of the method's (cached) one; `planner_overrides`: attributes
    of the method's planner to set (a planner of its own, cached). `estimator` / `frames`: what a flying task
    is fed instead of the method's fresh estimator and the scenario camera's frames. `clock`: the planning
    clock (wall time by default; `frozen_clock` makes planning free)."""
    settings = settings or PlannerSettings()
    sc = load_scenarios(str(scenarios_path))
    q0 = np.asarray(sc.start_q[task], float)
    w0 = time.perf_counter()
    try:
        if planner is None:
            planner = planner_for(spec, graphs, settings, planner_overrides, clock)
        if int(sc.kind[task]) == 1:
            estimator = make_estimator(spec.estimator, sc, task) if estimator is None else estimator
            frames = camera_frames(sc, task) if frames is None else frames
        ep = run_episode(sc, task, planner, estimator, frames, options, clock)
        verdict = judge(sc, task, ep.t, ep.q)
        ok, why = recheck_episode(sc, task, ep.t, ep.q) if (recheck and verdict.success) else (verdict.success, "")
        # A success the independent re-check does not confirm is not recorded as one.
        success = verdict.success and ok
        if success:
            cls = ""
        elif ok or not verdict.success:
            cls = failure_class(verdict, ep.t, ep.q, ep.calls)
        else:
            cls = "re-check refused"
        return EpisodeRecord(
            task=task,
            success=success,
            collided=verdict.collided,
            catch_time=verdict.catch_time,
            min_clearance=verdict.min_clearance,
            closest=verdict.closest,
            t=ep.t,
            q=ep.q,
            calls=PlanCalls.of(ep.calls),
            failure_reason=verdict.reason if ok or not verdict.success else f"re-check refused: {why}",
            failure_class=cls,
            recheck_success=ok,
            recheck_reason=why,
            judge_success=verdict.success,
            wall_s=time.perf_counter() - w0,
        )
    except Exception as exc:  # an episode that crashes is a failure with its reason, never dropped
        reason = f"crashed: {type(exc).__name__}: {exc}".replace("\n", " ")[:300]
        return EpisodeRecord(
            task=task,
            success=False,
            collided=False,
            catch_time=float("nan"),
            min_clearance=float("nan"),
            closest=float("nan"),
            t=np.zeros(1),
            q=q0[None],
            calls=PlanCalls.empty(),
            failure_reason=reason,
            failure_class="crashed",
            recheck_success=False,
            recheck_reason=reason,
            judge_success=False,
            wall_s=time.perf_counter() - w0,
            crashed=True,
        )
