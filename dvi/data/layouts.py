"""The names and required contents of every dvi artifact kind (a leaf module: it imports no other dvi.data).

`SCHEMAS` names each schema's required root attributes and datasets; `validate` checks an open file
against it. `dvi.data.artifact` (writing, provenance) and `dvi.data.schema` (the typed readers and
writers) both build on it, so imports run one way.
"""

from __future__ import annotations

from dataclasses import dataclass

import h5py

from dvi.errors import ArtifactError


@dataclass(frozen=True)
class Schema:
    """Required root attributes and datasets (paths from the root) of one artifact kind."""

    name: str
    attrs: tuple[str, ...] = ()
    datasets: tuple[str, ...] = ()
    description: str = ""


SAMPLES = "dvi.samples/1"
MODEL = "dvi.model/1"
EMBEDDING = "dvi.embedding/1"
GRAPH = "dvi.graph/1"
SCENARIOS = "dvi.scenarios/2"
#: The older scenarios layout, still read: every obstacle a sphere given by `obstacle_radius` (NaN = empty).
SCENARIOS_V1 = "dvi.scenarios/1"
TRACKS = "dvi.tracks/1"
PLAN = "dvi.plan/1"
EVALUATION = "dvi.evaluation/1"

#: The camera's attributes of a scenarios file (`dvi.data.camera` has their values for generated tasks).
CAMERA_ATTRS = (
    "camera_pose",
    "camera_intrinsics",
    "camera_resolution",
    "camera_rate",
    "camera_latency",
    "pixel_noise",
    "depth_noise",
)
#: The required root attributes and datasets of a `dvi.scenarios/2` file (`task_name` is optional).
SCENARIO_ATTRS = ("gravity", "ball_radius", "ball_drag", "catch_radius", "goal_tolerance", *CAMERA_ATTRS)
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
#: Those of a `dvi.scenarios/1` file: no joint goals, spheres only.
SCENARIO_ATTRS_V1 = tuple(a for a in SCENARIO_ATTRS if a != "goal_tolerance")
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

SCHEMAS: dict[str, Schema] = {
    s.name: s
    for s in (
        Schema(SAMPLES, ("columns", "obstacle_radius", "seed"), ("samples",), "18-D PyBullet samples"),
        Schema(MODEL, ("model_config",), ("weights",), "D-VAE / VAE weights and config"),
        Schema(EMBEDDING, ("latent_dim",), ("z", "collision"), "latent codes of every sample"),
        Schema(GRAPH, (), ("indptr", "indices", "weights"), "latent graph (CSR) + node data"),
        Schema(SCENARIOS, SCENARIO_ATTRS, SCENARIO_DATASETS, "benchmark tasks"),
        Schema(SCENARIOS_V1, SCENARIO_ATTRS_V1, SCENARIO_DATASETS_V1, "benchmark tasks, spheres only (still read)"),
        Schema(TRACKS, ("lookahead",), ("estimators",), "ball estimates per estimator"),
        Schema(PLAN, ("success", "plan_ms"), (), "planned joint-space paths"),
        Schema(EVALUATION, ("scenarios", "scenarios_sha256"), ("methods",), "closed-loop episodes"),
    )
}


def validate(f: h5py.File, schema: str, where: str = "") -> None:
    """Raise `ArtifactError` naming the first required attribute or dataset `f` lacks."""
    spec = SCHEMAS.get(schema)
    where = where or f.filename
    if spec is None:
        raise ArtifactError(f"{where}: unknown schema {schema!r}; known: {', '.join(sorted(SCHEMAS))}")
    for a in spec.attrs:
        if a not in f.attrs:
            raise ArtifactError(f"{where} ({schema}) lacks the attribute {a!r}")
    for d in spec.datasets:
        if d not in f:
            raise ArtifactError(f"{where} ({schema}) lacks the dataset {d!r}")
