"""`dvi embed`: latent codes of every sample (dvi.embedding/1), quality figures and the embedding figure."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from dvi.commands._common import console, stage
from dvi.data.artifact import check_writable, together
from dvi.data.schema import read_samples, write_embedding
from dvi.errors import ArtifactError


@stage
def main(
    model: Path = typer.Option(Path("artifacts/dvae.h5"), "--model", "-m", help="Input dvi.model/1 file."),
    samples: Path = typer.Option(Path("data/samples.h5"), "--samples", "-s", help="Input dvi.samples/1 file."),
    out: Path = typer.Option(
        Path("artifacts/embedding.h5"),
        "--out",
        "-o",
        help="Output dvi.embedding/1 file; the figure goes to <out dir>/figures/<out stem>.png (embedding.png).",
    ),
    latent_dim: int = typer.Option(0, "--latent-dim", help="If > 0, refuse a model of another latent dimension."),
    seed: int = typer.Option(0, "--seed", help="Seed of the held-out split and subsample of the quality figures."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing output."),
) -> None:
    """Embed every sample with a trained model; store and print flag k-NN accuracy, decoder errors, trustworthiness."""
    # the stage's library: imported when the command runs, so `dvi --help` stays fast
    from dvi.model.embed import EmbedConfig, embed, embedding_figure
    from dvi.model.io import load_model

    config = EmbedConfig(seed=seed)
    inputs = {"model": model, "samples": samples}
    # named after the output, so artifacts/embedding-vae.h5 does not overwrite figures/embedding.png
    figure_path = out.parent / "figures" / f"{out.stem}.png"
    check_writable(out, force, inputs)
    check_writable(figure_path, force, inputs, what="figure")
    trained = load_model(model)
    if latent_dim > 0 and trained.latent_dim != latent_dim:
        raise ArtifactError(f"{model} has latent_dim {trained.latent_dim}, but --latent-dim {latent_dim} was asked for")
    data = read_samples(samples)
    emb = embed(trained, data, config, model_path=str(model), samples_path=str(samples))
    emb = type(emb)(
        z=emb.z,
        collision=emb.collision,
        z_logvar=emb.z_logvar,
        model=trained.arch.kind,
        samples=str(samples),
        quality=emb.quality,
    )
    with together():  # the embedding and its figure appear together or not at all
        write_embedding(
            out, emb, config={"embed": config, "model": str(model), "samples": str(samples)}, inputs=inputs, force=force
        )
        title = f"{trained.arch.kind} latent codes (D={trained.latent_dim}), {len(emb.z)} samples"
        figure = embedding_figure(figure_path, emb.z, emb.collision, force=force, title=title)
    table = Table(title=f"embedding quality ({trained.arch.kind}, D={trained.latent_dim})")
    table.add_column("figure")
    table.add_column("value", justify="right")
    for k, v in emb.quality.items():
        table.add_row(k, f"{v:.4f}")
    console.print(table)
    console.print(f"wrote {out}: z {emb.z.shape} ({(emb.collision > 0.5).mean():.1%} colliding); figure {figure}")
