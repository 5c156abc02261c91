"""Sections of report.md, each its own function: their exact lines for a small hand-made evaluation (the text
`build_report` wrote before it was split into sections), and `build_report` composing them in order."""

from __future__ import annotations

from dvi.evaluation.report import (
    ReportConfig,
    build_report,
    failure_reasons_section,
    read_report_inputs,
    recheck_section,
    success_section,
)
from tests.evaluation.helpers import make_tiny_evaluation


def test_sections_of_a_hand_made_evaluation_line_by_line(tmp_path):
    ev, _ = make_tiny_evaluation(tmp_path)
    (tmp_path / "r").mkdir()
    x = read_report_inputs(ev, tmp_path / "r", ReportConfig(gif=False))
    assert success_section(x) == [
        "## Success ratio per method",
        "",
        "| method | static (ours) | static (paper) | flying (ours) | flying (paper) |\n"
        "| --- | --- | --- | --- | --- |\n"
        "| dvae | 100.0% (n=1) | > 95% | 0.0% (n=1) | > 94% |\n"
        "| old | 100.0% (n=1) | - | 0.0% (n=1) | - |",
        "",
        "![success](success.png)",
        "",
    ]
    assert (tmp_path / "r" / "success.png").stat().st_size > 1000
    assert recheck_section(x) == [
        "## Independent re-check",
        "",
        "Every success of the loop's judge re-checked from the stored t, q and the scenario alone "
        "(`dvi.evaluation.recheck`); only confirmed ones count as successes.",
        "",
        "| method | successes (judge) | confirmed by re-check | recorded successes |\n"
        "| --- | --- | --- | --- |\n"
        "| dvae | 1 | 1 | 1 |\n"
        "| old | 1 | 1 | 1 |",
        "",
    ]
    assert failure_reasons_section(x.episodes) == ["## Failure reasons", "", "- `dvae`: missed the ball x1", ""]


def test_build_report_composes_the_sections_in_order(tmp_path):
    ev, _ = make_tiny_evaluation(tmp_path)
    text = build_report(ev, tmp_path / "r", ReportConfig(gif=False)).read_text()
    x = read_report_inputs(ev, tmp_path / "r", ReportConfig(gif=False))
    tail = "\n".join(recheck_section(x) + ["## Failure reasons", "", "- `dvae`: missed the ball x1", ""])
    assert text.startswith("# dvi evaluation report\n\nEvaluation `")
    assert text.endswith(tail)
    assert [line for line in text.splitlines() if line.startswith("## ")] == [
        "## Success ratio per method",
        "## Success against task difficulty",
        "## Planning time",
        "## How the plans were found",
        "## Embedding dimension ablation",
        "## Estimator ablation (flying tasks)",
        "## Latent embedding",
        "## One episode",
        "## Where the episodes ran",
        "## Independent re-check",
        "## Failure reasons",
    ]


def test_the_header_reads_grouped_and_flat_control_options_alike(tmp_path):
    import dataclasses
    import json

    from dvi.evaluation.report import header_section

    ev, _ = make_tiny_evaluation(tmp_path)
    x = read_report_inputs(ev, tmp_path, ReportConfig(gif=False))
    line = "Control loop: dt = 0.00417 s, lambda_obs = 0.05 m, lambda_obj = 0.03 m; planning time is real wall time (workers: 2)."
    grouped = {"dt": 1 / 240, "replan": {"lambda_obs": 0.05, "lambda_obj": 0.03}, "safety": {"evasion": True}}
    flat = {"dt": 1 / 240, "lambda_obs": 0.05, "lambda_obj": 0.03, "evasion": True}
    for control in (grouped, flat):
        attrs = {**x.attrs, "config": json.dumps({"control": control, "workers": 2})}
        lines = header_section(dataclasses.replace(x, attrs=attrs))
        assert lines[0] == "# dvi evaluation report" and lines[-2:] == [line, ""]
