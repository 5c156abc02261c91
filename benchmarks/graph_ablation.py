"""The graphs against each other with the graph search forced: D-VAE vs VAE vs R^18 vs other D.

    .venv/bin/python benchmarks/graph_ablation.py --scenarios data/scenarios-eval.h5 \
        artifacts/graph.h5 artifacts/graph-vae.h5 artifacts/graph-ambient.h5 artifacts/graph-dvae-3.h5

In the closed loop almost every planning call is answered by the trivial straight segment
(see the report's "How the plans were found"), so the loop's success says little about the
graphs. Here every static task of the scenarios file (obstacles frozen at t = 0, inflated by
the planner's 1 cm margin) is planned with `direct_first=False`, so each answer comes from
the graph's A* (plus shortcutting), and once with the direct segment first for reference.
Prints success, wall time per call and the planned motion's duration.
"""

from __future__ import annotations

import argparse

import numpy as np

from benchmarks._common import median_p95
from dvi.data.schema import read_scenarios
from dvi.planners.base import Goal
from dvi.planners.latent import LatentGraphOptions, LatentGraphPlanner
from dvi.world.obstacles import Obstacles
from dvi.world.panda import PandaWorld

PAPER = {"dvae": "97.23%, 5.36 s", "ambient": "32.38%, 47.61 s"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("graphs", nargs="+")
    ap.add_argument("--scenarios", required=True)
    a = ap.parse_args()
    sc = read_scenarios(a.scenarios)
    tasks = [i for i in range(len(sc)) if int(sc.kind[i]) == 0]
    world = PandaWorld()
    print(f"{len(tasks)} static tasks of {a.scenarios}, obstacles frozen at t = 0")
    print(f"{'graph':<28} {'direct first':>12} {'success':>8} {'ms med':>8} {'ms p95':>8} {'motion s med':>13}")
    for path in a.graphs:
        for direct in (False, True):
            planner = LatentGraphPlanner.from_file(path, LatentGraphOptions(direct_first=direct), world=world)
            planner.plan(sc.start_q[tasks[0]], Goal(sc.target[tasks[0]], 0.01), Obstacles.none())  # compile kernels
            res = []
            for i in tasks:
                res.append(planner.plan(sc.start_q[i], Goal(sc.target[i], 0.01), sc.obstacles(i)))
            ok = [x for x in res if x.success]
            ms = [x.plan_ms for x in res]
            motion = np.median([x.t[-1] for x in ok]) if ok else float("nan")
            med, p95 = median_p95(ms)
            print(f"{path:<28} {direct!s:>12} {len(ok) / len(res):8.1%} {med:8.1f} {p95:8.1f} {motion:13.2f}")
    print("paper (graph in R^2 vs R^18): " + "; ".join(f"{k}: {v}" for k, v in PAPER.items()))


if __name__ == "__main__":
    main()
