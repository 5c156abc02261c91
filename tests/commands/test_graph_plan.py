"""`dvi build-graph` and `dvi plan`: files, exit codes and one-line refusals of bad input."""

import shutil

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from dvi.cli import app
from dvi.data.schema import read_graph, read_plan, write_embedding, write_samples, write_scenarios
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_READY

runner = CliRunner()


def text(res) -> str:
    """The output with rich's line wrapping undone."""
    return " ".join(res.output.split())


READY = ",".join(f"{v:.6f}" for v in Q_READY)


@pytest.fixture(scope="module")
def graph_file(tmp_path_factory, embedding_q, collected_samples):
    d = tmp_path_factory.mktemp("gp")
    s = collected_samples(4000)
    write_samples(d / "samples.h5", s)
    write_embedding(d / "emb.h5", embedding_q(s, path=str(d / "samples.h5")))
    res = runner.invoke(app, ["build-graph", "--embedding", str(d / "emb.h5"), "--k", "12", "--out", str(d / "g.h5")])
    assert res.exit_code == 0, res.output
    assert "4000 nodes" in text(res)
    return d / "g.h5"


def test_graph_records_its_inputs(graph_file):
    g = read_graph(graph_file)
    assert g.embedding.endswith("emb.h5") and g.samples.endswith("samples.h5") and g.n_nodes == 4000


def test_single_query_writes_a_plan(graph_file, tmp_path):
    target = catch_point((Q_READY + np.array([0.8, 0.3, 0, 0.3, 0, 0, 0]))[None])[0]
    out = tmp_path / "p.h5"
    res = runner.invoke(
        app,
        [
            "plan",
            "--graph",
            str(graph_file),
            "--start-q",
            READY,
            "--target",
            ",".join(map(str, target)),
            "--obstacle",
            "0.3,-0.5,0.6,0.05",
            "--out",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    p = read_plan(out)
    assert p.success and p.q.shape[1] == 7 and len(p.t) == len(p.q) and p.plan_ms > 0
    assert np.linalg.norm(catch_point(p.q[-1:])[0] - target) <= 0.01


def test_no_path_exits_3_with_the_reason(graph_file, tmp_path):
    target = catch_point((Q_READY + np.array([1.2, 0.4, 0, 0.4, 0, 0, 0]))[None])[0]
    out = tmp_path / "p.h5"
    res = runner.invoke(
        app,
        [
            "plan",
            "--graph",
            str(graph_file),
            "--start-q",
            READY,
            "--target",
            ",".join(map(str, target)),
            "--obstacle",
            ",".join(map(str, [*target, 0.12])),
            "--out",
            str(out),
        ],
    )
    assert res.exit_code == 3 and "no plan:" in text(res) and not out.exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["--start-q", "0,0,0,0,0,0,0", "--target", "0.5,0,0.4"],
            "--start-q joint 4 = 0.0000 rad is outside its limits",
        ),
        (["--start-q", READY, "--target", "0.5,zero,0.4"], "--target must be 3 comma-separated numbers"),
        (
            ["--start-q", READY, "--target", "0.5,0,0.4", "--obstacle", "0.3,0,0.5"],
            "--obstacle must be 4 comma-separated",
        ),
        (
            ["--start-q", READY, "--target", "0.5,0,0.4", "--obstacle", "0.3,0,0.5,-1"],
            "--obstacle radius must be > 0 m",
        ),
        (["--start-q", READY, "--target", "0.5,0,0.4", "--obstacle", "0.3,0,0.48,0.1"], "an obstacle covers the start"),
        (["--target", "0.5,0,0.4"], "give --start-q and --target (single query) or --scenarios (batch)"),
    ],
)
def test_bad_input_is_refused_with_one_line(graph_file, tmp_path, args, message):
    out = tmp_path / "p.h5"
    res = runner.invoke(app, ["plan", "--graph", str(graph_file), *args, "--out", str(out)])
    assert res.exit_code == 2 and message in text(res), res.output
    assert len(res.output.strip().splitlines()) <= 3 and not out.exists()


def test_an_unreachable_target_exits_3_with_a_rounded_radius(graph_file, tmp_path):
    out = tmp_path / "p.h5"
    res = runner.invoke(
        app, ["plan", "--graph", str(graph_file), "--start-q", READY, "--target", "3,0,0.4", "--out", str(out)]
    )
    assert res.exit_code == 3 and "--target 3,0,0.4 is out of reach" in text(res), res.output
    assert "within 0.15 m of it" in text(res) and not out.exists()


def test_wrong_schema_graph_is_refused(graph_file, tmp_path):
    emb = graph_file.parent / "emb.h5"
    out = tmp_path / "p.h5"
    res = runner.invoke(
        app, ["plan", "--graph", str(emb), "--start-q", READY, "--target", "0.5,0,0.4", "--out", str(out)]
    )
    assert res.exit_code == 2 and "has schema 'dvi.embedding/1'; expected dvi.graph/1" in text(res)
    assert not out.exists()
    res = runner.invoke(app, ["build-graph", "--embedding", str(graph_file), "--out", str(out)])
    assert res.exit_code == 2 and "expected dvi.embedding/1" in text(res) and not out.exists()


def test_batch_plans_static_tasks_only(graph_file, tmp_path, static_scenarios):
    sc = static_scenarios(4, seed=8)
    kind = sc.kind.copy()
    kind[2] = 1  # a flying task: not planned
    target, p0, v0 = sc.target.copy(), sc.ball_p0.copy(), sc.ball_v0.copy()
    target[2] = np.nan
    p0[2], v0[2] = [3.0, 0.0, 1.2], [-4.0, 0.0, 2.0]
    sc = sc.__class__(**{**sc.__dict__, "kind": kind, "target": target, "ball_p0": p0, "ball_v0": v0})
    write_scenarios(tmp_path / "sc.h5", sc)
    out = tmp_path / "p.h5"
    res = runner.invoke(
        app, ["plan", "--graph", str(graph_file), "--scenarios", str(tmp_path / "sc.h5"), "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    assert "static tasks solved" in text(res) and "1 flying task(s) not planned" in text(res)
    with h5py.File(out) as f:
        assert f["success"].shape == (4,) and not f["success"][2] and np.isnan(f["plan_ms"][2])
        assert sorted(f["plans"]) == ["0", "1", "3"]
    plans = read_plan(out)
    for i, p in plans.items():
        if p.success:
            assert np.linalg.norm(catch_point(p.q[-1:])[0] - sc.target[i]) <= sc.catch_radius


def test_build_graph_refuses_an_embedding_of_other_samples_and_nan_samples(graph_file, tmp_path):
    d = graph_file.parent
    other = tmp_path / "other.h5"
    shutil.copy(d / "samples.h5", other)
    with h5py.File(other, "r+") as f:
        data = f["samples"][()]
        data[:5, 17] = 1 - data[:5, 17]
        f["samples"][...] = data
    out = tmp_path / "g.h5"
    res = runner.invoke(
        app, ["build-graph", "--embedding", str(d / "emb.h5"), "--samples", str(other), "--out", str(out)]
    )
    assert res.exit_code == 2 and not out.exists()
    assert text(res) == (
        "error: the embedding's collision flags differ from its samples file's in 5 rows: it was "
        "made from other samples"
    )
    with h5py.File(other, "r+") as f:
        data[7, 12] = np.nan
        f["samples"][...] = data
    res = runner.invoke(
        app, ["build-graph", "--embedding", str(d / "emb.h5"), "--samples", str(other), "--out", str(out)]
    )
    assert res.exit_code == 2 and not out.exists()
    assert text(res) == f"error: {other}: 1 sample rows contain NaN or inf (first: row 7); re-collect the samples"


def test_build_graph_refuses_its_input_as_output(graph_file, tmp_path):
    d = graph_file.parent
    link = tmp_path / "link.h5"
    link.symlink_to(d / "emb.h5")
    before = (d / "emb.h5").read_bytes()
    res = runner.invoke(app, ["build-graph", "--embedding", str(d / "emb.h5"), "--out", str(link), "--force"])
    assert res.exit_code == 2
    assert text(res) == f"error: {link} is the input embedding ({d / 'emb.h5'}); write the output to another path"
    assert (d / "emb.h5").read_bytes() == before and link.is_symlink()
