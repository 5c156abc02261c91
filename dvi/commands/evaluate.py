"""`dvi evaluate`: closed-loop episodes of every method on every task (dvi.evaluation/1), and the report."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from dvi.commands._common import console, keep_note, progress_bar, stage
from dvi.control.options import ControlOptions, options_help, parse_settings
from dvi.evaluation.methods import methods_help, names

SET_HELP = (
    "A control-loop option as group.name=value (m, s, rad; repeatable; applied after --lambda-obs and "
    f"--lambda-obj). Options and defaults: {options_help()}."
)


@stage
def main(
    scenarios: Path = typer.Option(..., "--scenarios", "-s", help="Input dvi.scenarios/1 file (the tasks)."),
    methods: str = typer.Option(
        "dvae",
        "--methods",
        "-m",
        help=methods_help(),
    ),
    graph: Path = typer.Option(None, "--graph", "-g", help="The D-VAE graph (dvi.graph/1) for method 'dvae'."),
    graphs: Path = typer.Option(
        None,
        "--graphs",
        help="Folder with graph-vae.h5, graph-ambient.h5, graph-dvae-<D>.h5 for the other graph methods.",
    ),
    extra_graph: list[str] = typer.Option(
        [], "--extra-graph", help="NAME=PATH graph for a graph method (vae, ambient, dvae-3, ...); repeatable."
    ),
    out: Path = typer.Option(Path("artifacts/evaluation.h5"), "--out", "-o", help="Output dvi.evaluation/1 file."),
    workers: int = typer.Option(1, "--workers", "-w", help="Episode worker processes (>= 1; they share the cores)."),
    tasks: int = typer.Option(0, "--tasks", help="Evaluate only the first N tasks (0 = all)."),
    ompl_budget: float = typer.Option(
        None,
        "--ompl-budget",
        help="Wall-clock budget per OMPL planning call, s (default: each planner's tuned budget, benchmarks/tune.py).",
    ),
    graph_budget: float = typer.Option(
        0.0,
        "--graph-budget",
        help=f"Wall-clock budget per graph planning call ({', '.join(names('graph'))}), s; 0 = none.",
    ),
    lambda_obs: float = typer.Option(
        0.05, "--lambda-obs", help="GJK robot-obstacle distance that triggers a replan, m."
    ),
    lambda_obj: float = typer.Option(0.03, "--lambda-obj", help="Interception-point move that triggers a replan, m."),
    settings: list[str] = typer.Option(
        [],
        "--set",
        help=SET_HELP,
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the stochastic planners (OMPL)."),
    report: Path = typer.Option(None, "--report", help="Also build the report (report.md + figures) in this folder."),
    no_gif: bool = typer.Option(
        False, "--no-gif", help="Skip the animated GIFs of the report (a success and a failure; ~10 s)."
    ),
    beside: Path = typer.Option(
        None, "--beside", help="Another dvi.evaluation/1 file whose success the report shows beside this one's."
    ),
    label: str = typer.Option("blocking", "--label", help="Name of these tasks in the side-by-side table."),
    ceiling: Path = typer.Option(
        None,
        "--ceiling",
        help="Labels of benchmarks/ceiling.py for these tasks: the report gives success over them too.",
    ),
    beside_label: str = typer.Option("easy", "--beside-label", help="Name of the --beside tasks in that table."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing output."),
    executor: str = typer.Option(
        "local",
        "--executor",
        help="Where episodes run: local (this process, or --workers processes) or ray (one Ray task of one CPU "
        "per episode, retried if its worker dies; the results do not depend on it).",
    ),
    ray_address: str = typer.Option(
        None,
        "--ray-address",
        help="Ray cluster to run on with --executor ray (default: $RAY_ADDRESS, else a local instance of "
        "--workers CPUs).",
    ),
    resume: bool = typer.Option(
        False,
        "--resume",
        help="Finish an interrupted run: finished episodes are kept in <out>.partial as they complete; run "
        "only the missing ones and write the same output (nothing to resume: run all).",
    ),
) -> None:
    """Run the unified control loop (Algorithm 1) in closed-loop simulation for every method on every task; each success is re-checked from the stored t, q and the scenario alone."""
    from dvi.data.artifact import check_writable, replacing, signals_blocked
    from dvi.data.schema import read_scenarios, write_evaluation
    from dvi.errors import InputError
    from dvi.evaluation.report import (
        ReportConfig,
        ReportError,
        check_report_folder,
        check_report_inputs,
        write_report,
    )
    from dvi.evaluation.resume import partial_dir
    from dvi.evaluation.run import EvaluateConfig, evaluate, open_store, prepare, summary_rows

    pairs = []
    for item in extra_graph:
        key, sep, path = item.partition("=")
        if not sep or not key.strip() or not path.strip():
            raise InputError(f"--extra-graph must be NAME=PATH, got {item!r}")
        pairs.append((key.strip().lower(), path.strip()))
    if not (lambda_obs >= 0 and lambda_obj > 0):
        raise InputError("--lambda-obs must be >= 0 m and --lambda-obj > 0 m")
    control = ControlOptions().with_values(
        {"replan.lambda_obs": lambda_obs, "replan.lambda_obj": lambda_obj, **parse_settings(settings)}
    )
    config = EvaluateConfig(
        scenarios=scenarios,
        methods=tuple(m.strip() for m in methods.split(",") if m.strip()),
        graph=graph,
        graphs_dir=graphs,
        extra_graphs=tuple(pairs),
        workers=workers,
        tasks=tasks,
        ompl_budget_s=ompl_budget,
        graph_budget_s=graph_budget,
        seed=seed,
        control=control,
        executor=executor,
        ray_address=ray_address or None,
    )
    sc = read_scenarios(scenarios)  # refuses another schema or invalid tasks before anything runs
    _, graph_paths = prepare(config)  # refuses unknown methods, missing graphs or models
    inputs = {"scenarios": scenarios, **{f"graph_{k}": p for k, p in graph_paths.items()}}
    check_writable(out, force, inputs)
    shown = ReportConfig(gif=not no_gif, beside=beside, label=label, beside_label=beside_label, ceiling=ceiling)
    if report is not None:  # every output is checked before the episodes run
        check_report_folder(report, force, {"--out": out, **inputs})
    check_report_inputs(shown)
    n = len(sc) if tasks == 0 else min(tasks, len(sc))
    keep = partial_dir(out)
    check_writable(keep / "run.json", True, inputs)  # the folder for finished episodes can be made
    store = open_store(config, keep, resume)  # refuses a leftover partial run without --resume
    keep_note(lambda: _kept_note(keep))
    with progress_bar() as bar:
        ids: dict = {}

        def progress(name: str, done: int) -> None:
            if name not in ids:  # done at the first call = episodes resumed; the rate counts this run's only
                ids[name] = (bar.add_task(name, total=n, info=""), done, time.monotonic())
            task, resumed, t0 = ids[name]
            rate = (done - resumed) / max(time.monotonic() - t0, 1e-9)
            info = " ".join(
                ([f"{rate:.2f} ep/s"] if done > resumed else []) + ([f"({resumed} resumed)"] if resumed else [])
            )
            bar.update(task, completed=done, info=info)

        results = evaluate(config, progress, keep=store)
    report_path = None
    with replacing(out):  # the evaluation and its report are in place together, or neither is
        write_evaluation(out, scenarios, results, config=config, inputs=inputs, force=force)
        if report is not None:
            try:
                report_path = write_report(out, report, shown, force)
            except ReportError as exc:
                raise ReportError(f"{exc}; neither {out} nor {report} was written") from None

    with signals_blocked():  # the output is in place: the kept episodes are not needed any more
        store.remove()

    from rich.table import Table

    table = Table(title=f"{out}: {n} tasks")
    for col in ("method", "static", "flying", "plan ms p50", "p95", "calls/ep", "re-check"):
        table.add_column(col, justify="right" if col != "method" else "left")
    for row in summary_rows(results, sc.kind):
        fmt = lambda v, k, row=row: "-" if row[f"{k}_n"] == 0 else f"{v:.1%} of {row[f'{k}_n']}"  # noqa: E731
        table.add_row(
            row["method"],
            fmt(row["static_success"], "static"),
            fmt(row["flying_success"], "flying"),
            f"{row['plan_ms_median']:.2f}",
            f"{row['plan_ms_p95']:.2f}",
            f"{row['replans_mean']:.1f}",
            f"{row['recheck_agree']}/{row['judged_successes']}",
        )
    console.print(table)
    if report_path is not None:
        console.print(f"wrote {report_path}")


def _kept_note(keep: Path) -> str | None:
    """What an interrupted or failed run leaves for --resume (None when it keeps nothing)."""
    if not keep.is_dir():
        return None
    k = sum(1 for d in keep.iterdir() if d.is_dir() for _ in d.glob("[0-9]*.h5"))
    if not k:
        return None
    return f"{k} finished episode{'s' if k != 1 else ''} kept in {keep}; the same command with --resume runs the rest"
