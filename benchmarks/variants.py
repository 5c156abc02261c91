"""Variants of the control loop, paired on the same throws: catches, catches of those the ceiling solves,
and the planning calls' median / p95, one line per variant, all in one run (so in the same hour).

A variant is `base` (the loop as it is) or comma-separated `key=value` overrides. A key is a field of
`ControlOptions` (the loop), `goal_alternatives` or `alternative_spread` (the space-time planner's other
IK solutions; a spread is `0.5/1.0`), or `release_frames` / `n_init` (the EKF). Every episode runs `dvae`'s
planner with real planning time and is judged on the truth (`dvi.control.truth.judge`); these are
what-ifs for choosing options on dev throws, not evaluations (no re-check, no file written). Repeat a
variant to see the run-to-run spread (docs/evaluation.md, "Session 16", gives it on the dev sets).

    python benchmarks/variants.py --scenarios /tmp/dev/fly8.h5 --ceiling /tmp/dev/fly8-ceiling.json \
        --variant base --variant alternative_candidates=4,goal_alternatives=16 --variant base
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing as mp
import time
from pathlib import Path

import numpy as np

GRAPH = Path("artifacts/graph.h5")
#: Planner attributes a variant may set (the space-time planner's other IK solutions).
PLANNER_KEYS = ("goal_alternatives", "alternative_spread")
#: EKF parameters a variant may set.
ESTIMATOR_KEYS = ("release_frames", "n_init")


def parse_variant(text: str) -> tuple[dict, dict, dict]:
    """'base' or 'key=value,...' -> (ControlOptions overrides, planner overrides, EKF overrides); a key that
    is none of them, or a value of the wrong kind, is a ValueError naming the valid keys."""
    from dvi.control.options import ControlOptions

    fields = {f.name: f.type for f in dataclasses.fields(ControlOptions)}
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
        elif key in fields:
            kind = {"bool": lambda v: v.lower() in ("1", "true", "yes"), "int": int, "float": float}.get(fields[key])
            if kind is None:
                raise ValueError(f"variant key {key!r} is a {fields[key]}, which a variant cannot set")
            control[key] = kind(value)
        else:
            valid = sorted(fields) + list(PLANNER_KEYS) + list(ESTIMATOR_KEYS)
            raise ValueError(f"unknown variant key {key!r}; valid: {', '.join(valid)}")
    return control, planner, estimator


def dev_throws(scenarios: list[str], ceilings: list[str]) -> tuple[list[tuple[str, int]], np.ndarray | None]:
    """The throws of the scenario files, as (path, task), and which of them the ceiling solves ((N,) bool,
    from `ceilings[n]`, the `benchmarks/ceiling.py` labels of `scenarios[n]`), or None without ceilings.

    A ceiling file that labels other tasks is an `ArtifactError`; a count that differs is a ValueError."""
    from dvi.data.artifact import sha256_file
    from dvi.data.schema import read_scenarios
    from dvi.evaluation.report import ceiling_solved

    if ceilings and len(ceilings) != len(scenarios):
        raise ValueError(f"give one ceiling file per scenarios file, or none ({len(ceilings)} for {len(scenarios)})")
    throws, solved = [], []
    for n, path in enumerate(scenarios):
        kind = np.asarray(read_scenarios(path).kind)
        idx = np.flatnonzero(kind == 1)
        throws += [(path, int(i)) for i in idx]
        if ceilings:
            solved.append(ceiling_solved(ceilings[n], len(kind), sha256_file(path))[idx])
    return throws, (np.concatenate(solved) if ceilings else None)


def _episode(args) -> tuple[bool, list[float]]:
    variant, path, i, graph = args
    from dvi.control.controller import Controller
    from dvi.control.options import ControlOptions
    from dvi.control.truth import judge
    from dvi.evaluation.methods import PlannerSettings, parse_method, resolve_graphs
    from dvi.evaluation.run import _planner, _scenarios
    from dvi.tracking.camera import camera_frames
    from dvi.tracking.estimators import make_estimator

    control, planner_keys, estimator_keys = parse_variant(variant)
    spec, graph_path = parse_method("dvae"), Path(graph)
    # `_planner` keeps one planner per worker process: a variant's attributes are restored below.
    planner = _planner(spec, resolve_graphs([spec], graph_path, graph_path.parent, {}), PlannerSettings())
    saved = {k: getattr(planner, k) for k in PLANNER_KEYS}
    sc = _scenarios(path)
    try:
        for k, v in planner_keys.items():
            setattr(planner, k, v)
        estimator = make_estimator("ekf", sc, i, **estimator_keys)
        options = dataclasses.replace(ControlOptions(), **control)
        ep = Controller(sc, i, planner, estimator, camera_frames(sc, i), options).run()
    finally:
        for k, v in saved.items():
            setattr(planner, k, v)
    return bool(judge(sc, i, ep.t, ep.q).success), [c.wall_ms for c in ep.calls]


def main() -> None:
    from dvi.errors import ArtifactError

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", required=True, action="append", help="scenarios file (repeat for several)")
    ap.add_argument(
        "--ceiling",
        action="append",
        default=[],
        help="benchmarks/ceiling.py output of each --scenarios, in the same order (optional)",
    )
    ap.add_argument("--variant", action="append", required=True, help="'base' or key=value,... (repeat)")
    ap.add_argument("--graph", default=str(GRAPH), help="the latent graph `dvae` plans on")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    for v in args.variant:
        try:
            parse_variant(v)
        except ValueError as e:
            ap.error(str(e))
    try:
        throws, solved = dev_throws(args.scenarios, args.ceiling)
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
            line += f"; calls {np.median(ms):.1f} / {np.percentile(ms, 95):.1f} ms (median / p95)"
            print(line, flush=True)
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
