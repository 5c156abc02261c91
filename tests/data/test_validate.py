"""The validation layer of every artifact read: exact one-line refusals of the files the issue found."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest

from dvi.data import schema as S
from dvi.data.validate import check_count, check_seed
from dvi.errors import ArtifactError, InputError
from dvi.graph.build import GraphConfig, build_graph
from dvi.world.limits import Q_MAX
from tests.data.helpers import small_scenarios, solid_scenarios, valid_samples, write_scenarios_v1


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("valid")
    s = S.Samples(valid_samples(120, seed=2), 0.05, 2)
    S.write_samples(d / "s.h5", s)
    emb = S.Embedding(s.data[:, :2].copy(), s.collision.copy())
    S.write_embedding(d / "e.h5", emb)
    S.write_graph(d / "g.h5", build_graph(emb, s, GraphConfig(k=5)))
    S.write_scenarios(d / "sc.h5", small_scenarios())
    S.write_scenarios(d / "solid.h5", solid_scenarios())
    write_scenarios_v1(d / "v1.h5", small_scenarios())
    return d


def _edit(src, dst, fn):
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        fn(f)
    return dst


def _values(name, fn):
    def edit(f):
        arr = f[name][()]
        fn(arr)
        del f[name]
        f[name] = arr

    return edit


def _refused(reader, path, text):
    with pytest.raises(ArtifactError) as exc:
        reader(path)
    assert str(exc.value) == f"{path}: {text}"


@pytest.mark.parametrize(
    "bad, text",
    [
        (2**31 - 1, "dataset 'indices' row 3 is 2147483647; node indices must be in [0, 120)"),
        (1_000_000_000, "dataset 'indices' row 3 is 1000000000; node indices must be in [0, 120)"),
        (10_000_000, "dataset 'indices' row 3 is 10000000; node indices must be in [0, 120)"),
        (-5, "dataset 'indices' row 3 is -5; node indices must be in [0, 120)"),
        (120, "dataset 'indices' row 3 is 120; node indices must be in [0, 120)"),
    ],
)
def test_graph_indices_outside_the_nodes_are_refused(files, tmp_path, bad, text):
    g = _edit(files / "g.h5", tmp_path / "g.h5", _values("indices", lambda a: a.__setitem__(3, bad)))
    _refused(S.read_graph, g, text)


@pytest.mark.parametrize(
    "edit, text",
    [
        (
            _values("indptr", lambda a: a.__setitem__(4, a[5] + 3)),
            "dataset 'indptr' decreases at row 4; CSR rows must be non-decreasing",
        ),
        (
            _values("nodes/q", lambda a: a.__setitem__((3, 2), np.nan)),
            "dataset 'nodes/q' holds NaN or inf in 1 row(s) (first: row 3, column 2)",
        ),
        (
            lambda f: _replace(f, "nodes/q", f["nodes/q"][()][:, :6]),
            "dataset 'nodes/q' has shape (120, 6); axis 1 must be 7",
        ),
        (_values("weights", lambda a: a.__setitem__(0, -1.0)), "dataset 'weights' row 0 is -1; values must be >= 0"),
    ],
)
def test_graph_layout_errors_are_one_line(files, tmp_path, edit, text):
    _refused(S.read_graph, _edit(files / "g.h5", tmp_path / "g.h5", edit), text)


def _replace(f, name, data):
    del f[name]
    f[name] = data


@pytest.mark.parametrize(
    "edit, text",
    [
        (
            _values("kind", lambda a: a.__setitem__(0, 7)),
            "dataset 'kind' row 0 is 7; expected 0 (static), 1 (flying) or 2 (joint goal)",
        ),
        (
            _values("time_limit", lambda a: a.__setitem__(1, -1.0)),
            "dataset 'time_limit' row 1 is -1 s; values must be > 0 and <= 120 s",
        ),
        (
            lambda f: f.attrs.__setitem__("camera_rate", 0.0),
            "attribute 'camera_rate' must be a finite number > 0 and <= 1000, got 0.0",
        ),
        (
            _values("ball_p0", lambda a: a.__setitem__((1, 0), np.nan)),
            "task 1: a flying task needs a finite ball_p0 and ball_v0",
        ),
        (_values("seed", lambda a: a.__setitem__(2, -1)), "dataset 'seed' row 2 is -1; values must be >= 0"),
    ],
)
def test_invalid_tasks_are_refused_when_read(files, tmp_path, edit, text):
    _refused(S.read_scenarios, _edit(files / "sc.h5", tmp_path / "sc.h5", edit), text)


def _both(**values):
    """Set several datasets' entries at once: name -> (index, value)."""

    def edit(f):
        for name, (index, value) in values.items():
            arr = f[name][()]
            arr[index] = value
            del f[name]
            f[name] = arr

    return edit


@pytest.mark.parametrize(
    "edit, text",
    [
        (
            _values("obstacle_shape", lambda a: a.__setitem__((0, 1), 5)),
            "dataset 'obstacle_shape' row 0, column 1 is 5; expected -1 (empty slot), 0 (sphere), 1 (box) or 2 (cylinder)",
        ),
        (
            _values("obstacle_size", lambda a: a.__setitem__((0, 1, 0), 0.0)),
            "dataset 'obstacle_size' row 0, column 1 is [0, 0.2, 0.05] (a box); sizes must be finite and > 0 m",
        ),
        (
            _values("obstacle_size", lambda a: a.__setitem__((1, 1, 2), np.nan)),
            "dataset 'obstacle_size' row 1, column 1 is [0.04, 0.04, nan] (a cylinder); sizes must be finite and > 0 m",
        ),
        (
            _values("obstacle_size", lambda a: a.__setitem__((1, 0, 1), 0.06)),
            "dataset 'obstacle_size' row 1, column 0 is [0.05, 0.06, 0.05] (a sphere); "
            "a sphere's three sizes must be equal (its radius)",
        ),
        (
            _values("obstacle_quat", lambda a: a.__setitem__((0, 1), [0, 0, 1, 1])),
            "dataset 'obstacle_quat' row 0, column 1 is [0, 0, 1, 1]; "
            "orientations must be finite unit quaternions [x, y, z, w] (norm within 0.001 of 1)",
        ),
        (
            _values("obstacle_quat", lambda a: a.__setitem__((0, 0, 3), np.nan)),
            "dataset 'obstacle_quat' row 0, column 0 is [0, 0, 0, nan]; "
            "orientations must be finite unit quaternions [x, y, z, w] (norm within 0.001 of 1)",
        ),
        (
            _values("obstacle_v", lambda a: a.__setitem__((1, 1, 0), np.inf)),
            "task 1: obstacle slot 1 has a non-finite centre or velocity",
        ),
        (_values("goal_q", lambda a: a.__setitem__((2, 3), np.nan)), "task 2: a joint-goal task needs a finite goal_q"),
        (
            _values("goal_q", lambda a: a.__setitem__((2, 0), 3.5)),
            "dataset 'goal_q' row 2: q1 = 3.5 rad is outside its limits [-2.8973, 2.8973]",
        ),
        (
            _both(kind=(0, 2)),
            "task 0: a joint-goal task needs a finite goal_q",
        ),
        (
            lambda f: f.attrs.__setitem__("goal_tolerance", 0.0),
            "attribute 'goal_tolerance' must be a finite number > 0 and <= 1, got 0.0",
        ),
        (
            lambda f: _replace(f, "task_name", np.arange(3.0)),
            "dataset 'task_name' has dtype float64; expected string",
        ),
        (
            lambda f: _replace(f, "task_name", np.array([[b"a"], [b"b"], [b"c"]])),
            "dataset 'task_name' has shape (3, 1); expected (S,)",
        ),
        (
            lambda f: _replace(f, "task_name", np.array([b"a", b"\xff\xfe", b"c"])),
            "dataset 'task_name' is not UTF-8 text; the file is damaged",
        ),
        (
            lambda f: _replace(f, "obstacle_shape", f["obstacle_shape"][()].astype(float)),
            "dataset 'obstacle_shape' has dtype float64; expected integer",
        ),
    ],
)
def test_invalid_shapes_and_joint_goals_are_refused_when_read(files, tmp_path, edit, text):
    _refused(S.read_scenarios, _edit(files / "solid.h5", tmp_path / "sc.h5", edit), text)


def test_a_nearly_unit_quaternion_is_normalised_and_task_names_may_be_fixed_length(files, tmp_path):
    def edit(f):
        _values("obstacle_quat", lambda a: a.__setitem__((0, 1), a[0, 1] * 1.0005))(f)
        _replace(f, "task_name", np.array([b"a", b"", "c\u00e9".encode()]))

    back = S.read_scenarios(_edit(files / "solid.h5", tmp_path / "sc.h5", edit))
    assert np.linalg.norm(back.obstacle_quat[0, 1]) == pytest.approx(1.0, abs=1e-15)
    assert back.task_name.tolist() == ["a", "", "c\u00e9"]


@pytest.mark.parametrize(
    "edit, text",
    [
        (
            _values("obstacle_radius", lambda a: a.__setitem__((1, 0), -0.1)),
            "task 1: obstacle slot 0 has a non-finite centre or velocity, or a radius <= 0 "
            "(NaN radius marks an empty slot)",
        ),
    ],
)
def test_invalid_v1_files_are_refused_as_before(files, tmp_path, edit, text):
    _refused(S.read_scenarios, _edit(files / "v1.h5", tmp_path / "sc.h5", edit), text)


@pytest.mark.parametrize(
    "src, drop, text",
    [
        ("solid.h5", "goal_tolerance", "(dvi.scenarios/2) lacks the attribute 'goal_tolerance'"),
        ("solid.h5", "obstacle_quat", "(dvi.scenarios/2) lacks the dataset 'obstacle_quat'"),
        ("v1.h5", "obstacle_radius", "(dvi.scenarios/1) lacks the dataset 'obstacle_radius'"),
    ],
)
def test_each_version_needs_its_own_layout(files, tmp_path, src, drop, text):
    """A /2 file needs goal_tolerance and the shape datasets; a /1 file its radii (and not goal_tolerance)."""
    path = _edit(
        files / src, tmp_path / "sc.h5", lambda f: f.attrs.__delitem__(drop) if drop in f.attrs else f.pop(drop)
    )
    with pytest.raises(ArtifactError) as exc:
        S.read_scenarios(path)
    assert str(exc.value) == f"{path} {text}"


@pytest.mark.parametrize(
    "row, col, value, text",
    [
        (4, 0, 25.0, "dataset 'samples' row 4: q1 = 25 rad is outside its limits [-2.8973, 2.8973]"),
        (2, 17, 7.0, "dataset 'samples' row 2 is 7; collision flags must be 0 or 1"),
        (9, 3, np.nan, "1 sample rows contain NaN or inf (first: row 9); re-collect the samples"),
    ],
)
def test_samples_outside_the_limits_or_with_bad_flags_are_refused(files, tmp_path, row, col, value, text):
    s = _edit(files / "s.h5", tmp_path / "s.h5", _values("samples", lambda a: a.__setitem__((row, col), value)))
    _refused(S.read_samples, s, text)


def test_a_joint_a_hair_outside_its_limit_is_float_rounding_not_an_error(files, tmp_path):
    s = _edit(files / "s.h5", tmp_path / "s.h5", _values("samples", lambda a: a.__setitem__((0, 0), Q_MAX[0] + 1e-4)))
    assert S.read_samples(s).q[0, 0] > Q_MAX[0]


def test_an_embedding_whose_rows_disagree_is_refused(files, tmp_path):
    e = _edit(files / "e.h5", tmp_path / "e.h5", lambda f: _replace(f, "collision", f["collision"][:10]))
    _refused(S.read_embedding, e, "dataset 'collision' has 10 rows along axis 0; 'z' has 120")


def test_declared_sizes_are_checked_before_reading(files, tmp_path):
    def forge(rows):
        def fn(f):
            del f["samples"]
            f.create_dataset("samples", shape=(rows, 18), dtype="f4", chunks=(1000, 18), compression="gzip")

        return fn

    s = _edit(files / "s.h5", tmp_path / "s.h5", forge(100_000_000))
    assert s.stat().st_size < 100_000
    _refused(
        S.read_samples,
        s,
        "dataset 'samples' declares 100,000,000 rows; at most 10,000,000 are read "
        "(the documented limit of rows a dvi file may hold)",
    )
    s = _edit(files / "s.h5", tmp_path / "s2.h5", forge(1_000_000))
    _refused(
        S.read_samples,
        s,
        "dataset 'samples' declares shape (1000000, 18) (72,000,000 bytes) but stores only "
        "0 bytes; the file is truncated or forged",
    )


def test_a_damaged_gzip_chunk_is_one_line(files, tmp_path):
    s = tmp_path / "s.h5"
    shutil.copy(files / "s.h5", s)
    with h5py.File(s) as f:
        assert f["samples"].compression == "gzip" and f["samples"].fletcher32
        info = f["samples"].id.get_chunk_info(0)
    raw = bytearray(s.read_bytes())
    raw[info.byte_offset + 40 : info.byte_offset + 70] = bytes(30)
    s.write_bytes(bytes(raw))
    _refused(
        S.read_samples,
        s,
        "dataset 'samples' cannot be read (Can't synchronously read data (filter returned "
        "failure during read)); the file is damaged",
    )


def test_files_written_before_checksums_still_read(files, tmp_path):
    """Older files have no Fletcher-32 filter; they read as before."""
    old = tmp_path / "old.h5"
    shutil.copy(files / "s.h5", old)
    with h5py.File(old, "r+") as f:
        data = f["samples"][()]
        del f["samples"]
        f.create_dataset("samples", data=data)
        assert not f["samples"].fletcher32
    np.testing.assert_array_equal(S.read_samples(old).data, data)


def test_every_numeric_dataset_is_checksummed(files):
    with h5py.File(files / "g.h5") as f:
        flags = []
        f.visititems(lambda n, o: flags.append((n, o.fletcher32)) if isinstance(o, h5py.Dataset) else None)
    assert flags and all(ok for _, ok in flags), flags


def test_seeds_and_counts():
    assert check_seed(0) == 0 and check_seed(2**32 - 1) == 2**32 - 1
    for bad in (-1, 2**32, 1.5):
        with pytest.raises(InputError, match=r"--seed must be a whole number from 0 to 4294967295 \(2\*\*32 - 1\)"):
            check_seed(bad)
    with pytest.raises(InputError) as exc:
        check_count(11, "--n", 10, "why")
    assert str(exc.value) == "--n must be at most 10 (why), got 11"
