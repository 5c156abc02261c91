"""`dvi report`: the report of an evaluation that has run; bad input is one line, and no half-built folder."""

from __future__ import annotations

import shutil

import pytest
from typer.testing import CliRunner

from dvi.cli import app
from dvi.data.schema import write_scenarios

runner = CliRunner()


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory, static_task):
    """A folder with sc.h5 (one static task) and e.h5 (its evaluation by `direct`)."""

    d = tmp_path_factory.mktemp("report")
    write_scenarios(d / "sc.h5", static_task())
    r = runner.invoke(
        app, ["evaluate", "--scenarios", str(d / "sc.h5"), "--methods", "direct", "--out", str(d / "e.h5")]
    )
    assert r.exit_code == 0, r.output
    return d


def _report(*args):
    return runner.invoke(app, ["report", *map(str, args)])


def test_the_report_of_an_evaluation_is_built_and_replaced_only_with_force(evaluated, tmp_path):
    rep = tmp_path / "rep"
    r = _report("--evaluation", evaluated / "e.h5", "--out", rep, "--no-gif")
    assert r.exit_code == 0, r.output
    assert r.output.strip() == f"wrote {rep / 'report.md'}"
    text = (rep / "report.md").read_text()
    assert text.startswith("# dvi evaluation report") and "`direct`" in text
    assert (rep / "episodes.csv").is_file() and (rep / "calls.csv").is_file()
    r = _report("--evaluation", evaluated / "e.h5", "--out", rep, "--no-gif")
    assert r.exit_code == 2 and r.output.strip() == f"error: --out {rep} exists; pass --force to overwrite it"
    (rep / "report.md").write_text("old")
    r = _report("--evaluation", evaluated / "e.h5", "--out", rep, "--no-gif", "--force")
    assert r.exit_code == 0 and (rep / "report.md").read_text().startswith("# dvi evaluation report")


def test_a_missing_or_foreign_evaluation_is_one_line(evaluated, tmp_path):
    r = _report("--evaluation", tmp_path / "none.h5", "--out", tmp_path / "rep")
    assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1 and "none.h5" in r.output
    r = _report("--evaluation", evaluated / "sc.h5", "--out", tmp_path / "rep")
    assert r.exit_code == 2
    assert r.output.strip() == f"error: {evaluated / 'sc.h5'} has schema 'dvi.scenarios/2'; expected dvi.evaluation/1"
    assert not (tmp_path / "rep").exists()


def test_a_folder_that_would_hold_an_input_or_other_files_is_refused(evaluated, tmp_path):
    r = _report("--evaluation", evaluated / "e.h5", "--out", evaluated, "--force")
    assert r.exit_code == 2
    assert r.output.strip() == (
        f"error: --out {evaluated} would hold --evaluation ({evaluated / 'e.h5'}); give the report its own folder"
    )
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    r = _report("--evaluation", evaluated / "e.h5", "--out", mine, "--force")
    assert r.exit_code == 2 and (mine / "notes.txt").read_text() == "mine"
    assert (
        r.output.strip()
        == f"error: --out {mine} holds files that are not a report (notes.txt); give the report its own folder"
    )
    r = _report("--evaluation", evaluated / "e.h5", "--out", tmp_path / "rep", "--ceiling", tmp_path / "c.json")
    assert r.exit_code == 2 and r.output.strip() == f"error: --ceiling file not found: {tmp_path / 'c.json'}"


def test_moved_scenarios_are_named_and_can_be_given(evaluated, tmp_path):
    d = tmp_path / "moved"
    d.mkdir()
    shutil.copy(evaluated / "e.h5", d / "e.h5")
    shutil.copy(evaluated / "sc.h5", tmp_path / "elsewhere.h5")
    (evaluated / "sc.h5").rename(tmp_path / "kept.h5")  # the path e.h5 names is empty now
    try:
        r = _report("--evaluation", d / "e.h5", "--out", tmp_path / "rep", "--no-gif")
        assert r.exit_code == 2 and not (tmp_path / "rep").exists()
        assert r.output.strip() == (
            f"error: the scenarios file {evaluated / 'sc.h5'} that {d / 'e.h5'} names is "
            "missing; pass it with --scenarios"
        )
        r = _report(
            "--evaluation", d / "e.h5", "--out", tmp_path / "rep", "--no-gif", "--scenarios", tmp_path / "elsewhere.h5"
        )
        assert r.exit_code == 0, r.output
        assert (tmp_path / "rep" / "report.md").is_file()
    finally:
        (tmp_path / "kept.h5").rename(evaluated / "sc.h5")


def test_a_report_that_fails_leaves_no_folder(evaluated, tmp_path, monkeypatch):
    import dvi.evaluation.report as report

    monkeypatch.setattr(report, "build_report", lambda *a, **k: (_ for _ in ()).throw(ValueError("no figure")))
    r = _report("--evaluation", evaluated / "e.h5", "--out", tmp_path / "rep")
    assert r.exit_code == 2
    assert r.output.strip() == "error: the report could not be built (ValueError: no figure)"
    assert list(tmp_path.iterdir()) == []
