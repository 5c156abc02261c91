"""`dvi collect`: 18-D samples of the Panda and a point obstacle, from PyBullet."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from dvi.commands._common import console, progress_bar, stage
from dvi.data.artifact import check_writable
from dvi.data.collect import CollectConfig, collect
from dvi.data.schema import write_samples


@stage
def main(
    samples: int = typer.Option(..., "--samples", "-n", help="Number of samples to draw (> 0)."),
    out: Path = typer.Option(Path("data/samples.h5"), "--out", "-o", help="Output dvi.samples/1 file."),
    seed: int = typer.Option(0, "--seed", help="Random seed; the output is the same for any --workers."),
    workers: int = typer.Option(0, "--workers", "-w", help="Worker processes (0 = every core)."),
    obstacle_radius: float = typer.Option(
        0.05, "--obstacle-radius", help="Radius (m) of the sphere around the obstacle point used for the flag."
    ),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing output."),
    executor: str = typer.Option(
        "local",
        "--executor",
        help="Where sample chunks run: local (--workers processes) or ray (one Ray task of one CPU per chunk, "
        "retried if its worker dies); the samples are the same either way.",
    ),
    ray_address: str = typer.Option(
        None,
        "--ray-address",
        help="Ray cluster to run on with --executor ray (default: $RAY_ADDRESS, else a local instance of "
        "--workers CPUs).",
    ),
) -> None:
    """Draw uniform collision-free Panda configurations with a point obstacle and an exact mesh collision flag."""
    config = CollectConfig(
        samples=samples,
        seed=seed,
        workers=workers,
        obstacle_radius=obstacle_radius,
        executor=executor,
        ray_address=ray_address or None,
    )
    check_writable(out, force)
    with progress_bar() as bar:
        task = bar.add_task("collect", total=config.samples, info="")
        t0 = time.monotonic()

        def progress(k: int) -> None:
            bar.advance(task, k)
            rate = bar.tasks[0].completed / max(time.monotonic() - t0, 1e-9)
            bar.update(task, info=f"{rate:,.0f} samples/s")

        result = collect(config, progress=progress)
    write_samples(out, result, config=config, force=force)
    console.print(
        f"wrote {out}: {len(result.data)} samples, {result.collision.mean():.1%} colliding "
        f"(obstacle radius {config.obstacle_radius} m, seed {config.seed})"
    )
