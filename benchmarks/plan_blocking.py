"""Planning calls among moving obstacles that block the way: the whole call's wall time and its answer.

    .venv/bin/python benchmarks/plan_blocking.py --scenarios data/scenarios-blocking.h5 \
        --graph artifacts/graph.h5 [--runs 3]

For every static task of a blocking scenarios file, one planning call from the start configuration at
t = 0 with the obstacles as the control loop hands them over: to the space-time planners (`dvae`, the
latent graph; `rrtconnect-st`, OMPL in space-time) as they are, with their velocities; to `rrtconnect`
frozen at t = 0, inflated 2 cm and swept 0.25 s (the loop's replanning baseline). Prints per planner the
median and p95 of the whole call (ms, medians over the runs), how often it returned a plan, and the
ratio of dvae's median and p95 to rrtconnect's measured in the same run.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from benchmarks._common import median_p95
from dvi.data.schema import read_scenarios
from dvi.planners.base import Goal
from dvi.world.ik import solve_ik
from dvi.world.obstacles import Obstacles


def frozen_swept(
    c: np.ndarray, r: np.ndarray, v: np.ndarray, margin: float = 0.02, sweep_s: float = 0.25, step: float = 0.04
) -> Obstacles:
    """The OMPL baselines' view: each obstacle now, inflated, plus its motion over sweep_s as extra spheres
    (at `Obstacles.sweep_times`, the loop's sweep; not trimmed around the start)."""
    now = Obstacles(c, r, v)
    times = now.sweep_times(sweep_s, step)
    centres = [now.centres[k] + ts[:, None] * now.velocities[k] for k, ts in enumerate(times)]
    radii = [np.full(len(ts), now.radii[k] + margin) for k, ts in enumerate(times)]
    if not centres:
        return Obstacles.none()
    return Obstacles(np.vstack(centres), np.concatenate(radii), np.zeros((sum(map(len, radii)), 3)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", required=True, type=Path)
    ap.add_argument("--graph", required=True, type=Path)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    from dvi.evaluation.methods import PlannerSettings, build_planner, parse_method

    sc = read_scenarios(args.scenarios)
    planners = {
        name: build_planner(parse_method(name), {"dvae": args.graph}, PlannerSettings())
        for name in ("dvae", "rrtconnect-st", "rrtconnect")
    }
    tasks = np.flatnonzero(np.asarray(sc.kind) == 0)
    queries = []
    for i in tasks:
        used = ~np.isnan(sc.obstacle_radius[i])
        c, v, r = sc.obstacle_p0[i][used], sc.obstacle_v[i][used], sc.obstacle_radius[i][used]
        q0 = np.asarray(sc.start_q[i], float)
        q_ik, _ = solve_ik(q0[None], sc.target[i][None], iterations=60)
        queries.append((q0, Goal(sc.target[i], 0.01, q_ik[0]), Obstacles(c, r, v), frozen_swept(c, r, v)))
    stats: dict[str, list] = {name: [] for name in planners}
    for _ in range(args.runs):
        for name, planner in planners.items():
            ms, ok = [], 0
            for q0, goal, moving, frozen in queries:
                w0 = time.perf_counter()
                result = planner.plan(q0, goal, moving if getattr(planner, "spacetime", False) else frozen)
                ms.append((time.perf_counter() - w0) * 1e3)
                ok += bool(result.success)
            stats[name].append((*median_p95(ms), ok))
    print(f"{args.scenarios}: {len(queries)} static blocking queries, {args.runs} runs (medians over the runs)")
    for name, runs in stats.items():
        med, p95, ok = (float(np.median([r[k] for r in runs])) for k in range(3))
        print(f"  {name:14s} median {med:7.1f} ms  p95 {p95:7.1f} ms  plans returned {ok:.0f}/{len(queries)}")
    ratio = [(a[0] / b[0], a[1] / b[1]) for a, b in zip(stats["dvae"], stats["rrtconnect"])]
    print(
        f"  dvae / rrtconnect (same runs): median x{np.median([x[0] for x in ratio]):.2f}, "
        f"p95 x{np.median([x[1] for x in ratio]):.2f}"
    )


if __name__ == "__main__":
    main()
