"""Closed-loop evaluation: every method on every task, judged by the success rule, re-checked.

`evaluate(config)` returns {method name: MethodResult} in the `dvi.evaluation/1` layout.
Each episode runs through `dvi.evaluation.episode_runner.run_task`: `dvi.control.loop.run_episode`
with a fresh estimator, judged by `dvi.control.truth.judge`, its successes re-checked independently
(`dvi.evaluation.recheck`). An episode that raises is recorded as a failure with its reason.

Episodes run through the executor seam (`dvi.executor`): in this process (`workers == 1`), in
spawned worker processes (`workers > 1`; each builds its own planners and pybullet world once),
or as Ray tasks of one CPU each (`executor="ray"`), locally or on a cluster; the task set, the
order of the stored episodes, the seeds and the scenario hashes are the same whichever ran them.
Planning time is real wall time in every case, so workers that share few cores make every
planner look slower (and the OMPL baselines, whose calls use their whole budget, lose simulated
time): on the 2-core reference machine use --workers 2 at most, and compare planning times only
between runs made the same way. Every episode records where it ran (`dvi.evaluation.machines`).

With `keep` (a folder, `<out>.partial`) every finished episode is kept there as it completes
(`dvi.evaluation.resume`); `resume=True` then runs only the episodes it lacks.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dvi.control.loop import ControlOptions
from dvi.data.schema import NOT_RUN, MethodResult, read_graph, read_scenarios
from dvi.data.validate import MAX_WORKERS, check_seed
from dvi.errors import InputError
from dvi.evaluation.episode_runner import clear_caches, run_task
from dvi.evaluation.machines import episode_hosts
from dvi.evaluation.methods import (
    MethodSpec,
    PlannerSettings,
    method_attrs,
    parse_methods,
    resolve_graphs,
)
from dvi.evaluation.records import EpisodeRecord, PlanCalls
from dvi.evaluation.resume import EpisodeStore, fingerprint
from dvi.evaluation.tables import calls_frame, episodes_frame, method_summary
from dvi.executor import ExecutorConfig, check_executor, host_info, local_path, open_executor


@dataclass(frozen=True)
class EvaluateConfig:
    """Everything `evaluate` needs (paths, method names, control thresholds)."""

    scenarios: Path
    methods: tuple[str, ...]
    graph: Path | None = None
    graphs_dir: Path | None = None
    extra_graphs: tuple[tuple[str, str], ...] = ()
    workers: int = 1
    tasks: int = 0  # evaluate the first `tasks` tasks only (0 = all)
    ompl_budget_s: float | None = None  # None: each OMPL method's tuned budget (methods.OMPL_BUDGETS)
    graph_budget_s: float = 0.0  # 0 = no budget
    seed: int = 0
    recheck: bool = True
    control: ControlOptions = ControlOptions()
    executor: str = "local"  # local | ray (dvi.executor); how episodes run, never what they compute
    ray_address: str | None = None  # a running Ray cluster (None: RAY_ADDRESS, else a local instance)

    def __post_init__(self) -> None:

        check_executor(self.executor)

        if not 1 <= self.workers <= MAX_WORKERS:
            raise InputError(f"--workers must be from 1 to {MAX_WORKERS}, got {self.workers}")
        check_seed(self.seed)
        if self.tasks < 0:
            raise InputError(f"--tasks must be >= 0, got {self.tasks}")
        if self.ompl_budget_s is not None and not self.ompl_budget_s > 0:
            raise InputError(f"--ompl-budget must be > 0 s, got {self.ompl_budget_s}")
        if not self.graph_budget_s >= 0:
            raise InputError(f"--graph-budget must be >= 0 s (0 = none), got {self.graph_budget_s}")


def prepare(config: EvaluateConfig) -> tuple[list[MethodSpec], dict[str, Path]]:
    """Parse the methods and find every artifact they need; raises before anything runs."""
    specs = parse_methods(",".join(config.methods))
    extra = {}
    for key, path in config.extra_graphs:
        extra[key] = Path(path)
    graphs = resolve_graphs(specs, config.graph, config.graphs_dir, extra)
    return specs, graphs


_CONTEXT: list = []  # the files (paths, stats) and settings this process's cached tasks and planners are for


def _episode(
    scenarios,
    task: int,
    spec: MethodSpec,
    graphs: dict,
    settings: PlannerSettings,
    control: ControlOptions,
    do_recheck: bool = True,
) -> EpisodeRecord:
    """`run_task` in any worker (files given as paths or `dvi.executor` handles), stamped with where it ran."""

    graphs = {k: local_path(v) for k, v in graphs.items()}
    path = os.path.abspath(local_path(scenarios))
    files = [path, *sorted((k, os.path.abspath(p)) for k, p in graphs.items())]
    stats = [(st.st_ino, st.st_size, st.st_mtime_ns) for st in map(os.stat, [path, *map(str, graphs.values())])]
    context = [files, stats, settings]
    if context != _CONTEXT:  # a process reused by another evaluation must not keep the last one's tasks and planners
        clear_caches()
        _CONTEXT[:] = context
    record = run_task(path, task, spec, graphs, settings, control, recheck=do_recheck)
    info = host_info()
    record.host, record.cpu, record.cpus = info["host"], info["cpu"], info["cpus"]
    return record


def _worker_init() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


def collect_result(records: list[EpisodeRecord], n_tasks: int, attrs: dict) -> MethodResult:
    """Per-task arrays (S,) and per-call arrays (R,) from the episodes (tasks not run: `ran` False, failure
    reason and class 'not run')."""

    by_task = {r.task: r for r in records}
    s = n_tasks
    ran = np.zeros(s, bool)
    success = np.zeros(s, bool)
    collided = np.zeros(s, bool)
    catch_time = np.full(s, np.nan)
    min_clear = np.full(s, np.nan)
    closest = np.full(s, np.nan)
    replans = np.zeros(s, np.int64)
    reasons = np.array([NOT_RUN] * s, dtype=object)
    classes = np.array([NOT_RUN] * s, dtype=object)
    rc_ok = np.zeros(s, bool)
    judged = np.zeros(s, bool)
    rc_reason = np.array([NOT_RUN] * s, dtype=object)
    wall = np.full(s, np.nan)
    sim = np.full(s, np.nan)
    calls: list[PlanCalls] = []
    plan_ep = []
    episodes = {}
    for i, r in sorted(by_task.items()):
        ran[i] = True
        success[i], collided[i], catch_time[i], min_clear[i], closest[i] = (
            r.success,
            r.collided,
            r.catch_time,
            r.min_clearance,
            r.closest,
        )
        replans[i] = len(r.calls)
        reasons[i] = r.failure_reason
        classes[i] = r.failure_class
        rc_ok[i], rc_reason[i], judged[i] = r.recheck_success, r.recheck_reason, r.judge_success
        wall[i], sim[i] = r.wall_s, float(r.t[-1])
        calls.append(r.calls)
        plan_ep.append(np.full(len(r.calls), i, np.int64))
        episodes[i] = (r.t, r.q)
    cat = lambda xs, dt: np.concatenate(xs).astype(dt) if xs else np.zeros(0, dt)  # noqa: E731
    return MethodResult(
        success=success,
        collided=collided,
        catch_time=catch_time,
        min_clearance=min_clear,
        replans=replans,
        plan_ms=cat([c.wall_ms for c in calls], float),
        plan_episode=cat(plan_ep, np.int64),
        episodes=episodes,
        attrs=attrs,
        ran=ran,
        failure_reason=reasons.astype(str),
        failure_class=classes.astype(str),
        closest=closest,
        recheck_success=rc_ok,
        judge_success=judged,
        recheck_reason=rc_reason.astype(str),
        episode_wall_s=wall,
        episode_sim_s=sim,
        **episode_hosts(records, n_tasks),
        plan_t=cat([c.t for c in calls], float),
        plan_reason=np.array([x for c in calls for x in c.reason], dtype=str),
        plan_success=cat([c.success for c in calls], bool),
        plan_route=np.array([x for c in calls for x in c.route], dtype=str),
        plan_goal=np.vstack([c.goal.reshape(-1, 3) for c in calls]) if calls else np.zeros((0, 3)),
    )


def open_store(config: EvaluateConfig, keep: Path, resume: bool):
    """The `EpisodeStore` of `config`'s run in folder `keep`; a folder left by an interrupted run is refused
    unless `resume`, and so is one made by another run (`dvi.evaluation.resume`)."""

    _, graphs = prepare(config)
    n_all = len(read_scenarios(config.scenarios))
    n = n_all if config.tasks == 0 else min(config.tasks, n_all)
    return EpisodeStore(keep, fingerprint(config, graphs, n), resume)


def evaluate(
    config: EvaluateConfig, progress: Callable[[str, int], None] | None = None, keep=None, resume: bool = False
) -> dict[str, MethodResult]:
    """Run every method of `config` over the tasks; `progress(method, episodes_done)` as episodes finish.

    With `keep` (a folder, or an `EpisodeStore` from `open_store`), finished episodes are kept there as they
    complete; `resume` runs only the episodes it lacks (see `open_store`)."""

    specs, graphs = prepare(config)
    sc = read_scenarios(config.scenarios)  # invalid tasks are refused here, not recorded as crashed episodes
    for path in graphs.values():  # so are invalid graphs (the compiled search must never see one)
        read_graph(path)
    n = len(sc) if config.tasks == 0 else min(config.tasks, len(sc))
    joint_goals = np.flatnonzero(np.asarray(sc.kind[:n]) == 2)
    if len(joint_goals):
        raise InputError(
            f"{config.scenarios} holds {len(joint_goals)} joint-goal task(s) (kind 2, first: task {joint_goals[0]}), "
            "which the control loop does not run yet; evaluate static (0) and flying (1) tasks"
        )
    settings = PlannerSettings(
        ompl_budget_s=config.ompl_budget_s, graph_budget_s=config.graph_budget_s or None, seed=config.seed
    )
    control_attrs = {f"control_{k}": v for k, v in config.control.flat().items()}

    store = keep if isinstance(keep, EpisodeStore) or keep is None else open_store(config, Path(keep), resume)
    done: dict[str, dict[int, EpisodeRecord]] = {
        spec.name: (store.load(spec.name, n) if store is not None else {}) for spec in specs
    }
    if progress:
        for spec in specs:  # every bar from the start, in the order of the methods (resumed episodes done)
            progress(spec.name, len(done[spec.name]))
    todo = [(spec, i) for spec in specs for i in range(n) if i not in done[spec.name]]
    workers = config.workers if config.executor == "ray" else max(1, min(config.workers, len(todo)))
    try:
        if todo:
            # spawned pool workers ignore SIGINT and die with this process (also after SIGKILL of it); on an
            # error, Ctrl-C or SIGTERM every worker is stopped at once, whichever executor
            with open_executor(
                ExecutorConfig(config.executor, workers, config.ray_address), "spawn", initializer=_worker_init
            ) as ex:
                scen = ex.share(config.scenarios)
                shared = {k: ex.share(p) for k, p in graphs.items()}
                items = [(scen, i, spec, shared, settings, config.control, config.recheck) for spec, i in todo]
                for k, record in ex.run(_episode, items):
                    spec = todo[k][0]
                    done[spec.name][record.task] = record
                    if store is not None:
                        store.add(spec.name, record)
                    if progress:
                        progress(spec.name, len(done[spec.name]))
    except BaseException:
        if store is not None:
            store.discard_if_empty()
        raise
    results: dict[str, MethodResult] = {}
    for spec in specs:
        records = [done[spec.name][i] for i in sorted(done[spec.name])]
        attrs = {**method_attrs(spec, graphs, settings), **control_attrs, "tasks_run": n}
        results[spec.name] = collect_result(records, len(sc), attrs)
    return results


def summary_rows(results: dict[str, MethodResult], kind: np.ndarray) -> list[dict]:
    """Per method: success on static / flying tasks run, planning time median / p95 (ms), re-check agreement
    (`dvi.evaluation.tables.method_summary`, as rows)."""

    summary = method_summary(episodes_frame(results, kind), calls_frame(results))
    return summary.reset_index().to_dict("records")
