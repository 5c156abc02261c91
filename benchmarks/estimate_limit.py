"""How much the estimates limit the throws: the estimator's error by time since the camera first saw the
ball, and what one straight motion, committed once on those estimates, could catch.

For every throw of --scenarios the estimator (default `ekf`, as `dvi evaluate` builds it) is fed the
simulated camera frames. From its first answer on, at every frame:

- cross-track error: the predicted flight inside the catch region against the true path (each
  predicted point's distance to the true path; the median over the region), reported at fixed times
  after the camera first saw the ball;
- candidates: predicted points on a 20 ms grid inside the catch region with an IK solution from
  start_q; each one's slack is its predicted time less the arrival of one straight rest-to-rest
  joint-space motion from start_q within the planned-motion limits, issued `--call-s` after the
  frame, less the loop's 40 ms arrival margin.

Commit-once references (obstacles ignored, so each is optimistic for its rule; no correction after
the commitment, so the closed loop can do better):

- at the first answer: the candidate with the most slack at the estimator's first answer;
- at the last chance: the arm waits at the start until the estimate says that one more frame would
  leave no candidate in time (causal: it uses only the estimates so far), then commits;
- in hindsight: some frame and some candidate with slack would have caught (not causal: it knows
  which estimate happened to be right; an upper reference for commit-once).

A commitment catches when the true path passes within the catch radius of the committed point and the
ball gets there after the motion arrives.

With `--second-camera EYE:LOOK_AT` (m, 'x,y,z:x,y,z') the EKF also fuses the frames of a second camera of
the same kind (same intrinsics, rate, latency and noise; its own noise draws) at the same capture times:
what a second camera, which the scenarios format does not hold yet, would be worth to the estimate. The
filter starts from the scenario's camera alone, as it does today, and the times are counted from that
camera's first frame.

    python benchmarks/estimate_limit.py --scenarios data/scenarios-blocking.h5 [--estimator ekf] \
        [--second-camera=-1.5,0,2:1.7,0,0.8]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks._common import fuse, parse_pose, second_camera
from dvi.control.options import ControlOptions
from dvi.data.schema import read_scenarios
from dvi.tracking.camera import Camera, camera_frames, frame_times
from dvi.tracking.estimators import make_estimator
from dvi.tracking.flight import ball_state
from dvi.world.ik import solve_ik
from dvi.world.timing import move_times
from dvi.world.workspace import in_reach

LAGS = (0.1, 0.15, 0.2, 0.3)  # s after the camera first sees the ball
STEP = 0.02  # s, candidate grid (the loop's candidate_step_s)


def throw_report(sc, i: int, estimator: str, call_s: float, sc2=None) -> dict:
    """Cross-track errors (m) at LAGS and the three commit-once outcomes of throw i (with the second
    camera of `sc2`'s, when given, fused by the EKF)."""
    q0 = np.asarray(sc.start_q[i], float)
    limit, radius = float(sc.time_limit[i]), float(sc.catch_radius)
    margin = ControlOptions().flat()["arrival_margin_s"]
    dense = np.arange(0.0, limit + 0.2, 0.002)
    true_path = ball_state(sc, i, dense)[0]
    in_region = dense[in_reach(true_path)][::10]
    times = frame_times(sc, i)
    seen = Camera.of(sc).first_seen(times, ball_state(sc, i, times)[0])
    est, frames = make_estimator(estimator, sc, i), camera_frames(sc, i)
    others = camera_frames(sc2, i) if sc2 is not None else [None] * len(frames)
    cam2 = Camera.of(sc2) if sc2 is not None else None
    period = 1.0 / float(sc.camera_rate)

    def catches(point: np.ndarray, arrival: float) -> bool:
        near = np.flatnonzero(np.linalg.norm(true_path - point, axis=1) <= radius)
        return bool(len(near)) and dense[near[-1]] >= arrival

    errors: dict[float, float] = {}
    outcome = {"first answer": None, "last chance": None, "hindsight": False}
    for frame, other in zip(frames, others):
        est.update(frame)
        if other is not None:
            fuse(est, cam2, other)
        if not est.ready() or seen is None:
            continue
        lag = frame.t_available - seen
        if len(in_region):
            for lag_at in LAGS:
                if lag_at not in errors and lag >= lag_at - 1e-9:
                    p = np.asarray(est.predict(in_region), float).reshape(-1, 3)
                    errors[lag_at] = float(np.median(np.linalg.norm(p[:, None] - true_path[None], axis=2).min(axis=1)))
        t_go = frame.t_available + call_s
        taus = np.arange(np.ceil(t_go / STEP) * STEP, limit, STEP)
        points = np.asarray(est.predict(taus), float).reshape(-1, 3) if len(taus) else np.zeros((0, 3))
        ok = in_reach(points) & np.all(np.isfinite(points), axis=1)
        slack, arrival, chosen = np.zeros(0), np.zeros(0), points[ok]
        if ok.any():
            q, err = solve_ik(np.repeat(q0[None], int(ok.sum()), axis=0), chosen, iterations=40)
            good = err <= 5e-3
            chosen, q, taus_ok = chosen[good], q[good], taus[ok][good]
            arrival = t_go + move_times(q0, q)
            slack = taus_ok - arrival - margin
        feasible = np.flatnonzero(slack >= 0)
        if not outcome["hindsight"]:
            outcome["hindsight"] = any(catches(chosen[k], arrival[k]) for k in feasible)
        if not len(feasible):
            continue
        best = feasible[np.argmax(slack[feasible])]
        if outcome["first answer"] is None:
            outcome["first answer"] = catches(chosen[best], arrival[best])
        if outcome["last chance"] is None and slack[best] < period:
            outcome["last chance"] = catches(chosen[best], arrival[best])
    return {"errors": errors, **{k: bool(v) for k, v in outcome.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", required=True, action="append", help="scenarios file (repeat for several)")
    ap.add_argument("--estimator", default="ekf", help="estimator name (as dvi evaluate's methods use)")
    ap.add_argument("--call-s", type=float, default=0.01, help="s from a frame to the motion's start (a planning call)")
    ap.add_argument(
        "--second-camera",
        default=None,
        help="EYE:LOOK_AT, m, 'x,y,z:x,y,z': the EKF also fuses a second camera's frames",
    )
    args = ap.parse_args()
    pose2 = None
    if args.second_camera is not None:
        if args.estimator != "ekf":
            ap.error("--second-camera needs --estimator ekf")
        pose2 = parse_pose(args.second_camera, ap)
    t0 = time.perf_counter()
    rows = []
    for path in args.scenarios:
        sc = read_scenarios(path)
        sc2 = second_camera(sc, *pose2) if pose2 is not None else None
        rows += [
            throw_report(sc, i, args.estimator, args.call_s, sc2) for i in range(len(sc.kind)) if int(sc.kind[i]) == 1
        ]
    n = len(rows)
    also = f", and a second camera at {pose2[0].tolist()} looking at {pose2[1].tolist()}" if pose2 else ""
    print(
        f"{n} throws of {', '.join(args.scenarios)}; estimator {args.estimator}{also}; {time.perf_counter() - t0:.0f} s"
    )
    print("cross-track error of the predicted flight in the catch region (median over the region), cm:")
    for lag in LAGS:
        e = np.array([r["errors"][lag] for r in rows if lag in r["errors"]]) * 100
        print(
            f"  {lag:.2f} s after first seen: median {np.median(e):5.1f}, 75th percentile {np.percentile(e, 75):5.1f}"
            f" ({len(e)} throws)"
        )
    print("one straight motion from start_q, committed once (obstacles ignored):")
    for key in ("first answer", "last chance", "hindsight"):
        k = sum(r[key] for r in rows)
        print(f"  {key:13s} {k:3d} / {n} = {100 * k / max(n, 1):5.1f}%")


if __name__ == "__main__":
    main()
