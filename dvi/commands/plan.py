"""`dvi plan`: shortest collision-free paths over the latent graph (dvi.plan/1), one query or a batch."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from dvi.commands._common import console, parse_floats, progress_bar, stage
from dvi.data.artifact import check_writable
from dvi.data.schema import PlanRecord, read_scenarios, write_plan, write_plan_batch
from dvi.errors import InputError, PlanningError


@stage
def main(
    graph: Path = typer.Option(..., "--graph", "-g", help="Input dvi.graph/1 file."),
    out: Path = typer.Option(Path("artifacts/plan.h5"), "--out", "-o", help="Output dvi.plan/1 file."),
    start_q: str = typer.Option(None, "--start-q", help="Single query: start joint angles q1,...,q7 (rad)."),
    target: str = typer.Option(None, "--target", help="Single query: catch-point target x,y,z (m, base frame)."),
    obstacle: list[str] = typer.Option(
        [], "--obstacle", help="Single query: obstacle sphere x,y,z,r (m); repeat for more."
    ),
    scenarios: Path = typer.Option(
        None, "--scenarios", help="Batch: every static task of this dvi.scenarios/1 file, obstacles frozen at t = 0."
    ),
    margin: float = typer.Option(0.01, "--margin", help="Clearance (m) kept from every obstacle."),
    goal_radius: float = typer.Option(
        0.05, "--goal-radius", help="Goal nodes: catch point within this of the target (m), widened up to 3x."
    ),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing output."),
) -> None:
    """Plan with the latent-graph planner; exit 0 on success, 3 (with the reason) when no path exists."""
    # the stage's library: imported when the command runs, so `dvi --help` stays fast
    from dvi.planners.latent import LatentGraphOptions, LatentGraphPlanner
    from dvi.planners.queries import Query, plan_query, plan_static_tasks

    single = start_q is not None or target is not None or bool(obstacle)
    if scenarios is not None and single:
        raise InputError("give either --scenarios or --start-q/--target/--obstacle, not both")
    if scenarios is None and (start_q is None or target is None):
        raise InputError("give --start-q and --target (single query) or --scenarios (batch)")
    if not margin >= 0:
        raise InputError(f"--margin must be >= 0 m, got {margin}")
    if not goal_radius > 0:
        raise InputError(f"--goal-radius must be > 0 m, got {goal_radius}")
    # rounded, so messages say 0.15 m, not 0.15000000000000002 m
    options = LatentGraphOptions(goal_radius=goal_radius, goal_radius_max=round(3 * goal_radius, 9), margin=margin)
    if single:  # parse everything before any heavy work
        query = Query(
            parse_floats(start_q, 7, "--start-q"),
            parse_floats(target, 3, "--target"),
            np.array([parse_floats(o, 4, "--obstacle") for o in obstacle]).reshape(-1, 4),
        )
    check_writable(out, force, {"graph": graph, **({"scenarios": scenarios} if scenarios is not None else {})})
    sc = read_scenarios(scenarios) if scenarios is not None else None
    planner = LatentGraphPlanner.from_file(graph, options)
    config = {"graph": str(graph), "options": options}
    if sc is None:
        res = plan_query(planner, query)
        if not res.success:
            raise PlanningError(f"no plan: {res.reason}")
        write_plan(
            out, PlanRecord(res.q, res.t, True, res.plan_ms), config=config, inputs={"graph": graph}, force=force
        )
        parts = ", ".join(f"{k} {v:.1f}" for k, v in res.timings.items() if v > 0)
        console.print(
            f"wrote {out}: {len(res.q)} samples over {res.t[-1]:.2f} s, planned in {res.plan_ms:.1f} ms ({parts}; ms)"
        )
        return
    static = int((sc.kind == 0).sum())
    with progress_bar() as bar:
        task = bar.add_task("plan", total=static, info="")
        plans, reasons = plan_static_tasks(planner, sc, progress=lambda k: bar.advance(task, k))
    write_plan_batch(out, plans, len(sc), config=config, inputs={"graph": graph, "scenarios": scenarios}, force=force)
    ms = np.array([p.plan_ms for p in plans.values()])
    solved = sum(p.success for p in plans.values())
    console.print(
        f"wrote {out}: {solved}/{static} static tasks solved"
        + (f", plan time median {np.median(ms):.1f} ms, p95 {np.percentile(ms, 95):.1f} ms" if len(ms) else "")
        + f"; {len(sc) - static} flying task(s) not planned"
    )
    for i, why in list(reasons.items())[:5]:
        console.print(f"  task {i}: {why}")
