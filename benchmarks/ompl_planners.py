"""Success rate and plan time of the OMPL baselines on seeded random queries with blocking spheres.

Each query: a random collision-free start and goal configuration (goal = its catch point,
0.01 m tolerance) and 1-3 spheres (radius 4-8 cm), each centred on the catch point's path along
a straight joint-space motion (at 30-70 % of the way): first to the goal configuration, then to
any IK goal configuration (the planners' own goal set) still reachable by a straight motion.
Queries still open after 3 spheres, or with no free IK goal, are redrawn; the start keeps 2 cm
clearance. So no planner can succeed with the direct motion. Every algorithm gets the same queries.

    .venv/bin/python benchmarks/ompl_planners.py [--queries 20] [--budget 0.5] [--seed 0]

plan ms is the wall time of the whole call (IK, search, simplification, validation, timing),
over all calls; "succ ms" only over successful ones; "traj s" is the median trajectory duration.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks._common import median_p95
from dvi.planners.base import Goal
from dvi.planners.ompl_planners import ALGORITHMS, OmplOptions, OmplPlanner
from dvi.world.checker import CollisionChecker
from dvi.world.kinematics import catch_point
from dvi.world.limits import sample_uniform
from dvi.world.obstacles import Obstacles
from dvi.world.panda import PandaWorld
from dvi.world.paths import interpolate


def make_queries(n: int, seed: int, world: PandaWorld) -> list[tuple[np.ndarray, Goal, Obstacles]]:
    """n queries whose direct motion to every collision-free IK goal configuration is blocked."""
    rng = np.random.default_rng(seed)
    ik = OmplPlanner(OmplOptions(seed=seed), world)  # the same (deterministic) goal set the planners see
    free = CollisionChecker(np.zeros((0, 3)), np.zeros(0), world=world)
    queries = []
    while len(queries) < n:
        q0, q1 = sample_uniform(rng, 2, margin=0.2)
        goal = Goal(catch_point(q1[None])[0], tolerance=0.01)
        if not free.configs_free(np.stack([q0, q1])).all():
            continue
        if np.linalg.norm(goal.point - catch_point(q0[None])[0]) < 0.2:
            continue
        centres, radii, target = np.zeros((0, 3)), np.zeros(0), q1
        for _ in range(3):  # a sphere on the catch point's path of a still-free direct motion
            line = interpolate(q0, target, 0.01)
            c = catch_point(line[int(rng.uniform(0.3, 0.7) * (len(line) - 1))][None])
            centres, radii = np.concatenate([centres, c]), np.append(radii, rng.uniform(0.04, 0.08))
            check = CollisionChecker(centres, radii, margin=0.01, world=world)
            goals = ik.goal_configurations(q0, goal, check)
            open_goals = [g for g in goals if check.segment_free(q0, g)]
            if not open_goals:
                break
            target = open_goals[0]
        clear = CollisionChecker(centres, radii, margin=0.02, world=world).config_free(q0)
        if clear and len(goals) and not open_goals:
            queries.append((q0, goal, Obstacles(centres, radii, np.zeros((len(radii), 3)))))
    return queries


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--queries", type=int, default=20)
    ap.add_argument("--budget", type=float, default=0.5, help="time budget per call, s")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--algorithms", default=",".join(ALGORITHMS))
    ap.add_argument("--range", type=float, default=0.0, help="extension step, rad (0 = OMPL default)")
    args = ap.parse_args()

    world = PandaWorld()
    queries = make_queries(args.queries, args.seed, world)
    n_obs = [len(o) for _, _, o in queries]
    print(
        f"{len(queries)} queries, obstacles per query: {np.bincount(n_obs, minlength=4)[1:]} (1/2/3), "
        f"budget {args.budget:g} s, range {args.range:g} rad, seed {args.seed}"
    )
    header = (
        f"{'algorithm':<11} {'success':>8} {'plan ms med':>11} {'p95':>7} {'succ ms med':>11} "
        f"{'traj s med':>10} {'expans med':>10}  failures"
    )
    print(header)
    print("-" * len(header))
    for algorithm in args.algorithms.split(","):
        options = OmplOptions(algorithm=algorithm, time_budget_s=args.budget, range=args.range, seed=args.seed)
        planner = OmplPlanner(options, world)
        ms, ok, dur, exp, reasons = [], [], [], [], {}
        t0 = time.perf_counter()
        for q0, goal, obstacles in queries:
            r = planner.plan(q0, goal, obstacles)
            ms.append(r.plan_ms)
            ok.append(r.success)
            exp.append(r.expansions)
            if r.success:
                dur.append(r.t[-1])
            else:
                key = r.reason.split(" (")[0]
                reasons[key] = reasons.get(key, 0) + 1
        ms, ok = np.array(ms), np.array(ok)
        succ_ms = f"{np.median(ms[ok]):11.1f}" if ok.any() else f"{'-':>11}"
        traj = f"{np.median(dur):10.2f}" if dur else f"{'-':>10}"
        fails = "; ".join(f"{k}: {v}" for k, v in reasons.items())
        med, p95 = median_p95(ms)
        print(
            f"{algorithm:<11} {ok.sum():>4d}/{len(ok):<3d} {med:11.1f} {p95:7.1f} "
            f"{succ_ms} {traj} {np.median(exp):10.0f}  {fails}  [{time.perf_counter() - t0:.0f} s]"
        )


if __name__ == "__main__":
    main()
