"""Every HDF5 layout dvi reads or writes, in one place.

`SCHEMAS` and `validate` (in `dvi.data.layouts`, re-exported here) name each schema's required root
attributes and datasets and check an open file against them. Typed readers and writers for the contract formats
(`dvi.samples/1`, `dvi.embedding/1`, `dvi.scenarios/2` (and `/1`, read), `dvi.plan/1`, `dvi.tracks/1`,
`dvi.evaluation/1`) live here too, so a layout is written down exactly once.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from dvi.data.artifact import open_any, open_h5, put, sha256_file, write_h5
from dvi.data.camera import (
    DEFAULT_DEPTH_NOISE,
    DEFAULT_INTRINSICS,
    DEFAULT_LATENCY,
    DEFAULT_PIXEL_NOISE,
    DEFAULT_RATE,
    DEFAULT_RESOLUTION,
    default_camera_pose,
)
from dvi.data.layouts import (  # noqa: F401 - re-exported: the one schema module's names
    EMBEDDING,
    EVALUATION,
    GRAPH,
    MODEL,
    PLAN,
    SAMPLES,
    SCENARIO_ATTRS,
    SCENARIO_ATTRS_V1,
    SCENARIO_DATASETS,
    SCENARIO_DATASETS_V1,
    SCENARIOS,
    SCENARIOS_V1,
    SCHEMAS,
    TRACKS,
    Schema,
    validate,
)
from dvi.data.validate import MAX_EDGES, MAX_ROWS, MAX_SLOTS, MAX_TASKS, MAX_TIME_LIMIT, FileCheck
from dvi.errors import ArtifactError
from dvi.world.obstacles import BOX, CYLINDER, SPHERE, Obstacles, bounding_radii

_ROW_LIMIT = {"N": (MAX_ROWS, "the documented limit of rows a dvi file may hold")}


SAMPLE_COLUMNS = (
    "q1",
    "q2",
    "q3",
    "q4",
    "q5",
    "q6",
    "q7",
    "ee_x",
    "ee_y",
    "ee_z",
    "ee_qx",
    "ee_qy",
    "ee_qz",
    "ee_qw",
    "obs_x",
    "obs_y",
    "obs_z",
    "collision",
)
Q_COLS = slice(0, 7)
EE_COLS = slice(7, 10)
QUAT_COLS = slice(10, 14)
OBS_COLS = slice(14, 17)
FLAG_COL = 17


# --------------------------------------------------------------------------- samples


@dataclass(frozen=True)
class Samples:
    """`data` (N, 18) float32 in `SAMPLE_COLUMNS` order; the obstacle radius (m) used for the flag."""

    data: np.ndarray
    obstacle_radius: float
    seed: int

    @property
    def q(self) -> np.ndarray:
        return self.data[:, Q_COLS]

    @property
    def ee(self) -> np.ndarray:
        return self.data[:, EE_COLS]

    @property
    def quat(self) -> np.ndarray:
        return self.data[:, QUAT_COLS]

    @property
    def obstacle(self) -> np.ndarray:
        return self.data[:, OBS_COLS]

    @property
    def collision(self) -> np.ndarray:
        return self.data[:, FLAG_COL]


def write_samples(path, samples: Samples, config: Any = None, inputs=None, force: bool = False) -> None:
    data = np.asarray(samples.data, dtype=np.float32)
    if data.ndim != 2 or data.shape[1] != len(SAMPLE_COLUMNS):
        raise ArtifactError(f"samples must be (N, {len(SAMPLE_COLUMNS)}), got {data.shape}")
    with write_h5(path, SAMPLES, config, inputs, force) as f:
        put(f, "samples", data, compress=True)
        f.attrs["columns"] = np.array(SAMPLE_COLUMNS, dtype=h5py.string_dtype())
        f.attrs["obstacle_radius"] = float(samples.obstacle_radius)
        f.attrs["seed"] = int(samples.seed)


def read_samples(path) -> Samples:
    """The samples of a `dvi.samples/1` file, validated: (N, 18) finite, joints inside the limits, flags 0/1."""
    with open_h5(path, SAMPLES) as f:
        c = FileCheck(f, path)
        columns = c.attr("columns")
        names = [x.decode() if isinstance(x, bytes) else str(x) for x in np.atleast_1d(columns)]
        if names != list(SAMPLE_COLUMNS):
            c.fail(f"attribute 'columns' is {names[:4]}...; expected {', '.join(SAMPLE_COLUMNS)}")
        radius = c.number("obstacle_radius", lo=0.0, lo_open=True, hi=10.0)
        seed = c.number("seed", lo=0, integer=True)
        data = c.read("samples", ("N", len(SAMPLE_COLUMNS)), "f", _ROW_LIMIT)
    if len(data) == 0:
        c.fail("dataset 'samples' holds no rows")
    bad = ~np.isfinite(data).all(axis=1)
    if bad.any():
        raise ArtifactError(
            f"{path}: {int(bad.sum())} sample rows contain NaN or inf (first: row {int(np.flatnonzero(bad)[0])}); "
            "re-collect the samples"
        )
    c.joints("samples", data[:, Q_COLS])
    c.flags("samples", data[:, FLAG_COL])
    return Samples(data, radius, seed)


# --------------------------------------------------------------------------- scenarios

#: `obstacle_shape` code of an empty slot; the others are `dvi.world.obstacles`' SPHERE, BOX, CYLINDER.
EMPTY = -1
SHAPE_NAMES = {EMPTY: "empty", SPHERE: "sphere", BOX: "box", CYLINDER: "cylinder"}
#: Task kinds (`kind`) and their names.
STATIC, FLYING, JOINT_GOAL = 0, 1, 2
KIND_NAMES = {STATIC: "static", FLYING: "flying", JOINT_GOAL: "joint goal"}
#: `goal_tolerance` (rad) of a `Scenarios` built without one and of `/1` files: the planner's default goal tolerance.
GOAL_TOLERANCE = 0.01
#: A stored orientation's norm may differ from 1 by this much (float32 rounding, hand-written files); it is normalised.
QUAT_TOLERANCE = 1e-3
_IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def _bounding_radii(shape: np.ndarray, size: np.ndarray) -> np.ndarray:
    """(...,) m: each slot's bounding-sphere radius about its centre (`dvi.world.obstacles.bounding_radii`),
    NaN for an empty slot."""
    out = np.full(shape.shape, np.nan)
    used = shape >= SPHERE
    out[used] = bounding_radii(shape[used], size[used])
    return out


def sphere_slots(radius: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(shape (S, M) int8, size (S, M, 3) m, quat (S, M, 4)) of sphere slots with radii (S, M) m, NaN = empty:
    a sphere's size is [r, r, r] and its orientation the identity; an empty slot's size and orientation NaN."""
    radius = np.asarray(radius, dtype=float)
    used = ~np.isnan(radius)
    shape = np.where(used, SPHERE, EMPTY).astype(np.int8)
    size = np.repeat(radius[..., None], 3, axis=-1)
    quat = np.where(used[..., None], _IDENTITY, np.nan)
    return shape, size, quat


@dataclass(frozen=True)
class Scenarios:
    """Benchmark tasks (`dvi.scenarios/2`): S tasks, M obstacle slots; units beside each field.

    Obstacles are given either as spheres by `obstacle_radius` alone (NaN = empty slot; the shape arrays are
    then derived: shape 0, size [r, r, r], identity orientation) or by `obstacle_shape` and `obstacle_size`
    (and `obstacle_quat`, identity when None), `obstacle_radius` None. Either way `obstacle_radius` ends up as
    each slot's bounding-sphere radius about its centre (a sphere's radius; the one `Obstacles` gives a box or
    cylinder), so code that only needs a conservative sphere may keep reading it. Shape arrays that hold only
    spheres and empty slots say nothing `obstacle_radius` does not: given beside it they are rebuilt from it
    (a copy of another task's fields with new radii, or with more tasks, stays consistent); so are an all-NaN
    `goal_q` and all-empty `task_name` of the wrong length. Given together with boxes or cylinders,
    `obstacle_radius` must equal their bounding radii.
    """

    kind: np.ndarray  # (S,) int8: 0 static, 1 flying, 2 joint goal
    start_q: np.ndarray  # (S, 7) rad
    target: np.ndarray  # (S, 3) m, NaN unless static
    ball_p0: np.ndarray  # (S, 3) m, NaN unless flying
    ball_v0: np.ndarray  # (S, 3) m/s, NaN unless flying
    obstacle_p0: np.ndarray  # (S, M, 3) m, centres at t = 0
    obstacle_v: np.ndarray  # (S, M, 3) m/s
    obstacle_radius: np.ndarray | None  # (S, M) m bounding radius, NaN = empty slot; None: from the shapes
    time_limit: np.ndarray  # (S,) s
    seed: np.ndarray  # (S,) int64
    goal_q: np.ndarray | None = None  # (S, 7) rad, NaN unless joint goal; None: all NaN
    obstacle_shape: np.ndarray | None = None  # (S, M) int8: -1 empty, 0 sphere, 1 box, 2 cylinder
    obstacle_size: np.ndarray | None = None  # (S, M, 3) m: [r, r, r], box half-extents, cylinder [r, r, half-length]
    obstacle_quat: np.ndarray | None = None  # (S, M, 4) [x, y, z, w] world_R_obstacle; None: identity
    task_name: np.ndarray | None = None  # (S,) str, "" = unnamed; None: all unnamed
    gravity: float = 9.81
    ball_radius: float = 0.033
    ball_drag: float = 0.02
    catch_radius: float = 0.05
    goal_tolerance: float = GOAL_TOLERANCE  # rad, per joint, for joint-goal tasks
    # the task camera (`dvi.data.camera`), the one `dvi scenarios` writes
    camera_pose: np.ndarray = field(default_factory=default_camera_pose)  # (4, 4) world_T_camera
    camera_intrinsics: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_INTRINSICS, dtype=float))  # px
    camera_resolution: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_RESOLUTION, dtype=np.int64))
    camera_rate: float = DEFAULT_RATE  # Hz
    camera_latency: float = DEFAULT_LATENCY  # s
    pixel_noise: float = DEFAULT_PIXEL_NOISE  # px
    depth_noise: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_DEPTH_NOISE, dtype=float))  # m, 1/m

    def __post_init__(self) -> None:
        s = len(self.kind)
        radius = None if self.obstacle_radius is None else np.asarray(self.obstacle_radius, dtype=float)
        shape = None if self.obstacle_shape is None else np.asarray(self.obstacle_shape)
        if shape is not None and radius is not None and not (shape > SPHERE).any():
            shape = None  # spheres only: obstacle_radius says it all
        if shape is None:
            if radius is None:
                raise ValueError("Scenarios needs obstacle_radius (spheres) or obstacle_shape and obstacle_size")
            shape, size, quat = sphere_slots(radius)
        else:
            if self.obstacle_size is None:
                raise ValueError("Scenarios: obstacle_shape needs obstacle_size")
            if not np.isin(shape, tuple(SHAPE_NAMES)).all():
                raise ValueError(f"obstacle_shape holds codes other than {sorted(SHAPE_NAMES)}: {np.unique(shape)}")
            shape = shape.astype(np.int8)
            size = np.asarray(self.obstacle_size, dtype=float)
            if self.obstacle_quat is None:
                quat = np.where((shape >= 0)[..., None], _IDENTITY, np.nan)
            else:
                quat = np.asarray(self.obstacle_quat, dtype=float)
            if size.shape != (*shape.shape, 3) or quat.shape != (*shape.shape, 4):
                raise ValueError(
                    f"obstacle_shape {shape.shape}, obstacle_size {size.shape} and obstacle_quat {quat.shape} "
                    "do not match; expected (S, M), (S, M, 3) and (S, M, 4)"
                )
            bound = _bounding_radii(shape, size)
            if radius is None:
                radius = bound
            elif radius.shape != bound.shape or not np.allclose(radius, bound, rtol=1e-9, atol=0.0, equal_nan=True):
                raise ValueError(
                    "obstacle_radius differs from the bounding radii of obstacle_shape and obstacle_size; "
                    "pass obstacle_radius=None to derive it"
                )
            object.__setattr__(self, "obstacle_radius", radius)
        object.__setattr__(self, "obstacle_shape", shape)
        object.__setattr__(self, "obstacle_size", size)
        object.__setattr__(self, "obstacle_quat", quat)
        goal = None if self.goal_q is None else np.asarray(self.goal_q, dtype=float)
        if goal is None or (goal.shape != (s, 7) and np.isnan(goal).all()):
            goal = np.full((s, 7), np.nan)
        names = None if self.task_name is None else np.asarray(self.task_name, dtype=str).reshape(-1)
        if names is None or (names.shape != (s,) and not any(names)):
            names = np.full(s, "", dtype=str)
        if goal.shape != (s, 7) or names.shape != (s,):
            raise ValueError(f"goal_q {goal.shape} and task_name {names.shape} must be ({s}, 7) and ({s},)")
        object.__setattr__(self, "goal_q", goal)
        object.__setattr__(self, "task_name", names)

    def __len__(self) -> int:
        return len(self.kind)

    @property
    def occupied(self) -> np.ndarray:
        """(S, M) bool: the obstacle slots in use (`obstacle_shape` >= 0)."""
        return self.obstacle_shape >= 0

    def obstacles(self, i: int) -> Obstacles:
        """Task i's obstacles at t = 0 (its occupied slots); radii are bounding radii for boxes and cylinders."""
        used = self.occupied[i]
        centres, radii, velocities = self.obstacle_p0[i][used], self.obstacle_radius[i][used], self.obstacle_v[i][used]
        shapes = self.obstacle_shape[i][used]
        if (shapes == SPHERE).all():
            return Obstacles(centres, radii, velocities)
        return Obstacles(
            centres,
            radii,
            velocities,
            shapes=shapes,
            sizes=self.obstacle_size[i][used],
            quats=self.obstacle_quat[i][used],
        )


#: The per-task arrays of `Scenarios` (axis 0 is the task): what a subset or a concatenation of tasks takes.
TASK_FIELDS = (*SCENARIO_DATASETS, "obstacle_radius", "task_name")


def write_scenarios(path, sc: Scenarios, config: Any = None, inputs=None, force: bool = False) -> None:
    """Write `sc` as `dvi.scenarios/2` (the contract's datasets and attributes; `task_name` if any task has one)."""
    with write_h5(path, SCENARIOS, config, inputs, force) as f:
        for name in SCENARIO_DATASETS:
            value = getattr(sc, name)
            put(f, name, np.asarray(value, dtype=np.int8) if name in ("kind", "obstacle_shape") else value)
        if any(sc.task_name):
            put(f, "task_name", np.asarray(sc.task_name, dtype=object).astype(h5py.string_dtype()))
        for name in SCENARIO_ATTRS:
            f.attrs[name] = getattr(sc, name)


def read_scenarios(path) -> Scenarios:
    """The tasks of a `dvi.scenarios/2` or `/1` file, validated (shapes, kinds, finite values where a task needs
    them, obstacle shapes, sizes and orientations, time limits, camera), so `track`, `plan` and `evaluate` refuse
    the same files with the same line. A `/1` file's obstacles are all spheres (`obstacle_radius`, NaN = empty)."""
    with open_h5(path, (SCENARIOS, SCENARIOS_V1)) as f:
        c = FileCheck(f, path)
        v1 = c.text("schema") == SCENARIOS_V1
        limits = {
            "S": (MAX_TASKS, "the documented limit of tasks in a scenarios file"),
            "M": (MAX_SLOTS, "the documented limit of obstacle slots per task"),
        }
        kw: dict[str, Any] = {
            "kind": c.read("kind", ("S",), "iu", limits),
            "start_q": c.read("start_q", ("S", 7), "f", limits),
            "target": c.read("target", ("S", 3), "f", limits),
            "ball_p0": c.read("ball_p0", ("S", 3), "f", limits),
            "ball_v0": c.read("ball_v0", ("S", 3), "f", limits),
            "obstacle_p0": c.read("obstacle_p0", ("S", "M", 3), "f", limits),
            "obstacle_v": c.read("obstacle_v", ("S", "M", 3), "f", limits),
            "time_limit": c.read("time_limit", ("S",), "f", limits),
            "seed": c.read("seed", ("S",), "iu", limits),
        }
        if v1:
            kw["obstacle_radius"] = c.read("obstacle_radius", ("S", "M"), "f", limits)
        else:
            kw["obstacle_radius"] = None
            kw["goal_q"] = c.read("goal_q", ("S", 7), "f", limits)
            kw["obstacle_shape"] = c.read("obstacle_shape", ("S", "M"), "iu", limits)
            kw["obstacle_size"] = c.read("obstacle_size", ("S", "M", 3), "f", limits)
            kw["obstacle_quat"] = c.read("obstacle_quat", ("S", "M", 4), "f", limits)
            if "task_name" in f:
                kw["task_name"] = _text_rows(c, c.read("task_name", ("S",), "OS", limits))
            kw["goal_tolerance"] = c.number("goal_tolerance", lo=0.0, lo_open=True, hi=1.0)
        kw["gravity"] = c.number("gravity", lo=0.0, hi=100.0)
        kw["ball_radius"] = c.number("ball_radius", lo=0.0, lo_open=True, hi=1.0)
        kw["ball_drag"] = c.number("ball_drag", lo=0.0, hi=10.0)
        kw["catch_radius"] = c.number("catch_radius", lo=0.0, lo_open=True, hi=1.0)
        kw["camera_pose"] = c.vector("camera_pose", (4, 4))
        kw["camera_intrinsics"] = c.vector("camera_intrinsics", 4)
        c.vector("camera_resolution", 2)
        kw["camera_resolution"] = np.asarray(c.attr("camera_resolution"))
        kw["camera_rate"] = c.number("camera_rate", lo=0.0, lo_open=True, hi=1000.0)
        kw["camera_latency"] = c.number("camera_latency", lo=0.0, hi=1.0)
        kw["pixel_noise"] = c.number("pixel_noise", lo=0.0, hi=100.0)
        kw["depth_noise"] = c.vector("depth_noise", 2)
    _check_scenarios(c, kw)
    return Scenarios(**kw)


def scenario_counts(sc: Scenarios) -> dict[str, dict[str, int]]:
    """{"kind": {kind name: tasks}, "shape": {shape name: used slots}} of `sc` (every kind and shape named, zeros
    included), for `dvi inspect`."""
    kinds = {name: int((sc.kind == k).sum()) for k, name in KIND_NAMES.items()}
    shapes = {name: int((sc.obstacle_shape == k).sum()) for k, name in SHAPE_NAMES.items() if k != EMPTY}
    return {"kind": kinds, "shape": shapes}


def _text_rows(c: FileCheck, raw: np.ndarray) -> np.ndarray:
    """(S,) str of a text dataset read as str (variable-length) or bytes (fixed-length UTF-8)."""
    try:
        return np.array([x.decode("utf-8") if isinstance(x, bytes) else str(x) for x in raw], dtype=str)
    except UnicodeDecodeError:
        c.fail("dataset 'task_name' is not UTF-8 text; the file is damaged")
    raise AssertionError  # pragma: no cover


def _numbers(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(x):g}" for x in values) + "]"


def _check_scenarios(c: FileCheck, kw: dict[str, Any]) -> None:
    kind = kw["kind"]
    if len(kind) == 0:
        c.fail("holds no tasks")
    if not np.isin(kind, tuple(KIND_NAMES)).all():
        i = int(np.flatnonzero(~np.isin(kind, tuple(KIND_NAMES)))[0])
        c.fail(f"dataset 'kind' row {i} is {int(kind[i])}; expected 0 (static), 1 (flying) or 2 (joint goal)")
    if (kw["seed"] < 0).any():
        c.within("seed", kw["seed"], lo=0)
    c.finite("start_q", kw["start_q"])
    c.joints("start_q", kw["start_q"])
    c.finite("time_limit", kw["time_limit"])
    c.within("time_limit", kw["time_limit"], lo=0.0, lo_open=True, hi=MAX_TIME_LIMIT, unit=" s")
    static, flying = kind == STATIC, kind == FLYING
    for name, rows in (("target", static), ("ball_p0", flying), ("ball_v0", flying)):
        bad = ~np.isfinite(kw[name]).all(axis=1) & rows
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            what = (
                "a static task needs a finite target"
                if name == "target"
                else "a flying task needs a finite ball_p0 and ball_v0"
            )
            c.fail(f"task {i}: {what}")
    _check_goals(c, kw)
    if kw["obstacle_radius"] is not None:
        _check_spheres_v1(c, kw)
    else:
        _check_obstacles(c, kw)
    pose = kw["camera_pose"]
    rot = pose[:3, :3]
    if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) or not np.allclose(pose[3], [0, 0, 0, 1]):
        c.fail("attribute 'camera_pose' is not a rigid transform (orthonormal rotation, last row 0, 0, 0, 1)")
    fx, fy = kw["camera_intrinsics"][:2]
    res = np.asarray(kw["camera_resolution"], float)
    if not (fx > 0 and fy > 0 and (res > 0).all() and (res <= 100_000).all() and (res == np.round(res)).all()):
        c.fail("camera focal lengths must be > 0 px and camera_resolution two whole numbers in 1..100000")
    if (kw["depth_noise"] < 0).any():
        c.fail("attribute 'depth_noise' must be >= 0")


def _check_spheres_v1(c: FileCheck, kw: dict[str, Any]) -> None:
    """A `/1` file's sphere slots: a finite radius > 0 (NaN = empty) and a finite centre and velocity."""
    r = kw["obstacle_radius"]
    used = ~np.isnan(r)
    finite = np.isfinite(kw["obstacle_p0"]).all(-1) & np.isfinite(kw["obstacle_v"]).all(-1)
    bad = used & ~((r > 0) & np.isfinite(r) & finite)
    if bad.any():
        i, m = (int(v) for v in np.argwhere(bad)[0])
        c.fail(
            f"task {i}: obstacle slot {m} has a non-finite centre or velocity, or a radius <= 0 "
            "(NaN radius marks an empty slot)"
        )


def _check_goals(c: FileCheck, kw: dict[str, Any]) -> None:
    """Joint-goal tasks: a finite `goal_q` inside the datasheet limits (a `/1` file has none)."""
    rows = kw["kind"] == JOINT_GOAL
    goal = kw.get("goal_q", np.full((len(rows), 7), np.nan))
    bad = ~np.isfinite(goal).all(axis=1) & rows
    if bad.any():
        c.fail(f"task {int(np.flatnonzero(bad)[0])}: a joint-goal task needs a finite goal_q")
    c.joints("goal_q", goal, rows=rows)


def _check_obstacles(c: FileCheck, kw: dict[str, Any]) -> None:
    """A `/2` file's slots: a known shape code; where used, finite sizes > 0 (a sphere's three equal), a finite
    unit quaternion (normalised here) and a finite centre and velocity."""
    shape, size, quat = kw["obstacle_shape"], kw["obstacle_size"], kw["obstacle_quat"]
    codes = tuple(SHAPE_NAMES)
    bad = ~np.isin(shape, codes)
    if bad.any():
        i, m = (int(v) for v in np.argwhere(bad)[0])
        c.fail(
            f"dataset 'obstacle_shape' row {i}, column {m} is {int(shape[i, m])}; "
            "expected -1 (empty slot), 0 (sphere), 1 (box) or 2 (cylinder)"
        )
    used = shape >= 0
    with np.errstate(invalid="ignore"):
        bad = used & ~(np.isfinite(size) & (size > 0)).all(-1)
    if bad.any():
        i, m = (int(v) for v in np.argwhere(bad)[0])
        c.fail(
            f"dataset 'obstacle_size' row {i}, column {m} is {_numbers(size[i, m])} "
            f"(a {SHAPE_NAMES[int(shape[i, m])]}); sizes must be finite and > 0 m"
        )
    bad = used & (shape == SPHERE) & ~((size[..., 1] == size[..., 0]) & (size[..., 2] == size[..., 0]))
    if bad.any():
        i, m = (int(v) for v in np.argwhere(bad)[0])
        c.fail(
            f"dataset 'obstacle_size' row {i}, column {m} is {_numbers(size[i, m])} (a sphere); "
            "a sphere's three sizes must be equal (its radius)"
        )
    norm = np.linalg.norm(quat, axis=-1)
    with np.errstate(invalid="ignore"):
        bad = used & ~(np.isfinite(quat).all(-1) & (np.abs(norm - 1.0) <= QUAT_TOLERANCE))
    if bad.any():
        i, m = (int(v) for v in np.argwhere(bad)[0])
        c.fail(
            f"dataset 'obstacle_quat' row {i}, column {m} is {_numbers(quat[i, m])}; "
            f"orientations must be finite unit quaternions [x, y, z, w] (norm within {QUAT_TOLERANCE:g} of 1)"
        )
    finite = np.isfinite(kw["obstacle_p0"]).all(-1) & np.isfinite(kw["obstacle_v"]).all(-1)
    bad = used & ~finite
    if bad.any():
        i, m = (int(v) for v in np.argwhere(bad)[0])
        c.fail(f"task {i}: obstacle slot {m} has a non-finite centre or velocity")
    kw["obstacle_shape"] = shape.astype(np.int8)
    kw["obstacle_quat"] = np.where(used[..., None], quat / np.where(used, norm, 1.0)[..., None], quat)


# --------------------------------------------------------------------------- embedding


@dataclass(frozen=True)
class Embedding:
    """Latent means `z` (N, D), per-dimension log-variance `z_logvar` (N, D) or None, flags (N,)."""

    z: np.ndarray
    collision: np.ndarray
    z_logvar: np.ndarray | None = None
    model: str = ""
    samples: str = ""
    quality: Mapping[str, float] = field(default_factory=dict)

    @property
    def latent_dim(self) -> int:
        return int(self.z.shape[1])


def write_embedding(path, emb: Embedding, config: Any = None, inputs=None, force: bool = False) -> None:
    with write_h5(path, EMBEDDING, config, inputs, force) as f:
        put(f, "z", np.asarray(emb.z, dtype=np.float32))
        put(f, "collision", np.asarray(emb.collision, dtype=np.float32))
        if emb.z_logvar is not None:
            put(f, "z_logvar", np.asarray(emb.z_logvar, dtype=np.float32))
        f.attrs["latent_dim"] = emb.latent_dim
        f.attrs["model"] = str(emb.model)
        f.attrs["samples"] = str(emb.samples)
        for k, v in emb.quality.items():
            f.attrs[f"quality_{k}"] = float(v)


def read_embedding(path) -> Embedding:
    """The codes of a `dvi.embedding/1` file, validated: z (N, D) finite, D = latent_dim, flags (N,) 0/1."""
    with open_h5(path, EMBEDDING) as f:
        c = FileCheck(f, path)
        dim = c.number("latent_dim", lo=1, hi=len(SAMPLE_COLUMNS), integer=True)
        z = c.read("z", ("N", dim), "f", _ROW_LIMIT)
        collision = c.read("collision", ("N",), "fiub", _ROW_LIMIT)
        z_logvar = c.read("z_logvar", ("N", dim), "f") if "z_logvar" in f else None
        quality = {}
        for k in f.attrs:
            if k.startswith("quality_"):
                quality[k[len("quality_") :]] = c.number(k)
        model, samples = c.text("model"), c.text("samples")
    if len(z) == 0:
        c.fail("dataset 'z' holds no rows")
    c.finite("z", z)
    c.finite("collision", collision)
    c.flags("collision", collision)
    if z_logvar is not None:
        c.finite("z_logvar", z_logvar)
    return Embedding(z=z, collision=collision, z_logvar=z_logvar, model=model, samples=samples, quality=quality)


# --------------------------------------------------------------------------- plans


@dataclass(frozen=True)
class PlanRecord:
    """One planned path: waypoints `q` (K, 7) rad joined by straight segments, times `t` (K,) s."""

    q: np.ndarray
    t: np.ndarray
    success: bool
    plan_ms: float


def write_plan(path, plan: PlanRecord, config: Any = None, inputs=None, force: bool = False) -> None:
    with write_h5(path, PLAN, config, inputs, force) as f:
        put(f, "q", np.asarray(plan.q, dtype=float).reshape(-1, 7))
        put(f, "t", np.asarray(plan.t, dtype=float).reshape(-1))
        f.attrs["success"] = bool(plan.success)
        f.attrs["plan_ms"] = float(plan.plan_ms)


def write_plan_batch(
    path, plans: Mapping[int, PlanRecord], n_tasks: int, config: Any = None, inputs=None, force: bool = False
) -> None:
    success = np.zeros(n_tasks, dtype=bool)
    plan_ms = np.full(n_tasks, np.nan)
    for i, p in plans.items():
        success[i], plan_ms[i] = p.success, p.plan_ms
    with write_h5(path, PLAN, config, inputs, force) as f:
        put(f, "success", success)
        put(f, "plan_ms", plan_ms)
        f.attrs["success"] = bool(success[list(plans)].all()) if plans else False
        f.attrs["plan_ms"] = float(np.nansum(plan_ms))
        for i, p in plans.items():
            g = f.create_group(f"plans/{i}")
            put(g, "q", np.asarray(p.q, dtype=float).reshape(-1, 7))
            put(g, "t", np.asarray(p.t, dtype=float).reshape(-1))


def read_plan(path) -> PlanRecord | dict[int, PlanRecord]:
    """A single-query plan, or {task index: plan} for a batch file."""
    with open_h5(path, PLAN) as f:
        if "plans" not in f:
            return PlanRecord(f["q"][()], f["t"][()], bool(f.attrs["success"]), float(f.attrs["plan_ms"]))
        success, plan_ms = f["success"][()], f["plan_ms"][()]
        return {
            int(i): PlanRecord(g["q"][()], g["t"][()], bool(success[int(i)]), float(plan_ms[int(i)]))
            for i, g in f["plans"].items()
        }


# --------------------------------------------------------------------------- tracks


@dataclass(frozen=True)
class Track:
    """One estimator on one flying task: frame times `t` (F,) s, `p_est` (F, 3) m, `p_pred` (F, H, 3) m."""

    t: np.ndarray
    p_est: np.ndarray
    p_pred: np.ndarray


def write_tracks(
    path,
    lookahead: np.ndarray,
    tracks: Mapping[str, Mapping[int, Track]],
    config: Any = None,
    inputs=None,
    force: bool = False,
    extra_attrs: Mapping[str, Any] | None = None,
) -> None:
    with write_h5(path, TRACKS, config, inputs, force) as f:
        f.attrs["lookahead"] = np.asarray(lookahead, dtype=float)
        for k, v in (extra_attrs or {}).items():
            f.attrs[k] = v
        root = f.create_group("estimators")
        for name, per_task in tracks.items():
            g = root.create_group(name)
            for i, tr in per_task.items():
                gi = g.create_group(str(i))
                put(gi, "t", np.asarray(tr.t, dtype=float))
                put(gi, "p_est", np.asarray(tr.p_est, dtype=float).reshape(-1, 3))
                put(gi, "p_pred", np.asarray(tr.p_pred, dtype=float).reshape(len(tr.t), len(lookahead), 3))


def read_tracks(path) -> tuple[np.ndarray, dict[str, dict[int, Track]]]:
    with open_h5(path, TRACKS) as f:
        lookahead = np.asarray(f.attrs["lookahead"], dtype=float)
        out = {
            name: {int(i): Track(gi["t"][()], gi["p_est"][()], gi["p_pred"][()]) for i, gi in g.items()}
            for name, g in f["estimators"].items()
        }
    return lookahead, out


# --------------------------------------------------------------------------- evaluation


@dataclass
class MethodResult:
    """One method's closed-loop results over S tasks with R planning calls (layout of `/methods/<name>`).

    The seven contract arrays come first; the per-task and per-call arrays after them are stored under their
    field names too, and are None where a file written by an older dvi lacks them. `ran` (S,) says which
    tasks were run (`--tasks` runs a prefix); `extra` holds any other dataset of the method's group (given
    one of the optional arrays' names, it is moved to its field)."""

    success: np.ndarray  # (S,) bool
    collided: np.ndarray  # (S,) bool
    catch_time: np.ndarray  # (S,) s, NaN if never
    min_clearance: np.ndarray  # (S,) m
    replans: np.ndarray  # (S,) int
    plan_ms: np.ndarray  # (R,) ms
    plan_episode: np.ndarray  # (R,) int
    episodes: dict[int, tuple[np.ndarray, np.ndarray]]  # i -> (t (T,), q (T, 7))
    attrs: dict[str, Any] = field(default_factory=dict)
    ran: np.ndarray | None = None  # (S,) bool; None: every task (filled in)
    failure_reason: np.ndarray | None = None  # (S,) str, "" on success, "not run" where not run
    failure_class: np.ndarray | None = None  # (S,) str, dvi.evaluation.records.FAILURE_CLASSES or ""
    closest: np.ndarray | None = None  # (S,) m, closest catch-point approach
    recheck_success: np.ndarray | None = None  # (S,) bool
    judge_success: np.ndarray | None = None  # (S,) bool
    recheck_reason: np.ndarray | None = None  # (S,) str
    episode_wall_s: np.ndarray | None = None  # (S,) s
    episode_sim_s: np.ndarray | None = None  # (S,) s
    episode_host: np.ndarray | None = None  # (S,) str, where each episode ran ("" where not run)
    episode_cpu: np.ndarray | None = None  # (S,) str
    episode_cpus: np.ndarray | None = None  # (S,) int
    plan_t: np.ndarray | None = None  # (R,) s, simulated time of each call
    plan_reason: np.ndarray | None = None  # (R,) str, what triggered it
    plan_success: np.ndarray | None = None  # (R,) bool
    plan_route: np.ndarray | None = None  # (R,) str, what answered it
    plan_goal: np.ndarray | None = None  # (R, 3) m, the point it aimed at
    extra: dict[str, np.ndarray] = field(default_factory=dict)  # any other dataset of the group

    def __post_init__(self) -> None:
        # Datasets of a group as read (or results built with them in `extra`) land in their fields; one of the
        # wrong length (older files) is dropped. A file that lacks `ran` marked the tasks not run by reason.
        sizes = {**dict.fromkeys(TASK_ARRAYS, len(self.success)), **dict.fromkeys(CALL_ARRAYS, len(self.plan_ms))}
        for key, n in sizes.items():
            value = self.extra.pop(key, None)
            if getattr(self, key) is None and value is not None and len(value) == n:
                setattr(self, key, np.asarray(value))
        if self.ran is None:
            reasons = self.failure_reason
            self.ran = np.ones(len(self.success), bool) if reasons is None else np.asarray(reasons != NOT_RUN, bool)
        if self.plan_goal is not None:
            self.plan_goal = np.asarray(self.plan_goal, float).reshape(-1, 3)


_METHOD_ARRAYS = ("success", "collided", "catch_time", "min_clearance", "replans", "plan_ms", "plan_episode")
#: The optional per-task (S,) and per-call (R,) arrays of a method, stored under these names.
TASK_ARRAYS = (
    "ran",
    "failure_reason",
    "failure_class",
    "closest",
    "recheck_success",
    "judge_success",
    "recheck_reason",
    "episode_wall_s",
    "episode_sim_s",
    "episode_host",
    "episode_cpu",
    "episode_cpus",
)
CALL_ARRAYS = ("plan_t", "plan_reason", "plan_success", "plan_route", "plan_goal")
#: The failure reason of a task not run, as files written before `ran` was stored mark it.
NOT_RUN = "not run"


def method_result(datasets: Mapping[str, np.ndarray], episodes: dict, attrs: dict) -> MethodResult:
    """The `MethodResult` of one method group's datasets (name -> array, strings as str)."""
    return MethodResult(
        **{k: datasets[k] for k in _METHOD_ARRAYS},
        episodes=episodes,
        attrs=attrs,
        extra={k: v for k, v in datasets.items() if k not in _METHOD_ARRAYS},
    )


def method_datasets(group: h5py.Group) -> dict[str, np.ndarray]:
    """Every dataset directly under a method's group (not its episodes), strings as str."""
    return {
        k: (d.asstr()[()] if d.dtype.kind == "O" else d[()])
        for k, d in group.items()
        if k != "episodes" and isinstance(d, h5py.Dataset)
    }


def write_evaluation(
    path, scenarios_path, methods: Mapping[str, MethodResult], config: Any = None, inputs=None, force: bool = False
) -> None:
    with write_h5(path, EVALUATION, config, inputs, force) as f:
        f.attrs["scenarios"] = str(scenarios_path)
        f.attrs["scenarios_sha256"] = sha256_file(scenarios_path)
        root = f.create_group("methods")
        for name, r in methods.items():
            g = root.create_group(name)
            for key, value in r.attrs.items():
                g.attrs[key] = value
            put(g, "success", np.asarray(r.success, dtype=bool))
            put(g, "collided", np.asarray(r.collided, dtype=bool))
            put(g, "catch_time", np.asarray(r.catch_time, dtype=float))
            put(g, "min_clearance", np.asarray(r.min_clearance, dtype=float))
            put(g, "replans", np.asarray(r.replans, dtype=np.int64))
            put(g, "plan_ms", np.asarray(r.plan_ms, dtype=float))
            put(g, "plan_episode", np.asarray(r.plan_episode, dtype=np.int64))
            optional = {k: getattr(r, k) for k in (*TASK_ARRAYS, *CALL_ARRAYS)}
            for key, value in {**r.extra, **optional}.items():
                if value is None:
                    continue
                arr = np.asarray(value)
                put(g, key, arr.astype(h5py.string_dtype()) if arr.dtype.kind in "UO" else arr)
            eps = g.create_group("episodes")
            for i, (t, q) in r.episodes.items():
                e = eps.create_group(str(int(i)))
                put(e, "t", np.asarray(t, dtype=float))
                put(e, "q", np.asarray(q, dtype=float).reshape(-1, 7))


def read_evaluation(path, with_episodes: bool = True) -> tuple[dict[str, Any], dict[str, MethodResult]]:
    """(root attrs, {method: results}) of a `dvi.evaluation/1` file."""
    with open_h5(path, EVALUATION, check_stale=False) as f:
        attrs = dict(f.attrs)
        out = {}
        for name, g in f["methods"].items():
            episodes = {int(i): (e["t"][()], e["q"][()]) for i, e in g["episodes"].items()} if with_episodes else {}
            out[name] = method_result(method_datasets(g), episodes, dict(g.attrs))
    return attrs, out


def dataclass_from_dict(cls, data: Mapping[str, Any]):
    """Build dataclass `cls` from the keys of `data` it knows (for configs stored as JSON)."""
    names = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in data.items() if k in names})


def artifact_summary(path: str | Path) -> dict[str, Any]:
    """Schema, root attributes and every dataset (shape, dtype) of any dvi artifact, for `dvi inspect`."""
    path = Path(path)
    with open_any(path) as f:
        schema = f.attrs.get("schema")
        if schema is None:
            raise ArtifactError(f"{path} is not a dvi artifact (no 'schema' attribute)")
        attrs = {k: f.attrs[k] for k in f.attrs}
        datasets: list[tuple[str, tuple, str]] = []

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                datasets.append((name, obj.shape, str(obj.dtype)))

        f.visititems(visit)
    return {"schema": str(schema), "attrs": attrs, "datasets": datasets}


# --------------------------------------------------------------------------- graph (dvi.graph/1)


@dataclass(frozen=True)
class Graph:
    """Latent graph over N samples, CSR with E directed edges (both directions of each neighbour pair).

    `indptr` (N+1,) int64, `indices` (E,) int32, `weights` (E,) float32 distance in the graph's space,
    `joint_length` (E,) float32 joint-space length (rad, L2); node data: `x` (N, D) coordinates in the
    graph's space, `q` (N, 7) rad, `ee` (N, 3) m catch point, `collision` (N,) training flag.
    `space` is "latent" or "ambient"; paths name the embedding, samples and model it was built from.
    """

    indptr: np.ndarray
    indices: np.ndarray
    weights: np.ndarray
    joint_length: np.ndarray
    x: np.ndarray
    q: np.ndarray
    ee: np.ndarray
    collision: np.ndarray
    space: str = "latent"
    k: int = 12
    embedding: str = ""
    samples: str = ""
    model: str = ""

    @property
    def n_nodes(self) -> int:
        return len(self.indptr) - 1

    @property
    def n_edges(self) -> int:
        return len(self.indices)


_GRAPH_NODE_DATA = ("x", "q", "ee", "collision")


def write_graph(path, graph: Graph, config: Any = None, inputs=None, force: bool = False) -> None:
    with write_h5(path, GRAPH, config, inputs, force) as f:
        put(f, "indptr", np.asarray(graph.indptr, dtype=np.int64))
        put(f, "indices", np.asarray(graph.indices, dtype=np.int32))
        put(f, "weights", np.asarray(graph.weights, dtype=np.float32))
        put(f, "joint_length", np.asarray(graph.joint_length, dtype=np.float32))
        nodes = f.create_group("nodes")
        for name in _GRAPH_NODE_DATA:
            put(nodes, name, np.asarray(getattr(graph, name), dtype=np.float32))
        for name in ("space", "embedding", "samples", "model"):
            f.attrs[name] = str(getattr(graph, name))
        f.attrs["k"] = int(graph.k)
        f.attrs["n_nodes"] = graph.n_nodes
        f.attrs["n_edges"] = graph.n_edges
        f.attrs["latent_dim"] = int(np.asarray(graph.x).shape[1])


def read_graph(path, check_stale: bool = True) -> Graph:
    """A `dvi.graph/1` file, validated before any search sees it: CSR `indptr` (N+1,) from 0, non-decreasing,
    ending at E; `indices` (E,) in [0, N); finite non-negative edge lengths; node data with N rows, finite,
    joints inside the limits."""
    with open_h5(path, GRAPH, check_stale=check_stale) as f:
        c = FileCheck(f, path)
        limits = {"N": _ROW_LIMIT["N"], "E": (MAX_EDGES, "the documented limit of graph edges")}
        nodes = {
            "x": c.read("nodes/x", ("N", None), "f", limits),
            "q": c.read("nodes/q", ("N", 7), "f", limits),
            "ee": c.read("nodes/ee", ("N", 3), "f", limits),
            "collision": c.read("nodes/collision", ("N",), "fiub", limits),
        }
        n = c.dims["N"][0]
        indptr = c.read("indptr", (n + 1,), "iu")
        indices = c.read("indices", ("E",), "iu", limits)
        weights = c.read("weights", ("E",), "f", limits)
        joint_length = c.read("joint_length", ("E",), "f", limits)
        space = c.text("space", "latent")
        k = c.number("k", lo=0, integer=True, default=0)
        attrs = {name: c.text(name) for name in ("embedding", "samples", "model")}
        if "latent_dim" in f.attrs and c.number("latent_dim", integer=True) != nodes["x"].shape[1]:
            c.fail(
                f"attribute 'latent_dim' is {int(f.attrs['latent_dim'])} but 'nodes/x' has "
                f"{nodes['x'].shape[1]} columns"
            )
    e = len(indices)
    if n == 0:
        c.fail("holds no nodes")
    if not 1 <= nodes["x"].shape[1] <= len(SAMPLE_COLUMNS):
        c.fail(f"dataset 'nodes/x' has {nodes['x'].shape[1]} columns; expected 1 to {len(SAMPLE_COLUMNS)}")
    if int(indptr[0]) != 0 or int(indptr[-1]) != e:
        c.fail(f"dataset 'indptr' must run from 0 to the {e} edges, got {int(indptr[0])} to {int(indptr[-1])}")
    steps = np.diff(indptr.astype(np.int64))
    if (steps < 0).any():
        row = int(np.flatnonzero(steps < 0)[0])
        c.fail(f"dataset 'indptr' decreases at row {row}; CSR rows must be non-decreasing")
    if e and (int(indices.min()) < 0 or int(indices.max()) >= n):
        bad = int(np.flatnonzero((indices < 0) | (indices >= n))[0])
        c.fail(f"dataset 'indices' row {bad} is {int(indices[bad])}; node indices must be in [0, {n})")
    for name, arr in (("weights", weights), ("joint_length", joint_length)):
        c.finite(name, arr)
        c.within(name, arr, lo=0.0)
    for name in ("x", "q", "ee", "collision"):
        c.finite(f"nodes/{name}", nodes[name])
    c.joints("nodes/q", nodes["q"])
    return Graph(
        indptr=indptr.astype(np.int64),
        indices=indices.astype(np.int32),
        weights=weights,
        joint_length=joint_length,
        **nodes,
        space=space,
        k=k,
        **attrs,
    )
