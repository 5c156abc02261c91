"""`dvi build-graph`: the dense k-nearest-neighbour graph over the learned manifold (dvi.graph/1)."""

from __future__ import annotations

from pathlib import Path

import typer

from dvi.commands._common import console, stage
from dvi.data.artifact import check_writable
from dvi.data.schema import read_embedding, read_samples, write_graph
from dvi.errors import ArtifactError


def resolve_samples_path(recorded: str, embedding_path: Path) -> Path:
    """The samples file an embedding names: as recorded, else relative to the embedding's folder."""
    p = Path(recorded)
    if p.is_file() or p.is_absolute():
        return p
    beside = embedding_path.parent / p
    return beside if beside.is_file() else p


@stage
def main(
    embedding: Path = typer.Option(..., "--embedding", "-e", help="Input dvi.embedding/1 file (latent codes)."),
    out: Path = typer.Option(Path("artifacts/graph.h5"), "--out", "-o", help="Output dvi.graph/1 file."),
    k: int = typer.Option(12, "--k", help="Nearest neighbours per node before symmetrising (>= 1)."),
    space: str = typer.Option(
        "latent", "--space", help="latent: neighbours in the latent space; ambient: in the standardised 18-D samples."
    ),
    samples: Path = typer.Option(None, "--samples", help="The samples file (default: the one the embedding names)."),
    max_edge_rad: float = typer.Option(
        float("inf"), "--max-edge-rad", help="Drop edges longer than this in joint space (rad, L2); default keeps all."
    ),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing output."),
) -> None:
    """Join every sample to its k nearest neighbours in the latent (or ambient 18-D) space; store CSR + node data."""
    # the stage's library: imported when the command runs, so `dvi --help` stays fast
    from dvi.graph.build import GraphConfig, build_graph, connected_components

    config = GraphConfig(k=k, space=space, max_edge_rad=max_edge_rad)
    check_writable(out, force, {"embedding": embedding, **({"samples": samples} if samples else {})})
    emb = read_embedding(embedding)
    if samples is None:
        if not emb.samples:
            raise ArtifactError(f"{embedding} names no samples file; pass --samples")
        samples = resolve_samples_path(emb.samples, embedding)
        check_writable(out, force, {"samples": samples})
    data = read_samples(samples)
    graph = build_graph(emb, data, config, embedding_path=str(embedding), samples_path=str(samples))
    write_graph(out, graph, config=config, inputs={"embedding": embedding, "samples": samples}, force=force)
    labels = connected_components(graph)
    sizes = __import__("numpy").bincount(labels)
    console.print(
        f"wrote {out}: {graph.n_nodes} nodes, {graph.n_edges} directed edges in the {space} space "
        f"(k = {k}, D = {graph.x.shape[1]}), {len(sizes)} component(s), largest {sizes.max() / graph.n_nodes:.1%}"
    )
