"""Variants of the control loop, paired on the same throws: catches, catches of those the ceiling solves,
and the planning calls' median / p95, one line per variant, all in one run (so in the same hour).

A variant is `base` (the loop as it is) or comma-separated `key=value` overrides. A key is an option of
`ControlOptions` (the loop; its leaf name), `goal_alternatives` or `alternative_spread` (the space-time
planner's other IK solutions; a spread is `0.5/1.0`), or `release_frames` / `n_init` (the EKF). Every
episode runs `dvae`'s planner with real planning time (`dvi.evaluation.episode_runner.run_task`) and is
judged on the truth (`dvi.control.truth.judge`); these are what-ifs for choosing options on dev throws,
not evaluations (no re-check, no file written). Repeat a variant to see the run-to-run spread
(docs/history.md, session 16, gives it on the dev sets).

    python benchmarks/variants.py --scenarios /tmp/dev/fly8.h5 --ceiling /tmp/dev/fly8-ceiling.json \
        --variant base --variant alternative_candidates=4,goal_alternatives=16 --variant base
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time
from pathlib import Path

import numpy as np

from benchmarks._common import GRAPH, add_throw_arguments, median_p95, throws_of

#: Planner attributes a variant may set (the space-time planner's other IK solutions).
PLANNER_KEYS = ("goal_alternatives", "alternative_spread")
#: EKF parameters a variant may set.
ESTIMATOR_KEYS = ("release_frames", "n_init")


def parse_variant(text: str) -> tuple[dict, dict, dict]:
    """'base' or 'key=value,...' -> (control overrides as `ControlOptions.with_values` takes them, planner
    overrides, EKF overrides); a key that is none of them, or a value of the wrong kind, is a ValueError
    naming the valid keys."""
    from dvi.control.options import ControlOptions, leaf_keys

    keys, values = leaf_keys(), ControlOptions().flat()
    control, planner, estimator = {}, {}, {}
    if text.strip() == "base":
        return control, planner, estimator
    for item in text.split(","):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep:
            raise ValueError(f"variant item {item!r} is not key=value")
        if key in PLANNER_KEYS:
            planner[key] = tuple(float(v) for v in value.split("/")) if key == "alternative_spread" else int(value)
        elif key in ESTIMATOR_KEYS:
            estimator[key] = int(value)
        elif key in keys:
            kind = {bool: lambda v: v.lower() in ("1", "true", "yes"), int: int, float: float}.get(type(values[key]))
            if kind is None:
                raise ValueError(f"variant key {key!r} is a {type(values[key]).__name__}, which a variant cannot set")
            control[keys[key]] = kind(value)
        else:
            valid = sorted(keys) + list(PLANNER_KEYS) + list(ESTIMATOR_KEYS)
            raise ValueError(f"unknown variant key {key!r}; valid: {', '.join(valid)}")
    return control, planner, estimator


def _episode(args) -> tuple[bool, list[float]]:
    variant, path, i, graph = args
    from dvi.control.options import ControlOptions
    from dvi.evaluation.episode_runner import load_scenarios, run_task
    from dvi.evaluation.methods import parse_method, resolve_graphs
    from dvi.tracking.estimators import make_estimator

    control, planner_keys, estimator_keys = parse_variant(variant)
    spec, graph_path = parse_method("dvae"), Path(graph)
    record = run_task(
        path,
        i,
        spec,
        resolve_graphs([spec], graph_path, graph_path.parent, {}),
        options=ControlOptions().with_values(control),
        planner_overrides=planner_keys,
        estimator=make_estimator("ekf", load_scenarios(path), i, **estimator_keys),
        recheck=False,
    )
    if record.crashed:
        raise RuntimeError(f"{path} task {i}, variant {variant!r}: {record.failure_reason}")
    return record.success, record.calls.wall_ms.tolist()


def main() -> None:
    from dvi.errors import ArtifactError

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_throw_arguments(ap)
    ap.add_argument("--variant", action="append", required=True, help="'base' or key=value,... (repeat)")
    ap.add_argument("--graph", default=str(GRAPH), help="the latent graph `dvae` plans on")
    args = ap.parse_args()
    for v in args.variant:
        try:
            parse_variant(v)
        except ValueError as e:
            ap.error(str(e))
    try:
        throws, solved = throws_of(args.scenarios, args.ceiling)
    except (ValueError, ArtifactError) as e:
        ap.error(str(e))
    print(f"{len(throws)} throws of {', '.join(args.scenarios)}")
    t0 = time.perf_counter()
    with mp.get_context("fork").Pool(args.workers) as pool:
        for variant in args.variant:
            out = pool.map(_episode, [(variant, p, i, args.graph) for p, i in throws], chunksize=1)
            ok = np.array([o for o, _ in out])
            ms = np.concatenate([m for _, m in out])
            line = f"  {variant}: {ok.sum()}/{len(ok)}"
            if solved is not None:
                line += f", of the ceiling's {ok[solved].sum()}/{solved.sum()}"
            med, p95 = median_p95(ms)
            line += f"; calls {med:.1f} / {p95:.1f} ms (median / p95)"
            print(line, flush=True)
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
