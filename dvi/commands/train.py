"""`dvi train`: fit the D-VAE (or the plain VAE ablation) to a samples file; weights + config as HDF5."""

from __future__ import annotations

from pathlib import Path

import typer

from dvi.commands._common import console, progress_bar, stage
from dvi.data.artifact import check_writable
from dvi.data.schema import read_samples


@stage
def main(
    samples: Path = typer.Option(Path("data/samples.h5"), "--samples", "-s", help="Input dvi.samples/1 file."),
    out: Path = typer.Option(Path("artifacts/dvae.h5"), "--out", "-o", help="Output dvi.model/1 file."),
    latent_dim: int = typer.Option(2, "--latent-dim", "-d", help="Latent dimension D, 1 to 18 (default 2)."),
    epochs: int = typer.Option(40, "--epochs", "-e", help="Passes over the samples (default 40)."),
    seed: int = typer.Option(0, "--seed", help="Seed of weights, shuffling and noise; CPU runs are repeatable."),
    model: str = typer.Option(
        "dvae", "--model", help="dvae (diffusion-map loss + orthonormal code) or vae (ablation)."
    ),
    device: str = typer.Option("auto", "--device", help="auto (CUDA when present), cpu or cuda."),
    batch_size: int = typer.Option(512, "--batch-size", help="Anchors per mini-batch (default 512)."),
    threads: int = typer.Option(1, "--threads", help="torch CPU threads (default 1; 0 = torch's default, all cores)."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing output."),
) -> None:
    """Train the D-VAE: diffusion-map encoder, random-walk covariance head and decoder, on 18-D samples."""
    # the stage's library: imported when the command runs, so `dvi --help` stays fast
    from dvi.model.io import save_model
    from dvi.model.train import TrainConfig, check_finite, resolve_device, train

    config = TrainConfig(
        model=model,
        latent_dim=latent_dim,
        epochs=epochs,
        seed=seed,
        device=device,
        batch_size=batch_size,
        threads=threads,
    )
    check_writable(out, force, {"samples": samples})
    resolved = resolve_device(config.device)
    data = read_samples(samples)
    check_finite(data.data, str(samples))  # the error names the file
    with progress_bar() as bar:
        task = bar.add_task("train", total=config.epochs, info="")

        def on_epoch(done: int, total: int, losses: dict[str, float]) -> None:
            parts = [f"{k} {v:.4f}" for k, v in losses.items() if v == v]  # skip NaN (dm of a vae)
            bar.update(task, completed=done, info=" ".join(parts))

        def on_phase(text: str) -> None:
            bar.update(task, description=f"train ({text})" if text != "training" else f"train {config.model}")

        trained = train(data, config, progress=on_epoch, on_phase=on_phase)
    save_model(out, trained, inputs={"samples": samples}, force=force)
    h = trained.history
    last = {k: float(h[k][-1]) for k in ("loss", "dm", "rec", "kl")}
    dm = f", dm {last['dm']:.4f}" if config.model == "dvae" else ""
    console.print(
        f"wrote {out}: {config.model}, D={config.latent_dim}, {len(data.data)} samples, {config.epochs} epochs "
        f"in {trained.info['train_seconds']:.1f} s on {resolved}; final loss {last['loss']:.4f} "
        f"(rec {last['rec']:.4f}, kl {last['kl']:.4f}{dm})"
    )
