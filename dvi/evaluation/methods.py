"""The methods `dvi evaluate` compares: a planner and an estimator under one name.

Names: `dvae` (ours: the D-VAE latent graph), `vae` (a plain-VAE latent graph, DAMON-like),
`ambient` (the same graph built in the 18-D sample space), `dvae-<D>` (D-VAE graphs of other
latent dimensions), the OMPL baselines `rrt`, `rrtstar`, `rrtconnect`, `bitstar` (replanning with
the same collision checker and a wall-clock budget per call), `rrtconnect-st` (OMPL's RRTConnect in
space-time, the peer of the graph methods, which plan in space-time too), and `direct` (IK + one straight
joint-space line, blind to obstacles: a sanity floor). Any of them takes an estimator suffix
`+ekf` (the default), `+ols`, `+poly`, `+bspline` or `+oracle`.

Graph files: `dvae` uses `--graph`; the others come from `--graphs DIR` (`graph-vae.h5`,
`graph-ambient.h5`, `graph-dvae-<D>.h5`) or `--extra-graph NAME=PATH`. A graph whose recorded
model file is missing is refused.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from dvi.errors import ArtifactError, InputError

GRAPH_METHODS = ("dvae", "vae", "ambient")
OMPL_METHODS = ("rrt", "rrtstar", "rrtconnect", "bitstar")
SPACETIME_OMPL_METHODS = ("rrtconnect-st",)
#: Per-call wall-clock budget (s) of each OMPL method when `--ompl-budget` is not given: the budget that
#: maximises closed-loop catches of dev throws (`benchmarks/tune.py --tuners rrt,rrtstar,rrtconnect,bitstar`);
#: rrtconnect-st is not tuned (0.5 s).
OMPL_BUDGETS = {"rrt": 0.1, "rrtstar": 0.05, "rrtconnect": 0.05, "bitstar": 0.05, "rrtconnect-st": 0.5}
OTHER_METHODS = ("direct",)
ESTIMATORS = ("ekf", "ols", "poly", "bspline", "oracle")
DEFAULT_ESTIMATOR = "ekf"

_NAME = re.compile(r"^(?P<base>[a-z]+(?:-st)?)(?:-(?P<dim>\d+))?(?:\+(?P<est>[a-z]+))?$")


def valid_names() -> str:
    """The list shown when a name is unknown."""
    bases = ", ".join((*GRAPH_METHODS, "dvae-<D>", *OMPL_METHODS, *SPACETIME_OMPL_METHODS, *OTHER_METHODS))
    return f"{bases}; each optionally +{'|+'.join(ESTIMATORS)} (default +{DEFAULT_ESTIMATOR})"


@dataclass(frozen=True)
class MethodSpec:
    """A parsed method name: planner family, graph key (for graph methods), estimator."""

    name: str  # as given, e.g. "dvae-3+oracle"
    base: str  # "dvae", "vae", "ambient", "rrt", ..., "direct"
    latent_dim: int | None  # for dvae-<D>
    estimator: str

    @property
    def kind(self) -> str:
        if self.base in GRAPH_METHODS:
            return "graph"
        if self.base in SPACETIME_OMPL_METHODS:
            return "ompl-st"
        return "ompl" if self.base in OMPL_METHODS else self.base

    @property
    def graph_key(self) -> str | None:
        """Name of the graph this method needs ("dvae", "vae", "ambient", "dvae-3"), None for non-graph methods."""
        if self.kind != "graph":
            return None
        return f"dvae-{self.latent_dim}" if self.latent_dim is not None else self.base


def parse_method(name: str) -> MethodSpec:
    """'dvae-3+oracle' -> MethodSpec; an unknown name raises InputError listing the valid ones."""
    text = name.strip().lower()
    m = _NAME.match(text)
    if not m:
        raise InputError(f"unknown method {name!r}; valid: {valid_names()}")
    base, dim, est = m["base"], m["dim"], m["est"] or DEFAULT_ESTIMATOR
    if base not in (*GRAPH_METHODS, *OMPL_METHODS, *SPACETIME_OMPL_METHODS, *OTHER_METHODS) or (
            dim is not None and base != "dvae"):  # fmt: skip
        raise InputError(f"unknown method {name!r}; valid: {valid_names()}")
    if est not in ESTIMATORS:
        raise InputError(f"unknown estimator {est!r} in method {name!r}; valid: {', '.join(ESTIMATORS)}")
    if dim is not None and int(dim) < 1:
        raise InputError(f"latent dimension must be >= 1 in {name!r}")
    return MethodSpec(text, base, int(dim) if dim is not None else None, est)


def parse_methods(text: str) -> list[MethodSpec]:
    names = [p for p in (s.strip() for s in text.split(",")) if p]
    if not names:
        raise InputError(f"--methods is empty; valid: {valid_names()}")
    specs = [parse_method(n) for n in names]
    seen = set()
    for s in specs:
        if s.name in seen:
            raise InputError(f"method {s.name!r} is listed twice")
        seen.add(s.name)
    return specs


@dataclass(frozen=True)
class PlannerSettings:
    """Options of the planners that `evaluate` builds (units s, m)."""

    ompl_budget_s: float | None = None  # wall-clock budget per OMPL call (None: OMPL_BUDGETS per planner)
    graph_budget_s: float | None = None  # wall-clock budget per graph planner call (None: none)
    seed: int = 0
    graph_edge_cost: str = "graph"
    extra: dict = field(default_factory=dict)


def resolve_graphs(specs: list[MethodSpec], graph: Path | None, graphs_dir: Path | None,
                   extra: dict[str, Path]) -> dict[str, Path]:  # fmt: skip
    """graph key -> file for every graph method in `specs`; missing files and missing models are refused."""
    out: dict[str, Path] = {}
    for s in specs:
        key = s.graph_key
        if key is None or key in out:
            continue
        if key in extra:
            path = Path(extra[key])
        elif key == "dvae" and graph is not None:
            path = Path(graph)
        elif graphs_dir is not None:
            path = Path(graphs_dir) / f"graph-{key}.h5"
        elif key == "dvae":
            raise InputError("method 'dvae' needs --graph PATH")
        else:
            raise InputError(f"method {s.name!r} needs its graph: pass --graphs DIR (with graph-{key}.h5) "
                             f"or --extra-graph {key}=PATH")  # fmt: skip
        if not path.is_file():
            raise ArtifactError(f"graph for method {s.name!r} not found: {path}")
        check_graph_model(path)
        out[key] = path
    return out


def _inputs(f) -> dict:
    import json

    try:
        return json.loads(str(f.attrs.get("inputs", "{}")))
    except ValueError:
        return {}


def graph_model_path(path: Path) -> Path | None:
    """The model file a graph was built from: its `model` attribute when that is a path, else the `model`
    input recorded in the provenance of the graph or of its embedding; None for an ambient graph."""
    import h5py

    from dvi.data.schema import GRAPH

    try:
        f = h5py.File(path, "r")
    except OSError:
        raise ArtifactError(f"{path} is not an HDF5 file") from None
    with f:
        schema = str(f.attrs.get("schema", ""))
        if schema != GRAPH:
            raise ArtifactError(f"{path} is not a {GRAPH} file (schema {schema or 'missing'!r})")
        space = str(f.attrs.get("space", "latent"))
        model = str(f.attrs.get("model", ""))
        embedding = str(f.attrs.get("embedding", "")) or _inputs(f).get("embedding", {}).get("path", "")
        recorded = _inputs(f).get("model", {}).get("path", "")
    if space == "ambient":
        return None
    if model.endswith(".h5") or "/" in model:
        return Path(model)
    if recorded:
        return Path(recorded)
    if embedding and Path(embedding).is_file():
        with h5py.File(embedding, "r") as e:
            recorded = _inputs(e).get("model", {}).get("path", "")
        if recorded:
            return Path(recorded)
    if embedding:
        raise ArtifactError(f"graph {path}: its embedding {embedding} is missing, so its model cannot be found")
    raise ArtifactError(f"graph {path} records no model file")


def check_graph_model(path: Path) -> None:
    """Refuse a graph of another schema or whose model file is missing (ambient graphs have none)."""
    model = graph_model_path(Path(path))
    if model is not None and not model.is_file():
        raise ArtifactError(f"the model of graph {path} is missing: {model}")


def ompl_budget(spec: MethodSpec, settings: PlannerSettings) -> float:
    """The per-call budget (s) of an OMPL method: --ompl-budget when given, else its tuned default."""
    return float(settings.ompl_budget_s) if settings.ompl_budget_s is not None else OMPL_BUDGETS[spec.base]


def build_planner(spec: MethodSpec, graphs: dict[str, Path], settings: PlannerSettings):
    """The `Planner` of a method (built in the process that will use it)."""
    if spec.kind == "graph":
        from dvi.planners.latent import LatentGraphOptions, LatentGraphPlanner

        from dvi.planners.spacetime import SpaceTimeGraphPlanner

        # The space-time planner sets the routes' margins and sweeps; it times them among the moving obstacles.
        opts = LatentGraphOptions(margin=0.0, sweep_s=0.0, edge_cost=settings.graph_edge_cost,
                                  time_budget_s=settings.graph_budget_s)  # fmt: skip
        planner = SpaceTimeGraphPlanner(LatentGraphPlanner.from_file(graphs[spec.graph_key], opts, name=spec.base))
    elif spec.kind == "ompl":
        from dvi.planners.ompl_planners import OmplOptions, OmplPlanner

        planner = OmplPlanner(OmplOptions(algorithm=spec.base, time_budget_s=ompl_budget(spec, settings), margin=0.0,
                                          seed=settings.seed))  # fmt: skip
    elif spec.kind == "ompl-st":
        from dvi.planners.ompl_planners import OmplOptions
        from dvi.planners.ompl_spacetime import OmplSpaceTimeOptions, OmplSpaceTimePlanner

        planner = OmplSpaceTimePlanner(OmplSpaceTimeOptions(ompl=OmplOptions(
            algorithm="rrtconnect", time_budget_s=ompl_budget(spec, settings), margin=0.0, seed=settings.seed)))  # fmt: skip
    else:
        from dvi.control.direct import DirectPlanner

        planner = DirectPlanner()
    return planner


def method_attrs(spec: MethodSpec, graphs: dict[str, Path], settings: PlannerSettings) -> dict:
    """Attributes describing planner and estimator, stored on /methods/<name>."""
    attrs = {"planner": spec.base if spec.kind != "graph" else f"latent-graph:{spec.graph_key}",
             "planner_kind": spec.kind, "estimator": spec.estimator}  # fmt: skip
    if spec.kind == "graph":
        attrs["graph"] = str(graphs[spec.graph_key])
        attrs["edge_cost"] = settings.graph_edge_cost
        attrs["time_budget_s"] = float("nan") if settings.graph_budget_s is None else settings.graph_budget_s
    if spec.kind in ("ompl", "ompl-st"):
        attrs["time_budget_s"] = ompl_budget(spec, settings)
        attrs["time_budget_source"] = "--ompl-budget" if settings.ompl_budget_s is not None else "benchmarks/tune.py"
        attrs["seed"] = settings.seed
    from dvi.tracking.estimators import PARAMETER_SOURCE, estimator_parameters

    for key, value in estimator_parameters(spec.estimator).items():
        attrs[f"estimator_{key}"] = value
    attrs["estimator_source"] = PARAMETER_SOURCE
    return attrs
