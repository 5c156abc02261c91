"""`dvi inspect FILE`: schema, datasets, attributes and provenance of any dvi artifact; for a scenarios file
also its tasks per kind and obstacles per shape."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import typer
from rich.table import Table

from dvi.commands._common import console, stage
from dvi.data.artifact import PROVENANCE_ATTRS
from dvi.data.schema import SCENARIOS, SCENARIOS_V1, artifact_summary, read_scenarios, scenario_counts
from dvi.errors import ArtifactError


def _short(value, width: int = 90) -> str:
    if isinstance(value, np.ndarray):
        text = np.array2string(value, precision=4, threshold=12, separator=", ")
    elif isinstance(value, bytes):
        text = value.decode(errors="replace")
    else:
        text = str(value)
    text = " ".join(text.split())
    return text if len(text) <= width else text[: width - 1] + "…"


def _inputs_text(raw) -> str:
    """The input records as one line; a malformed attribute is shown as such, never a traceback."""
    try:
        records = json.loads(raw or "{}")
    except (TypeError, ValueError):
        return f"(malformed: {_short(raw, 60)})"
    if not isinstance(records, dict):
        return f"(malformed: {_short(raw, 60)})"
    parts = []
    for k, r in records.items():
        if isinstance(r, dict):
            parts.append(f"{k}: {r.get('path', '?')} ({str(r.get('sha256', ''))[:12]})")
        else:
            parts.append(f"{k}: (malformed record)")
    return "; ".join(parts) or "none"


def _scenario_lines(file: Path) -> None:
    """Tasks per kind and obstacles per shape; a file the readers refuse is shown with their reason."""
    try:
        sc = read_scenarios(file)
    except ArtifactError as exc:
        console.print(f"tasks not counted: {exc}")
        return
    counts = scenario_counts(sc)
    kinds = ", ".join(f"{name} {n}" for name, n in counts["kind"].items())
    shapes = ", ".join(f"{name} {n}" for name, n in counts["shape"].items())
    slots = sc.obstacle_shape.size
    console.print(f"tasks {len(sc)}: {kinds}")
    console.print(f"obstacles {sum(counts['shape'].values())} in {slots} slots: {shapes}")


@stage
def main(
    file: Path = typer.Argument(..., help="Any dvi HDF5 artifact."),
    max_datasets: int = typer.Option(40, "--max-datasets", help="Datasets listed at most (the rest are counted)."),
) -> None:
    """Print an artifact's schema, datasets (shape, dtype), attributes and provenance (and a scenarios file's
    tasks per kind and obstacles per shape)."""
    info = artifact_summary(file)
    console.print(f"[bold]{file}[/bold]  schema [cyan]{info['schema']}[/cyan]")
    if info["schema"] in (SCENARIOS, SCENARIOS_V1):
        _scenario_lines(file)
    prov = Table(title="provenance", show_header=False)
    for key in PROVENANCE_ATTRS[1:]:
        value = info["attrs"].get(key, "")
        if key == "inputs":
            value = _inputs_text(value)
        prov.add_row(key, _short(value, 120))
    console.print(prov)
    attrs = Table(title="attributes")
    attrs.add_column("name")
    attrs.add_column("value")
    for key, value in info["attrs"].items():
        if key not in PROVENANCE_ATTRS:
            attrs.add_row(key, _short(value))
    console.print(attrs)
    ds = Table(title=f"datasets ({len(info['datasets'])})")
    for col in ("name", "shape", "dtype"):
        ds.add_column(col)
    for name, shape, dtype in info["datasets"][:max_datasets]:
        ds.add_row(name, str(shape), dtype)
    if len(info["datasets"]) > max_datasets:
        ds.add_row(f"… {len(info['datasets']) - max_datasets} more", "", "")
    console.print(ds)
