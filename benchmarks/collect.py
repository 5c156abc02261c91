"""Collect throughput: samples/s of `dvi collect` on this machine (target >= 5,000/s on 2 cores).

.venv/bin/python benchmarks/collect.py [--samples 20000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from dvi.data.collect import CollectConfig, collect


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    cores = os.cpu_count()
    for workers in sorted({1, cores}):
        rates = []
        for r in range(args.repeats):
            t0 = time.perf_counter()
            out = collect(CollectConfig(samples=args.samples, seed=r, workers=workers))
            rates.append(args.samples / (time.perf_counter() - t0))
        print(
            f"workers={workers}: median {statistics.median(rates):,.0f} samples/s over {args.repeats} runs "
            f"of {args.samples} (min {min(rates):,.0f}, max {max(rates):,.0f}); colliding {out.collision.mean():.1%}"
        )
    print("target: >= 5,000 samples/s on 2 cores")


if __name__ == "__main__":
    main()
