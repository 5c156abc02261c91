"""Fuzz: seeded mutations of small valid artifacts, fed to every command that reads them.

For each artifact kind (samples, model, embedding, graph, scenarios as `dvi.scenarios/2` and
as `/1`) a small valid file is made once; each case copies it, applies one mutation
(truncation, byte flips inside a dataset's stored chunk, a wrong dtype or shape,
out-of-range values, NaN, a missing dataset or attribute, a dataset that declares far more
rows than it stores; for scenarios also bad shape codes, sizes, orientations, joint goals
and task names) and runs every command that reads that kind. Each must exit 2 with one
line and no traceback, write nothing (not even a folder) and leave its input unchanged.
"""

from __future__ import annotations

import hashlib
import shutil
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from dvi.cli import app
from dvi.data import schema as S
from dvi.data.schema import (
    Embedding,
    Samples,
    read_embedding,
    read_graph,
    read_samples,
    read_scenarios,
    write_embedding,
    write_graph,
    write_samples,
    write_scenarios,
)
from dvi.graph.build import GraphConfig, build_graph
from dvi.model.io import load_model, save_model
from dvi.model.train import TrainConfig, train
from dvi.tasks.scenarios import ScenarioConfig, generate
from tests.data.helpers import small_scenarios, valid_samples, write_scenarios_v1

runner = CliRunner(env={"DVI_NO_PROGRESS": "1", "COLUMNS": "400"})
READY = "0,-0.785398,0,-2.356194,0,1.570796,0.785398"

SAMPLES_ATTRS = ("columns", "obstacle_radius", "seed")
SCENARIO_DATASETS = (
    "kind",
    "start_q",
    "target",
    "goal_q",
    "ball_p0",
    "ball_v0",
    "obstacle_shape",
    "obstacle_size",
    "obstacle_quat",
    "obstacle_p0",
    "obstacle_v",
    "time_limit",
    "seed",
)
SCENARIO_ATTRS = (
    "gravity",
    "ball_radius",
    "ball_drag",
    "catch_radius",
    "goal_tolerance",
    "camera_pose",
    "camera_intrinsics",
    "camera_resolution",
    "camera_rate",
    "camera_latency",
    "pixel_noise",
    "depth_noise",
)
#: a `dvi.scenarios/1` file (spheres by radius, no joint goals), still read
SCENARIO_DATASETS_V1 = (
    "kind",
    "start_q",
    "target",
    "ball_p0",
    "ball_v0",
    "obstacle_p0",
    "obstacle_v",
    "obstacle_radius",
    "time_limit",
    "seed",
)
SCENARIO_ATTRS_V1 = tuple(a for a in SCENARIO_ATTRS if a != "goal_tolerance")
GRAPH_DATASETS = ("indptr", "indices", "weights", "joint_length", "nodes/x", "nodes/q", "nodes/ee", "nodes/collision")
MODEL_DATASETS = (
    "weights/psi.weight",
    "weights/trunk.0.0.weight",
    "weights/decoder.0.bias",
    "standardise/mean",
    "standardise/std",
)

#: what each kind's datasets may be mutated into, and its required attributes
LAYOUT = {
    "samples": (("samples",), SAMPLES_ATTRS),
    "model": (MODEL_DATASETS, ("model_config",)),
    "embedding": (("z", "collision"), ("latent_dim",)),
    "graph": (GRAPH_DATASETS, ()),
    "scenarios": (SCENARIO_DATASETS, SCENARIO_ATTRS),
    "scenarios1": (SCENARIO_DATASETS_V1, SCENARIO_ATTRS_V1),
}

# --------------------------------------------------------------------------- the valid files


@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> dict[str, Path]:
    torch.set_num_threads(1)
    d = tmp_path_factory.mktemp("valid")
    s = Samples(valid_samples(200, seed=4), 0.05, 4)
    write_samples(d / "samples.h5", s)
    model = train(s, TrainConfig(latent_dim=2, epochs=1, batch_size=64, hidden=(32, 32), k=5, seed=1))
    save_model(d / "model.h5", model, inputs={"samples": d / "samples.h5"})
    z = s.data[:, :2].astype(np.float32)
    emb = Embedding(z, s.collision, model=str(d / "model.h5"), samples=str(d / "samples.h5"))
    write_embedding(d / "embedding.h5", emb, inputs={"model": d / "model.h5", "samples": d / "samples.h5"})
    graph = build_graph(
        emb, s, GraphConfig(k=6), embedding_path=str(d / "embedding.h5"), samples_path=str(d / "samples.h5")
    )
    write_graph(d / "graph.h5", graph, inputs={"embedding": d / "embedding.h5", "samples": d / "samples.h5"})
    sc = generate(ScenarioConfig(kind="mixed", count=2, seed=3))
    write_scenarios(d / "scenarios.h5", replace(sc, task_name=np.array(["set/0001", "set/0002"])))
    write_scenarios_v1(d / "scenarios1.h5", sc)
    return {k: d / f"{k}.h5" for k in LAYOUT}


def commands(kind: str, x: Path, v: dict[str, Path], out: Path) -> list[list[str]]:
    """Every command that reads an artifact of `kind`, given as file `x`."""
    o = str(out)
    return {
        "samples": [
            ["train", "--samples", x, "--epochs", "1", "--out", o],
            ["embed", "--model", v["model"], "--samples", x, "--out", o],
            ["build-graph", "--embedding", v["embedding"], "--samples", x, "--out", o],
        ],
        "model": [["embed", "--model", x, "--samples", v["samples"], "--out", o]],
        "embedding": [["build-graph", "--embedding", x, "--samples", v["samples"], "--out", o]],
        "graph": [
            ["plan", "--graph", x, "--start-q", READY, "--target", "0.5,0,0.4", "--out", o],
            ["evaluate", "--scenarios", v["scenarios"], "--methods", "dvae", "--graph", x, "--out", o],
        ],
        "scenarios": [
            ["track", "--scenarios", x, "--out", o],
            ["plan", "--graph", v["graph"], "--scenarios", x, "--out", o],
            ["evaluate", "--scenarios", x, "--methods", "direct", "--out", o],
        ],
    }[kind.rstrip("1")]


# --------------------------------------------------------------------------- mutations


def _replace(f: h5py.File, name: str, data) -> None:
    del f[name]
    f.create_dataset(name, data=data)


def _set(f: h5py.File, name: str, fn) -> None:
    """Change values in place (same dtype and layout; checksums are rewritten by HDF5)."""
    arr = f[name][()]
    fn(arr)
    f[name][...] = arr


def _flip(path: Path, name: str, rng: np.random.Generator) -> None:
    with h5py.File(path, "r") as f:
        ds = f[name]
        info = ds.id.get_chunk_info(0)
        start, size = info.byte_offset, info.size
    raw = bytearray(path.read_bytes())
    for k in rng.choice(size, min(size, 8), replace=False):
        raw[start + int(k)] ^= 0xFF
    path.write_bytes(bytes(raw))


def _dtype(f: h5py.File, name: str, rng) -> None:
    """Strings where numbers belong; integers where only floats do; floats for CSR indices and task kinds."""
    arr = f[name][()]
    if arr.dtype.kind in "iu":
        _replace(f, name, arr.astype(float) if rng.random() < 0.5 else np.full(arr.shape, b"x", dtype="S4"))
    elif name.endswith("collision") or rng.random() < 0.5:  # flags may be stored as integers
        _replace(f, name, np.full(arr.shape, b"x", dtype="S4"))
    else:
        _replace(f, name, np.nan_to_num(arr).astype(np.int64))


def _shape(f: h5py.File, name: str, rng) -> None:
    arr = f[name][()]
    if arr.ndim == 1:
        _replace(f, name, arr[:, None])
    else:
        _replace(f, name, arr[..., :-1])


def _huge(f: h5py.File, name: str, rng) -> None:
    """The dataset now declares many more rows than the (tiny) file stores."""
    shape = f[name].shape
    rows = int(rng.choice([2_000_000, 100_000_000]))
    dtype = f[name].dtype
    del f[name]
    f.create_dataset(name, shape=(rows, *shape[1:]), dtype=dtype, chunks=(1024, *shape[1:]), compression="gzip")


def _nan_row(name, value=np.nan, row=0, col=None):
    def fn(arr):
        idx = (row,) if col is None else (row, col)
        arr[idx] = value

    return name, fn


def _static_row(f):
    return int(np.flatnonzero(f["kind"][()] == 0)[0])


def _flying_row(f):
    return int(np.flatnonzero(f["kind"][()] == 1)[0])


def _used_slot(f) -> tuple[int, int]:
    """(task, slot) of the first obstacle slot in use."""
    if "obstacle_radius" in f:
        return tuple(int(v) for v in np.argwhere(np.isfinite(f["obstacle_radius"][()]))[0])
    return tuple(int(v) for v in np.argwhere(f["obstacle_shape"][()] >= 0)[0])


def _solid(f, shape: int, size, quat) -> None:
    """The first used slot becomes `shape` with `size` and `quat` (in place: same dtypes and layout)."""
    slot = _used_slot(f)
    _set(f, "obstacle_shape", lambda x: x.__setitem__(slot, shape))
    _set(f, "obstacle_size", lambda x: x.__setitem__(slot, size))
    _set(f, "obstacle_quat", lambda x: x.__setitem__(slot, quat))


def _joint_goal(f, q1: float) -> None:
    """Task 0 becomes a joint goal whose q1 is `q1` (the rest inside the limits)."""
    _set(f, "kind", lambda x: x.__setitem__(0, 2))
    _set(f, "goal_q", lambda x: x.__setitem__(0, [q1, 0, 0, -1.5, 0, 1.5, 0]))


#: (description, function(f, rng)) of out-of-range / NaN values that must be refused, per kind
def _values(kind: str):
    a = lambda name, val: (f"attr {name}={val!r}", lambda f, rng: f.attrs.__setitem__(name, val))  # noqa: E731

    def put(name, fn):
        return (f"values of {name}", lambda f, rng: _set(f, name, fn))

    if kind == "samples":
        return [
            put("samples", lambda x: x.__setitem__((3, 0), 25.0)),
            put("samples", lambda x: x.__setitem__((5, 3), 0.5)),
            put("samples", lambda x: x.__setitem__((2, 17), 7.0)),
            put("samples", lambda x: x.__setitem__((7, 12), np.nan)),
            put("samples", lambda x: x.__setitem__((1, 15), np.inf)),
            a("obstacle_radius", -1.0),
            a("seed", -3),
            a("columns", "q1"),
            a("obstacle_radius", "big"),
        ]
    if kind == "model":
        return [
            put("standardise/std", lambda x: x.__setitem__(4, 0.0)),
            put("weights/psi.weight", lambda x: x.__setitem__((0, 0), 1e30)),
            put("standardise/mean", lambda x: x.__setitem__(0, np.nan)),
            put("weights/psi.bias", lambda x: x.__setitem__(0, np.inf)),
            a("model_config", "{not json"),
            a("latent_dim", "two"),
            a("latent_dim", 5),
        ]
    if kind == "embedding":
        return [
            put("collision", lambda x: x.__setitem__(3, 7.0)),
            put("z", lambda x: x.__setitem__((4, 1), np.nan)),
            ("collision with 10 rows", lambda f, rng: _replace(f, "collision", f["collision"][:10])),
            a("latent_dim", 3),
            a("latent_dim", 0),
            a("latent_dim", "two"),
            a("quality_x", "bad"),
        ]
    if kind == "graph":
        n = lambda f: f["nodes/q"].shape[0]  # noqa: E731
        return [
            ("indices = N", lambda f, rng: _set(f, "indices", lambda x: x.__setitem__(3, n(f)))),
            put("indices", lambda x: x.__setitem__(5, -5)),
            put("indices", lambda x: x.__setitem__(0, 2**31 - 1)),
            put("indices", lambda x: x.__setitem__(2, 10_000_000)),
            put("indptr", lambda x: x.__setitem__(4, x[5] + 3)),
            put("indptr", lambda x: x.__setitem__(0, 1)),
            put("weights", lambda x: x.__setitem__(1, np.nan)),
            put("weights", lambda x: x.__setitem__(1, -1.0)),
            put("joint_length", lambda x: x.__setitem__(0, np.inf)),
            put("nodes/q", lambda x: x.__setitem__((3, 0), 25.0)),
            put("nodes/q", lambda x: x.__setitem__((3, 2), np.nan)),
            put("nodes/ee", lambda x: x.__setitem__((0, 1), np.nan)),
            put("nodes/x", lambda x: x.__setitem__((0, 0), np.inf)),
            a("latent_dim", 5),
            a("k", "twelve"),
        ]
    if kind in ("scenarios", "scenarios1"):
        common = [
            put("kind", lambda x: x.__setitem__(0, 7)),
            put("kind", lambda x: x.__setitem__(0, 2)),  # a joint goal without goal_q
            put("time_limit", lambda x: x.__setitem__(0, -1.0)),
            put("time_limit", lambda x: x.__setitem__(1, np.nan)),
            put("time_limit", lambda x: x.__setitem__(0, 1e9)),
            put("start_q", lambda x: x.__setitem__((0, 2), np.nan)),
            put("start_q", lambda x: x.__setitem__((1, 0), 25.0)),
            put("seed", lambda x: x.__setitem__(0, -1)),
            (
                "NaN target of a static task",
                lambda f, rng: _set(f, "target", lambda x: x.__setitem__((_static_row(f), 0), np.nan)),
            ),
            (
                "NaN ball of a flying task",
                lambda f, rng: _set(f, "ball_v0", lambda x: x.__setitem__((_flying_row(f), 2), np.nan)),
            ),
            (
                "NaN centre of a used obstacle",
                lambda f, rng: _set(f, "obstacle_p0", lambda x: x.__setitem__((*_used_slot(f), 0), np.nan)),
            ),
            a("camera_rate", 0.0),
            a("camera_rate", np.nan),
            a("catch_radius", 0.0),
            a("gravity", -9.81),
            a("camera_pose", np.eye(4) * 2),
            a("camera_resolution", np.array([0, 480])),
            a("depth_noise", np.array([-0.1, 0.0])),
            a("camera_intrinsics", np.array([0.0, 615, 320, 240])),
            a("pixel_noise", "loud"),
            a("camera_latency", np.array([0.1, 0.2])),
        ]
        if kind == "scenarios1":
            return [
                *common,
                (
                    "negative obstacle radius",
                    lambda f, rng: _set(f, "obstacle_radius", lambda x: x.__setitem__(_used_slot(f), -0.1)),
                ),
            ]
        return [
            *common,
            ("shape code 5", lambda f, rng: _set(f, "obstacle_shape", lambda x: x.__setitem__(_used_slot(f), 5))),
            ("shape code -2", lambda f, rng: _set(f, "obstacle_shape", lambda x: x.__setitem__(_used_slot(f), -2))),
            ("box of zero size", lambda f, rng: _solid(f, 1, [0.0, 0.1, 0.1], [0, 0, 0, 1])),
            ("cylinder of NaN length", lambda f, rng: _solid(f, 2, [0.1, 0.1, np.nan], [0, 0, 0, 1])),
            ("box with a non-unit quaternion", lambda f, rng: _solid(f, 1, [0.1, 0.1, 0.1], [0, 0, 0, 2])),
            ("box with a NaN quaternion", lambda f, rng: _solid(f, 1, [0.1, 0.1, 0.1], [np.nan, 0, 0, 1])),
            ("sphere of unequal sizes", lambda f, rng: _solid(f, 0, [0.1, 0.2, 0.1], [0, 0, 0, 1])),
            ("negative sphere size", lambda f, rng: _solid(f, 0, [-0.1, -0.1, -0.1], [0, 0, 0, 1])),
            ("joint goal outside the limits", lambda f, rng: _joint_goal(f, 25.0)),
            ("joint goal with NaN", lambda f, rng: _joint_goal(f, np.nan)),
            ("task_name of numbers", lambda f, rng: _replace(f, "task_name", np.arange(2.0))),
            ("task_name of shape (S, 1)", lambda f, rng: _replace(f, "task_name", np.array([[b"a"], [b"b"]]))),
            ("task_name with 3 rows", lambda f, rng: _replace(f, "task_name", np.array([b"a", b"b", b"c"]))),
            ("task_name not UTF-8", lambda f, rng: _replace(f, "task_name", np.array([b"a", b"\xff"]))),
            a("goal_tolerance", 0.0),
            a("goal_tolerance", "tight"),
        ]
    raise KeyError(kind)


def cases() -> list[tuple[str, str, int]]:
    """(kind, mutation id, index) for every case; the mutation is rebuilt from these and the seed."""
    out = []
    for kind, (datasets, attrs) in LAYOUT.items():
        out += [(kind, "truncate", i) for i in range(3)]
        for i, name in enumerate(datasets):
            out += [(kind, f"{m}:{name}", i) for m in ("flip", "dtype", "shape", "missing")]
        out.append((kind, f"huge:{datasets[0]}", 0))
        out += [(kind, f"no-attr:{a}", i) for i, a in enumerate(attrs)]
        out += [(kind, f"value:{i}", i) for i in range(len(_values(kind)))]
    return out


def mutate(path: Path, kind: str, mutation: str, index: int) -> str:
    """Apply one mutation to `path` in place; returns a description."""
    rng = np.random.default_rng([sum(map(ord, kind + mutation)), index])
    op, _, name = mutation.partition(":")
    if op == "truncate":
        raw = path.read_bytes()
        keep = [0, 512, int(len(raw) * rng.uniform(0.2, 0.9))][index]
        path.write_bytes(raw[:keep])
        return f"truncated to {keep} bytes"
    if op == "flip":
        _flip(path, name, rng)
        return f"bytes flipped in {name}"
    with h5py.File(path, "r+") as f:
        if op == "dtype":
            _dtype(f, name, rng)
        elif op == "shape":
            _shape(f, name, rng)
        elif op == "missing":
            del f[name]
        elif op == "huge":
            _huge(f, name, rng)
        elif op == "no-attr":
            del f.attrs[name]
        elif op == "value":
            what, fn = _values(kind)[index]
            fn(f, rng)
            return what
    return mutation


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("kind, mutation, index", cases(), ids=lambda v: str(v))
def test_a_mutated_artifact_is_refused_by_every_reader(valid, tmp_path, kind, mutation, index):
    x = tmp_path / f"bad-{kind}.h5"
    shutil.copy(valid[kind], x)
    what = mutate(x, kind, mutation, index)
    before = _sha(x)
    readers = commands(kind, x, valid, tmp_path / "out" / "o.h5")
    if mutation == "truncate":
        readers.append(["inspect", x])
    for args in readers:
        res = runner.invoke(app, [str(a) for a in args])
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert res.exit_code == 2, f"{args[0]} on {kind} ({what}): exit {res.exit_code}\n{res.output}"
        assert isinstance(res.exception, SystemExit), f"{args[0]} on {kind} ({what}) raised {res.exception!r}"
        assert len(lines) == 1 and "Traceback" not in res.output, f"{args[0]} on {kind} ({what}):\n{res.output}"
        assert not (tmp_path / "out").exists(), f"{args[0]} on {kind} ({what}) left output"
        assert _sha(x) == before, f"{args[0]} changed its input"
    assert sorted(p.name for p in tmp_path.iterdir()) == [x.name]  # no temp files beside the input


def test_the_valid_files_are_accepted(valid, tmp_path):
    """The unmutated files pass every reader (so each case above fails because of its mutation)."""
    read_samples(valid["samples"])
    load_model(valid["model"])
    read_embedding(valid["embedding"])
    read_graph(valid["graph"])
    read_scenarios(valid["scenarios"])
    read_scenarios(valid["scenarios1"])
    res = runner.invoke(
        app,
        [
            "build-graph",
            "--embedding",
            str(valid["embedding"]),
            "--samples",
            str(valid["samples"]),
            "--out",
            str(tmp_path / "g.h5"),
        ],
    )
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize("kind", ["plan", "tracks", "evaluation"])
@pytest.mark.parametrize("keep", [0, 512, 0.5])
def test_inspect_refuses_truncated_artifacts_of_the_other_kinds(tmp_path, kind, keep):
    """Plans, tracks and evaluations are read by `inspect` (and the report): a damaged one is one line."""
    path = tmp_path / f"{kind}.h5"
    if kind == "plan":
        S.write_plan(path, S.PlanRecord(np.zeros((4, 7)), np.arange(4.0), True, 1.5))
    elif kind == "tracks":
        S.write_tracks(
            path, np.array([0.1, 0.3]), {"ekf": {1: S.Track(np.arange(5.0), np.ones((5, 3)), np.ones((5, 2, 3)))}}
        )
    else:
        S.write_scenarios(tmp_path / "sc.h5", small_scenarios())
        r = S.MethodResult(
            success=np.ones(3, bool),
            collided=np.zeros(3, bool),
            catch_time=np.ones(3),
            min_clearance=np.ones(3),
            replans=np.ones(3, int),
            plan_ms=np.ones(3),
            plan_episode=np.arange(3),
            episodes={0: (np.arange(3.0), np.zeros((3, 7)))},
        )
        S.write_evaluation(path, tmp_path / "sc.h5", {"direct": r})
    raw = path.read_bytes()
    path.write_bytes(raw[: int(len(raw) * keep) if isinstance(keep, float) else keep])
    res = runner.invoke(app, ["inspect", str(path)])
    assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1, res.output
    assert "Traceback" not in res.output and str(path) in res.output
