"""`dvi report`: the report of an existing evaluation (report.md + figures + CSVs), without running an episode."""

from __future__ import annotations

from pathlib import Path

import typer

from dvi.commands._common import console, stage
from dvi.data.artifact import open_h5
from dvi.data.schema import EVALUATION


@stage
def main(
    evaluation: Path = typer.Option(..., "--evaluation", "-e", help="Input dvi.evaluation/1 file."),
    out: Path = typer.Option(
        Path("artifacts/report"),
        "--out",
        "-o",
        help="Output folder (report.md, PNG figures, GIFs, episodes.csv, calls.csv).",
    ),
    scenarios: Path = typer.Option(
        None,
        "--scenarios",
        "-s",
        help="The scenarios file, when it is not at the path the evaluation names (same SHA-256).",
    ),
    no_gif: bool = typer.Option(False, "--no-gif", help="Skip the animated GIFs (a success and a failure; ~10 s)."),
    beside: Path = typer.Option(
        None, "--beside", help="Another dvi.evaluation/1 file whose success the report shows beside this one's."
    ),
    label: str = typer.Option("blocking", "--label", help="Name of these tasks in the side-by-side table."),
    beside_label: str = typer.Option("easy", "--beside-label", help="Name of the --beside tasks in that table."),
    ceiling: Path = typer.Option(
        None,
        "--ceiling",
        help="Labels of benchmarks/ceiling.py for these tasks: the report gives success over them too.",
    ),
    force: bool = typer.Option(
        False, "--force", help="Replace an existing report folder (only one that holds a report)."
    ),
) -> None:
    """Build the report of an evaluation that has already run (what `dvi evaluate --report` writes): success per method and kind, planning times, ablations, failure classes, figures and GIFs. The folder appears whole or not at all."""
    # the stage's library: imported when the command runs, so `dvi --help` stays fast
    from dvi.evaluation.report import ReportConfig, check_report_folder, check_report_inputs, write_report

    config = ReportConfig(
        gif=not no_gif, beside=beside, label=label, beside_label=beside_label, ceiling=ceiling, scenarios=scenarios
    )
    with open_h5(evaluation, EVALUATION, check_stale=False):  # refuses a missing file or another schema first
        pass
    check_report_inputs(config)
    inputs = {"--evaluation": evaluation}  # the report folder must not hold any of them
    for flag, path in (("--beside", beside), ("--ceiling", ceiling), ("--scenarios", scenarios)):
        if path is not None:
            inputs[flag] = path
    check_report_folder(out, force, inputs, what="--out")
    path = write_report(evaluation, out, config, force, what="--out")
    console.print(f"wrote {path}")
