"""Training speed of the D-VAE at the paper's scale: seconds per epoch and the projected full run.

    .venv/bin/python benchmarks/train.py [--samples 200000] [--data PATH] [--epochs 2] [--threads 1 2]

Draws the samples with `dvi collect`'s library (or reads --data), then for each thread
count trains `--epochs` epochs and prints the k-NN affinity time, seconds per epoch,
and the projected time of full runs (default: TrainConfig().epochs and 60 epochs). Target: a
full run at 200k samples in <= 15 minutes on 2 CPU cores.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=200_000)
    ap.add_argument("--data", default="", help="an existing dvi.samples/1 file (else collect --samples)")
    ap.add_argument("--epochs", type=int, default=2, help="epochs to time")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--model", default="dvae", choices=["dvae", "vae"])
    ap.add_argument("--full-epochs", type=int, nargs="+", default=[], help="epochs of the projected full runs")
    args = ap.parse_args()

    import torch

    from dvi.data.schema import Samples, read_samples
    from dvi.model.train import TrainConfig, train

    if args.data:
        samples = read_samples(args.data)
        samples = Samples(samples.data[: args.samples], samples.obstacle_radius, samples.seed)
        print(f"samples: {len(samples.data)} rows from {args.data}")
    else:
        from dvi.data.collect import CollectConfig, collect

        t = time.perf_counter()
        samples = collect(CollectConfig(samples=args.samples, seed=0, workers=2))
        print(f"samples: collected {len(samples.data)} in {time.perf_counter() - t:.1f} s")
    full_epochs = args.full_epochs or [TrainConfig().epochs, 60]  # the default, and `make paper`'s EPOCHS
    print(f"machine: {os.cpu_count()} cores visible, torch {torch.__version__}, load average {os.getloadavg()[0]:.2f}")
    for threads in args.threads:
        cfg = TrainConfig(model=args.model, epochs=args.epochs, threads=threads, device="cpu")
        t = time.perf_counter()
        m = train(samples, cfg)
        wall = time.perf_counter() - t
        per_epoch = float(np.mean(m.history["seconds"]))
        knn = float(m.info.get("knn_seconds", 0.0))
        other = wall - knn - float(np.sum(m.history["seconds"]))  # standardise, calibrate, set-up
        full = ", ".join(f"{e} epochs {(knn + other + e * per_epoch) / 60:.1f} min" for e in full_epochs)
        print(
            f"threads {threads}: k-NN {knn:.1f} s, {per_epoch:.2f} s/epoch "
            f"({len(samples.data) // cfg.batch_size} steps of {cfg.batch_size}), other {other:.1f} s; "
            f"projected full runs: {full} (target <= 15 min) [load {os.getloadavg()[0]:.2f}]"
        )


if __name__ == "__main__":
    main()
