"""Episodes per second of `dvi evaluate` on each executor, in the same run: in process, the local process pool,
and Ray (a local instance of --workers CPUs, or $RAY_ADDRESS).

    .venv/bin/python benchmarks/executor.py [--tasks 8] [--methods direct] [--workers 2] [--repeats 2]
        [--scenarios data/scenarios-eval.h5 --graph artifacts/graph.h5]

Without --scenarios it generates --tasks mixed tasks (seed 0). Each row is one `evaluate` call over the same
tasks; the first Ray call also starts its worker processes (the instance itself is started before, and its
start-up time is printed on its own). Planning time is wall time: with the machine shared by other work,
every figure drops.
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", type=Path)
    ap.add_argument("--methods", default="direct")
    ap.add_argument("--graph", type=Path)
    ap.add_argument("--graphs", type=Path)
    ap.add_argument("--tasks", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()

    from dvi.data.schema import write_scenarios
    from dvi.evaluation.run import EvaluateConfig, evaluate
    from dvi.executor import cpu_model

    if a.scenarios is None:
        from dvi.tasks.scenarios import ScenarioConfig, generate

        a.scenarios = Path(tempfile.mkdtemp()) / "sc.h5"
        write_scenarios(a.scenarios, generate(ScenarioConfig(kind="mixed", count=a.tasks, seed=0)))
    methods = tuple(m.strip() for m in a.methods.split(",") if m.strip())

    def run(executor: str, workers: int) -> tuple[float, int]:
        cfg = EvaluateConfig(
            scenarios=a.scenarios,
            methods=methods,
            graph=a.graph,
            graphs_dir=a.graphs,
            tasks=a.tasks,
            workers=workers,
            executor=executor,
        )
        t0 = time.perf_counter()
        res = evaluate(cfg)
        wall = time.perf_counter() - t0
        eps = sum(int(r.ran.sum()) for r in res.values())
        return wall, eps

    print(f"{os.cpu_count()} CPUs ({cpu_model()}); {a.tasks} tasks x {len(methods)} method(s): {', '.join(methods)}")
    print(f"{'executor':<26} {'run':>4} {'episodes':>8} {'wall s':>7} {'episodes/s':>10}")
    run("local", 1)  # warm-up in this process: planners, compiled kernels
    rows = [("local, in process", "local", 1), (f"local, {a.workers} processes", "local", a.workers)]
    for label, executor, workers in rows:
        for k in range(a.repeats):
            wall, eps = run(executor, workers)
            print(f"{label:<26} {k + 1:>4} {eps:>8} {wall:>7.2f} {eps / wall:>10.2f}")

    import ray

    t0 = time.perf_counter()
    address = os.environ.get("RAY_ADDRESS")
    if address:
        ray.init(address=address, logging_level=logging.ERROR, log_to_driver=False)
    else:
        ray.init(num_cpus=a.workers, include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False)
    cpus = int(ray.cluster_resources().get("CPU", 0))
    print(
        f"ray instance {'at ' + address if address else 'started locally'}: {cpus} CPUs, "
        f"{len(ray.nodes())} node(s), {time.perf_counter() - t0:.2f} s to start/connect"
    )
    try:
        for k in range(a.repeats):
            wall, eps = run("ray", a.workers)
            print(f"{f'ray, {cpus} CPUs':<26} {k + 1:>4} {eps:>8} {wall:>7.2f} {eps / wall:>10.2f}")
    finally:
        ray.shutdown()


if __name__ == "__main__":
    main()
