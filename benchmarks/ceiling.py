"""What is possible at all: label each task with whether a timed motion within the limits solves it.

Given the true ball and unlimited planning time (planning takes no simulated time here), the arm starts
from rest at `start_q` at t = 0 (static) or the reaction time after the camera first sees the ball
(flying: when the estimator can first act) and every point of the flight inside the catch region is tried as the interception point, with
every route the space-time planner knows and generous budgets: the straight segment with waits,
two-segment detours through many graph nodes, graph routes around the moving obstacles swept and as
they are. A task counts as solved when some motion, holding its goal clear until the ball was predicted
there, brings the catch point within the catch radius of the true ball before the time limit (on its
way, too) and keeps the space-time margin from every obstacle (sphere model, so also on the meshes).

This is a lower bound of the true ceiling (a motion these route families miss may exist), measured
with the same checks the loop uses.

    python benchmarks/ceiling.py --scenarios data/scenarios-blocking.h5 --graph artifacts/graph.h5 \
        [--out artifacts/ceiling-blocking.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import time
from pathlib import Path

import numpy as np

from dvi.control.loop import ControlOptions, interception_candidates
from dvi.control.truth import judge
from dvi.data.schema import read_scenarios
from dvi.planners.base import Goal
from dvi.planners.latent import LatentGraphOptions, LatentGraphPlanner
from dvi.planners.spacetime import SpaceTimeGraphPlanner, SpaceTimePlannerOptions
from dvi.tracking.flight import ball_state
from dvi.world.ik import solve_ik
from dvi.world.obstacles import Obstacles


class TrueBall:
    """The estimator interface on the true flight (for the ceiling only: the loop never sees this)."""

    def __init__(self, sc, i: int) -> None:
        self.sc, self.i = sc, i

    def predict(self, t):
        return ball_state(self.sc, self.i, np.atleast_1d(np.asarray(t, float)))[0]


def solve_task(planner: SpaceTimeGraphPlanner, sc, i: int, reaction_s: float, options: ControlOptions):
    """(solved, route, arrival s) for task i."""
    tolerance = options.flat()["goal_tolerance"]
    used = ~np.isnan(sc.obstacle_radius[i])
    q0 = np.asarray(sc.start_q[i], float)
    flying = int(sc.kind[i]) == 1
    t0 = 0.0
    if flying:  # the estimator can first act reaction_s after the camera first sees the ball
        from dvi.tracking.camera import Camera, frame_times

        times = frame_times(sc, i)
        seen = Camera.of(sc).first_seen(times, ball_state(sc, i, times)[0])
        if seen is None:
            return False, "", float("nan")
        t0 = seen + reaction_s
    obs = Obstacles(
        sc.obstacle_p0[i][used] + t0 * sc.obstacle_v[i][used], sc.obstacle_radius[i][used], sc.obstacle_v[i][used]
    )
    limit = float(sc.time_limit[i])
    if not flying:
        q_ik, _err = solve_ik(q0[None], sc.target[i][None], iterations=60)
        result = planner.plan(q0, Goal(sc.target[i], tolerance, q_ik[0]), obs)
        ok = result.success and float(result.t[-1]) <= limit
        return ok, result.reason if ok else "", float(result.t[-1]) if result.success else float("nan")
    cands = [
        c for c in interception_candidates(TrueBall(sc, i), t0, limit, q0, options.interception) if c.q is not None
    ]
    for c in sorted(cands, key=lambda c: c.lower_bound - c.time):  # most slack first
        hold = c.time - t0
        timed = planner.straight(q0, c.q, obs, hold)
        if timed is not None:
            q, t = timed.trajectory(final_hold=True)
            when = catches(sc, i, q, t0 + t)
            if when is not None:
                return True, "wait, then straight" if timed.waited else "direct segment", when
        result = planner.plan(q0, Goal(c.point, tolerance, c.q, hold), obs)
        if result.success:
            q, t = result.q, t0 + result.t
            if t[-1] < c.time:  # the plan holds the goal clear until the ball arrives
                q, t = np.vstack([q, q[-1:]]), np.append(t, c.time)
            when = catches(sc, i, q, t)
            if when is not None:
                return True, result.reason, when
    return False, "", float("nan")


def catches(sc, i: int, q: np.ndarray, t: np.ndarray, step: float = 0.005) -> float | None:
    """First time (s) at which the catch point of the motion q (T, 7) at times t (T,) (linear between
    samples, every `step` s) comes within the catch radius of the true ball before the time limit, as the
    success rule judges it (`dvi.control.truth.judge`); None if never."""
    ts = np.arange(t[0], min(t[-1], float(sc.time_limit[i])) + 1e-9, step)
    if not len(ts):
        return None
    qs = np.stack([np.interp(ts, t, q[:, j]) for j in range(7)], axis=1)
    verdict = judge(sc, i, ts, qs)
    return verdict.catch_time if verdict.caught else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", required=True, type=Path)
    ap.add_argument("--graph", required=True, type=Path)
    ap.add_argument("--tasks", type=int, default=0, help="first N tasks only (0 = all)")
    ap.add_argument(
        "--reaction",
        type=float,
        default=0.15,
        help="s after the camera first sees the ball that the arm may first move",
    )
    ap.add_argument("--out", type=Path, default=None, help="JSON file for the labels (the report can read it)")
    args = ap.parse_args()
    sc = read_scenarios(args.scenarios)
    generous = SpaceTimePlannerOptions(
        route_budget_s=1.0,
        via_nodes=64,
        time_budget_s=10.0,
        goal_alternatives=64,
        route_sweeps=(2.0, 1.0, 0.5, 0.0),
        exact_fallback=True,
    )
    planner = SpaceTimeGraphPlanner(LatentGraphPlanner.from_file(args.graph, LatentGraphOptions(margin=0.0)), generous)
    options = ControlOptions()
    n = len(sc) if args.tasks == 0 else min(args.tasks, len(sc))
    solved, routes = np.zeros(n, bool), []
    w0 = time.perf_counter()
    for i in range(n):
        ok, route, _ = solve_task(planner, sc, i, args.reaction, options)
        solved[i] = ok
        routes.append(route)
    kind = np.asarray(sc.kind[:n])
    print(f"ceiling of {args.scenarios} ({n} tasks, {time.perf_counter() - w0:.0f} s):")
    for label, k in (("static", 0), ("flying", 1)):
        m = kind == k
        if m.any():
            print(f"  {label}: {solved[m].sum()} of {m.sum()} solvable ({solved[m].mean():.1%})")
    counts = {r: routes.count(r) for r in sorted(set(routes)) if r}
    print("  solved by:", ", ".join(f"{k} x{v}" for k, v in counts.items()))
    if args.out is not None:
        digest = hashlib.sha256(Path(args.scenarios).read_bytes()).hexdigest()
        args.out.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.out.with_suffix(".tmp")
        tmp.write_text(
            json.dumps(
                {
                    "scenarios": str(args.scenarios),
                    "scenarios_sha256": digest,
                    "reaction_s": args.reaction,
                    "solved": solved.tolist(),
                    "route": routes,
                    "options": dataclasses.asdict(generous),
                },
                indent=1,
            )
        )
        tmp.replace(args.out)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
