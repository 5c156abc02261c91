"""Closed-loop planning-call times of one method on the first tasks of a scenarios file.

Each task runs once in the control loop with real planning time (no judging, no re-check, nothing
written); prints the number of calls, their median and p95 wall time (ms) and how many tasks ended at the
catch. It uses only `dvi.evaluation.methods.build_planner` and `dvi.control.loop.run_episode`, so the same
command times two checkouts of the library against each other (run them alternately in one quiet minute).

    python benchmarks/call_times.py --scenarios data/scenarios-eval.h5 --graph artifacts/graph.h5 \
        --method dvae --tasks 40
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dvi.control.loop import run_episode
from dvi.data.schema import read_scenarios
from dvi.evaluation.methods import PlannerSettings, build_planner, parse_method
from dvi.tracking.camera import camera_frames
from dvi.tracking.estimators import make_estimator


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", type=Path, required=True, help="dvi.scenarios file")
    ap.add_argument("--graph", type=Path, default=Path("artifacts/graph.h5"), help="the graph of a graph method")
    ap.add_argument("--method", default="dvae", help="one method name (dvi evaluate --help lists them)")
    ap.add_argument("--tasks", type=int, default=40, help="the first N tasks")
    a = ap.parse_args()
    sc = read_scenarios(a.scenarios)
    spec = parse_method(a.method)
    planner = build_planner(spec, {spec.stem: a.graph}, PlannerSettings())
    walls, caught = [], 0
    n = min(a.tasks, len(sc))
    for i in range(n):
        estimator = frames = None
        if int(sc.kind[i]) == 1:
            estimator, frames = make_estimator(spec.estimator, sc, i), camera_frames(sc, i)
        ep = run_episode(sc, i, planner, estimator, frames)
        walls += [c.wall_ms for c in ep.calls]
        caught += bool(ep.caught)
    print(
        f"{a.method}: {len(walls)} calls, median {np.median(walls):.2f} ms, p95 {np.percentile(walls, 95):.2f} ms; "
        f"{caught} of {n} tasks ended at the catch"
    )


if __name__ == "__main__":
    main()
