"""Speed of ball tracking: EKF predict + update, each estimator per frame, and scenario generation.

The EKF runs on filterpy's `ExtendedKalmanFilter`; the bound that matters is the 60 Hz loop:
16.7 ms between frames, of which the EKF may take at most 2 ms (figures: docs/tracking.md).

Run: .venv/bin/python benchmarks/track.py [--tasks 100]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from dvi.tasks.scenarios import ScenarioConfig, generate
from dvi.tracking.camera import Camera, camera_frames
from dvi.tracking.estimators import ESTIMATORS, make_estimator


def _best_of(fn, repeats: int = 5, number: int = 2000) -> float:
    """Best-of-`repeats` mean seconds per call."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--tasks", type=int, default=100, help="tasks to generate for the generation timing")
    args = parser.parse_args()
    warnings.filterwarnings("ignore")

    t0 = time.perf_counter()
    sc = generate(ScenarioConfig(kind="mixed", count=args.tasks, seed=99))
    gen_s = time.perf_counter() - t0
    print(
        f"scenarios: {args.tasks} mixed tasks generated and checked in {gen_s:.1f} s "
        f"({gen_s / args.tasks * 1000:.0f} ms per task)"
    )

    i = int(np.flatnonzero(sc.kind == 1)[0])
    frames = [f for f in camera_frames(sc, i) if f.valid]
    est = make_estimator("ekf", sc, i)
    for f in frames[:4]:
        est.update(f)
    ekf = est.ekf
    x0, p0 = ekf.x.copy(), ekf.P.copy()
    z = frames[5].z
    cam = Camera.of(sc)

    def step():
        ekf.x, ekf.P = x0, p0
        ekf.predict(1 / 60)
        ekf.update(z)

    predict_us = _best_of(lambda: (setattr(ekf, "P", p0), ekf.predict(1 / 60))) * 1e6
    ekf.x = x0
    update_us = _best_of(lambda: (setattr(ekf, "x", x0), setattr(ekf, "P", p0), ekf.update(z))) * 1e6
    both_us = _best_of(step) * 1e6
    print(
        f"EKF: predict {predict_us:.1f} us, update {update_us:.1f} us, predict+update {both_us:.1f} us "
        f"(bound 2000 us of the 16,667 us between 60 Hz frames)"
    )
    del cam

    flying = np.flatnonzero(sc.kind == 1)
    lookahead = np.array([0.0, 0.1, 0.2, 0.3, 0.5])
    for name in ESTIMATORS:
        n, t_update, t_predict = 0, 0.0, 0.0
        for i in flying:
            e = make_estimator(name, sc, int(i))
            for f in camera_frames(sc, int(i)):
                if not f.valid:
                    continue
                t0 = time.perf_counter()
                e.update(f)
                t1 = time.perf_counter()
                if e.ready():
                    e.predict(f.t_available + lookahead)
                    t_predict += time.perf_counter() - t1
                t_update += t1 - t0
                n += 1
        print(
            f"{name:8s}: update {t_update / n * 1e6:7.1f} us/frame, predict 5 horizons {t_predict / n * 1e6:7.1f} "
            f"us/frame over {n} frames of {len(flying)} throws; {1 / 60 / ((t_update + t_predict) / n):.0f}x real time"
        )


if __name__ == "__main__":
    main()
