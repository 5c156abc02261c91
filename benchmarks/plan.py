"""Replanning latency of the latent-graph planner at several graph sizes, and the R^2 vs R^18 ablation.

    .venv/bin/python benchmarks/plan.py [--sizes 10000,50000,200000,400000] [--queries 50]
        [--embedding artifacts/embedding.h5] [--ablation-size 50000] [--tasks 60]

Per size: random static queries (2 sphere obstacles each, obstacles the graph never saw);
prints median and p95 of mask + search (the compiled lazy A*, including any exact settling
of unsure nodes), of the lazy edge checks + IK refinement, and of the final validation.
Without --embedding a stand-in 2-D embedding (principal components of the standardised
samples) is used, so the figures measure the planner, not the D-VAE. The ablation builds
the same planner on a graph in the latent space and one in the standardised 18-D space.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks._common import median_p95
from dvi.data.collect import CollectConfig, collect
from dvi.data.schema import Embedding, read_embedding, read_samples
from dvi.graph.build import GraphConfig, build_graph
from dvi.planners.base import Goal
from dvi.planners.latent import LatentGraphOptions, LatentGraphPlanner
from dvi.planners.queries import random_static_tasks
from dvi.world.panda import PandaWorld


def pca_embedding(data: np.ndarray) -> Embedding:
    x = data.astype(float)
    x = (x - x.mean(0)) / np.where(x.std(0) > 0, x.std(0), 1)
    _, _, vt = np.linalg.svd(x[:20000], full_matrices=False)
    return Embedding(z=(x @ vt[:2].T).astype(np.float32), collision=data[:, 17])


def run_tasks(planner, sc):
    out = []
    for i in range(len(sc)):
        out.append(planner.plan(sc.start_q[i], Goal(sc.target[i]), sc.obstacles(i)))
    return out


def stats(values) -> str:
    med, p95 = median_p95(values)
    return f"{med:8.2f} {p95:8.2f}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="10000,50000,200000,400000")
    ap.add_argument("--queries", type=int, default=50)
    ap.add_argument("--embedding", default="")
    ap.add_argument("--ablation-size", type=int, default=50000)
    ap.add_argument("--tasks", type=int, default=60)
    ap.add_argument(
        "--h-weight",
        type=float,
        default=LatentGraphOptions.h_weight,
        help="A* heuristic inflation (1 = plain A*; default: the planner's)",
    )
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    sizes = [int(s) for s in a.sizes.split(",")]
    if a.embedding:
        emb = read_embedding(a.embedding)
        samples = read_samples(emb.samples)
        sizes = [min(s, len(samples.data)) for s in sizes]
    else:
        t0 = time.perf_counter()
        samples = collect(CollectConfig(samples=max(sizes + [a.ablation_size]), seed=a.seed))
        print(f"collected {len(samples.data)} samples in {time.perf_counter() - t0:.1f} s")
        emb = pca_embedding(samples.data)
    world = PandaWorld()
    sc = random_static_tasks(a.queries, seed=a.seed + 100)
    print(
        f"\n{'nodes':>8} {'edges':>9} | mask+search ms (med p95) | edges+IK ms (med p95) | validate ms (med p95)"
        " | total ms (med p95) | solved"
    )
    for n in sizes:
        sub = samples.__class__(samples.data[:n], samples.obstacle_radius, samples.seed)
        e = Embedding(z=emb.z[:n], collision=emb.collision[:n])
        g = build_graph(e, sub, GraphConfig(k=12))
        # direct_first=False: every query goes through the graph search, which is what is timed here
        planner = LatentGraphPlanner(g, LatentGraphOptions(direct_first=False, h_weight=a.h_weight), world=world)
        run_tasks(planner, random_static_tasks(2, seed=1))  # warm up the compiled kernels
        res = run_tasks(planner, sc)
        ms = lambda *keys, res=res: [sum(r.timings.get(k, 0.0) for k in keys) for r in res]  # noqa: E731
        print(
            f"{n:8d} {g.n_edges:9d} | {stats(ms('mask', 'search', 'exact'))}        | {stats(ms('edges', 'goal'))}"
            f"       | {stats(ms('validate'))}       | {stats([r.plan_ms for r in res])} | "
            f"{sum(r.success for r in res)}/{len(res)}"
        )

    n = min(a.ablation_size, len(samples.data))
    sub = samples.__class__(samples.data[:n], samples.obstacle_radius, samples.seed)
    e = Embedding(z=emb.z[:n], collision=emb.collision[:n])
    tasks = random_static_tasks(a.tasks, seed=a.seed + 200)
    print(f"\nR^2 vs R^18 ablation: {n} nodes, {a.tasks} static tasks, 2 unseen obstacles each")
    rows = []
    for space in ("latent", "ambient"):
        t0 = time.perf_counter()
        g = build_graph(e, sub, GraphConfig(k=12, space=space))
        build_s = time.perf_counter() - t0
        for direct in (False, True):
            planner = LatentGraphPlanner(g, LatentGraphOptions(direct_first=direct), world=world)
            run_tasks(planner, random_static_tasks(2, seed=1))
            res = run_tasks(planner, tasks)
            ok = [r for r in res if r.success]
            rows.append(
                (
                    space,
                    direct,
                    g.x.shape[1],
                    len(ok) / len(res),
                    np.median([r.plan_ms for r in res]),
                    np.median([r.t[-1] for r in ok]) if ok else np.nan,
                    build_s,
                )
            )
    print(
        f"{'graph':>8} {'direct first':>12} {'D':>3} {'success':>8} {'plan ms (med)':>14} {'motion s (med)':>15}"
        f" {'build s':>8}   | paper: success, time"
    )
    paper = {"latent": "97.23%, 5.36 s", "ambient": "32.38%, 47.61 s"}
    for space, direct, d, succ, pm, motion, bs in rows:
        print(f"{space:>8} {direct!s:>12} {d:3d} {succ:8.1%} {pm:14.1f} {motion:15.2f} {bs:8.1f}   | {paper[space]}")
    print("(the paper's time is its whole computation per task; ours is the planning call and the planned motion)")


if __name__ == "__main__":
    main()
