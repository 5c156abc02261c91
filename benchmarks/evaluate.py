"""Closed-loop speed: simulated seconds per wall second, per method (and the planning share).

    .venv/bin/python benchmarks/evaluate.py --scenarios data/scenarios.h5 --methods direct,dvae,rrtconnect \
        [--graph artifacts/graph.h5] [--tasks 10]

Without --scenarios it generates 10 mixed tasks (seed 0). Prints, per method: episodes, simulated
s, wall s, sim/wall (> 1 = faster than real time), the share of wall time spent inside plan(),
and the per-step cost of the loop without planning. Single process; on a shared machine the
figures drop with the load.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", type=Path)
    ap.add_argument("--methods", default="direct")
    ap.add_argument("--graph", type=Path)
    ap.add_argument("--graphs", type=Path)
    ap.add_argument("--tasks", type=int, default=10)
    a = ap.parse_args()

    from dvi.data.schema import write_scenarios
    from dvi.evaluation.run import EvaluateConfig, evaluate

    if a.scenarios is None:
        from dvi.tasks.scenarios import ScenarioConfig, generate

        a.scenarios = Path(tempfile.mkdtemp()) / "sc.h5"
        write_scenarios(a.scenarios, generate(ScenarioConfig(kind="mixed", count=a.tasks, seed=0)))
    print(f"{'method':<22} {'eps':>4} {'sim s':>7} {'wall s':>7} {'sim/wall':>8} {'plan %':>7} {'loop us/step':>12}")
    for m in a.methods.split(","):
        cfg = EvaluateConfig(
            scenarios=a.scenarios, methods=(m,), graph=a.graph, graphs_dir=a.graphs, tasks=a.tasks, recheck=False
        )
        evaluate(
            EvaluateConfig(
                scenarios=a.scenarios, methods=(m,), graph=a.graph, graphs_dir=a.graphs, tasks=1, recheck=False
            )
        )  # warm-up: builds the planner, compiles kernels
        t0 = time.perf_counter()
        r = evaluate(cfg)[m]
        wall = time.perf_counter() - t0
        run = r.ran
        sim = float(np.nansum(r.episode_sim_s[run]))
        plan = float(r.plan_ms.sum()) / 1e3
        steps = sim * 240
        print(
            f"{m:<22} {int(run.sum()):>4} {sim:>7.2f} {wall:>7.2f} {sim / wall:>8.2f} {100 * plan / wall:>6.1f}% "
            f"{1e6 * (wall - plan) / max(steps, 1):>12.0f}"
        )


if __name__ == "__main__":
    main()
