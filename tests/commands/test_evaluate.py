"""`dvi evaluate` on bad input: one clear line, non-zero exit, nothing written; and a tiny real run."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from dvi.cli import app
from dvi.data.schema import read_evaluation, write_scenarios

runner = CliRunner()


@pytest.fixture(scope="module")
def scen(tmp_path_factory, static_task):

    d = tmp_path_factory.mktemp("cli")
    write_scenarios(d / "sc.h5", static_task())
    return d


def _run(*args):
    return runner.invoke(app, ["evaluate", *map(str, args)])


def test_unknown_method(scen):
    out = scen / "e1.h5"
    r = _run("--scenarios", scen / "sc.h5", "--methods", "dvae,warp", "--out", out)
    assert r.exit_code == 2 and "unknown method 'warp'" in r.output and "rrtconnect" in r.output
    assert len(r.output.strip().splitlines()) == 1 and not out.exists()


def test_other_schema(scen):
    with h5py.File(scen / "not.h5", "w") as f:
        f.attrs["schema"] = "dvi.samples/1"
    out = scen / "e2.h5"
    r = _run("--scenarios", scen / "not.h5", "--methods", "direct", "--out", out)
    assert r.exit_code == 2 and "dvi.samples/1" in r.output and not out.exists()


def test_graph_whose_model_is_missing(scen):
    g = scen / "g.h5"
    with h5py.File(g, "w") as f:
        f.attrs["schema"] = "dvi.graph/1"
        f.attrs["model"] = str(scen / "gone.h5")
        for name in ("indptr", "indices", "weights"):  # the layout every graph reader checks
            f[name] = [0]
    out = scen / "e3.h5"
    r = _run("--scenarios", scen / "sc.h5", "--graph", g, "--methods", "dvae", "--out", out)
    assert r.exit_code == 2 and "model of graph" in r.output and "gone.h5" in r.output and not out.exists()


def test_tiny_run(scen):
    out = scen / "e4.h5"
    r = _run("--scenarios", scen / "sc.h5", "--methods", "direct", "--out", out, "--report", scen / "rep", "--no-gif")
    assert r.exit_code == 0, r.output
    _, res = read_evaluation(out)
    assert bool(res["direct"].success[0]) and np.isfinite(res["direct"].catch_time[0])
    assert (scen / "rep" / "report.md").is_file()
    r = _run("--scenarios", scen / "sc.h5", "--methods", "direct", "--out", out)
    assert r.exit_code == 2 and "exists" in r.output


@pytest.mark.parametrize(
    "setup, text",
    [
        (lambda d: (d / "rep.txt").write_text("x"), "error: --report {d}/rep.txt exists and is not a folder"),
        (
            lambda d: (d / "rep.txt").mkdir() or (d / "rep.txt" / "report.md").write_text("old"),
            "error: --report {d}/rep.txt exists; pass --force to overwrite it",
        ),
    ],
)
def test_the_report_folder_is_checked_before_any_episode(scen, tmp_path, setup, text):
    setup(tmp_path)
    out = tmp_path / "e.h5"
    r = _run("--scenarios", scen / "sc.h5", "--methods", "direct", "--out", out, "--report", tmp_path / "rep.txt")
    assert r.exit_code == 2 and r.output.strip() == text.format(d=tmp_path)
    assert not out.exists()


def test_force_replaces_a_report_folder_only(scen, tmp_path):
    out = tmp_path / "e.h5"
    r = _run("--scenarios", scen / "sc.h5", "--methods", "direct", "--out", out, "--report", tmp_path, "--force")
    assert r.exit_code == 2 and not out.exists()
    assert r.output.strip() == f"error: --report {tmp_path} would hold --out ({out}); give the report its own folder"
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "notes.txt").write_text("mine")
    r = _run("--scenarios", scen / "sc.h5", "--methods", "direct", "--out", out, "--report", rep, "--force")
    assert r.exit_code == 2 and not out.exists() and (rep / "notes.txt").read_text() == "mine"
    assert (
        r.output.strip()
        == f"error: --report {rep} holds files that are not a report (notes.txt); give the report its own folder"
    )


def test_a_report_that_fails_takes_the_evaluation_with_it(scen, tmp_path, monkeypatch):
    import dvi.evaluation.report as report

    out = tmp_path / "e.h5"
    out.write_bytes(b"the previous evaluation")
    monkeypatch.setattr(report, "build_report", lambda *a, **k: (_ for _ in ()).throw(PermissionError("read-only")))
    r = _run(
        "--scenarios",
        scen / "sc.h5",
        "--methods",
        "direct",
        "--out",
        out,
        "--report",
        tmp_path / "rep",
        "--force",
        "--no-gif",
    )
    assert r.exit_code == 2
    assert r.output.strip().splitlines()[-1] == (
        f"error: the report could not be built (PermissionError: read-only); neither {out} nor {tmp_path / 'rep'} "
        f"was written; 1 finished episode kept in {out}.partial; the same command with --resume runs the rest"
    )
    # the finished episodes are kept for --resume (never as an output)
    assert out.read_bytes() == b"the previous evaluation"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.h5", "e.h5.partial"]


def test_invalid_graphs_are_refused_before_any_episode(scen, tmp_path):
    """A graph whose CSR indices point outside its nodes is one line, not 'crashed' episodes and exit 0."""
    from dvi.data.schema import Embedding, Samples, write_graph
    from dvi.graph.build import GraphConfig, build_graph
    from tests.data.helpers import valid_samples

    s = Samples(valid_samples(60), 0.05, 0)
    g = build_graph(Embedding(s.data[:, :2].copy(), s.collision.copy()), s, GraphConfig(k=4, space="ambient"))
    write_graph(tmp_path / "g.h5", g)
    with h5py.File(tmp_path / "g.h5", "r+") as f:
        f.attrs["space"] = "ambient"
        idx = f["indices"][()]
        idx[0] = 10_000_000
        f["indices"][...] = idx
    out = tmp_path / "e.h5"
    r = _run(
        "--scenarios",
        scen / "sc.h5",
        "--methods",
        "ambient",
        "--extra-graph",
        f"ambient={tmp_path / 'g.h5'}",
        "--out",
        out,
    )
    assert r.exit_code == 2, r.output
    assert r.output.strip() == (
        f"error: {tmp_path / 'g.h5'}: dataset 'indices' row 0 is 10000000; node indices must be in [0, 60)"
    )
    assert not out.exists()


def test_set_reaches_a_control_option_and_is_recorded(scen):
    bad = scen / "e5.h5"
    r = _run("--scenarios", scen / "sc.h5", "--methods", "direct", "--out", bad, "--set", "replan.retry=0.2")
    assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1 and not bad.exists()
    assert "unknown control option 'replan.retry'; valid: dt, replan.lambda_obs," in " ".join(r.output.split())
    out = scen / "e6.h5"
    r = _run("--scenarios", scen / "sc.h5", "--methods", "direct", "--out", out, "--set", "replan.retry_s=0.2")
    assert r.exit_code == 0, r.output
    with h5py.File(out) as f:
        attrs = f["methods/direct"].attrs
        assert float(attrs["control_retry_s"]) == 0.2 and float(attrs["control_lambda_obs"]) == 0.05
