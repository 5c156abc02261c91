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
def scen(tmp_path_factory):
    from tests.control.helpers import static_task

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
