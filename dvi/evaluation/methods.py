"""The methods `dvi evaluate` compares: a planner and an estimator under one name.

`METHODS` is the one registry of method names: each entry says which planner a name builds, which graph
file it needs and how the CLI's help and error messages describe it; `parse_method` reads a name against
it, and `evaluate`, the report and `dvi evaluate --help` all ask the registry, never the name's spelling.

Grammar: `<base>` or, for a base that takes a dimension (`dvae`), `<base>-<D>`; then optionally
`+<estimator>` (one of `dvi.tracking.estimators.ESTIMATORS`, default `+ekf`). Case and surrounding blanks
are ignored.

Graph files: `dvae` uses `--graph`; the others come from `--graphs DIR` (`graph-vae.h5`,
`graph-ambient.h5`, `graph-dvae-<D>.h5`) or `--extra-graph NAME=PATH`. A graph whose recorded
model file is missing is refused.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from dvi.errors import ArtifactError, InputError
from dvi.tracking.estimators import ESTIMATORS, PARAMETER_SOURCE, estimator_parameters

DEFAULT_ESTIMATOR = "ekf"


@dataclass(frozen=True)
class Method:
    """One registry entry: a base name and the planner it builds."""

    base: str  # "dvae", "rrt", ...
    kind: str  # "graph" | "ompl" | "ompl-st" | "direct"
    label: str  # what it is, for docs and --help
    build: Callable[..., object]  # (spec, graphs, settings) -> Planner
    takes_dim: bool = False  # "<base>-<D>" names a graph of latent dimension D
    dim: int | None = None  # the graph's dimension when fixed by the method (ambient: R^18)
    budget_s: float | None = None  # default wall-clock budget per call (OMPL), s


@dataclass(frozen=True)
class MethodSpec:
    """A parsed method name: its registry entry, latent dimension (for `<base>-<D>`), estimator."""

    name: str  # as given, normalised, e.g. "dvae-3+oracle"
    base: str  # a key of METHODS
    latent_dim: int | None  # D of "dvae-<D>"
    estimator: str

    @property
    def method(self) -> Method:
        return METHODS[self.base]

    @property
    def kind(self) -> str:
        return self.method.kind

    @property
    def stem(self) -> str:
        """The planner's name without the estimator: 'dvae-3+oracle' -> 'dvae-3'."""
        return self.base if self.latent_dim is None else f"{self.base}-{self.latent_dim}"

    @property
    def dim(self) -> int | None:
        """Dimension of the space the planner's graph lives in, when the name fixes it (dvae-3: 3,
        ambient: 18); None otherwise (dvae: the graph file says; non-graph methods)."""
        return self.latent_dim if self.latent_dim is not None else self.method.dim

    @property
    def graph_key(self) -> str | None:
        """Name of the graph this method needs ("dvae", "vae", "ambient", "dvae-3"), None for non-graph methods."""
        return self.stem if self.kind == "graph" else None


#: A clock: s, read by every budget of a planner and the loop.
Clock = Callable[[], float]


def _graph_planner(spec: MethodSpec, graphs: dict[str, Path], settings: PlannerSettings, clock: Clock):
    # imported here: the planners load numba kernels and OMPL, which the CLI's --help need not
    from dvi.planners.latent import LatentGraphOptions, LatentGraphPlanner
    from dvi.planners.spacetime import SpaceTimeGraphPlanner

    # The space-time planner sets the routes' margins and sweeps; it times them among the moving obstacles.
    opts = LatentGraphOptions(
        margin=0.0, sweep_s=0.0, edge_cost=settings.graph_edge_cost, time_budget_s=settings.graph_budget_s
    )
    graph = LatentGraphPlanner.from_file(graphs[spec.graph_key], opts, name=spec.base, clock=clock)
    return SpaceTimeGraphPlanner(graph, clock=clock)


def _ompl_planner(spec: MethodSpec, graphs: dict[str, Path], settings: PlannerSettings, clock: Clock):
    # imported here: the planners load numba kernels and OMPL, which the CLI's --help need not
    from dvi.planners.ompl_planners import OmplOptions, OmplPlanner

    return OmplPlanner(
        OmplOptions(algorithm=spec.base, time_budget_s=ompl_budget(spec, settings), margin=0.0, seed=settings.seed),
        clock=clock,
    )


def _ompl_spacetime_planner(spec: MethodSpec, graphs: dict[str, Path], settings: PlannerSettings, clock: Clock):
    # imported here: the planners load numba kernels and OMPL, which the CLI's --help need not
    from dvi.planners.ompl_planners import OmplOptions
    from dvi.planners.ompl_spacetime import OmplSpaceTimeOptions, OmplSpaceTimePlanner

    return OmplSpaceTimePlanner(
        OmplSpaceTimeOptions(
            ompl=OmplOptions(
                algorithm="rrtconnect", time_budget_s=ompl_budget(spec, settings), margin=0.0, seed=settings.seed
            )
        ),
        clock=clock,
    )


def _direct_planner(spec: MethodSpec, graphs: dict[str, Path], settings: PlannerSettings, clock: Clock):
    # imported here: the planners load numba kernels and OMPL, which the CLI's --help need not
    from dvi.planners.direct import DirectPlanner

    return DirectPlanner(clock)


#: Every method name `dvi evaluate` accepts, in the order help and errors list them. The OMPL budgets
#: (`budget_s`, s per call) maximise closed-loop catches of dev throws (`benchmarks/tune.py --tuners
#: rrt,rrtstar,rrtconnect,bitstar`); rrtconnect-st is not tuned (0.5 s).
METHODS: dict[str, Method] = {
    m.base: m
    for m in (
        Method("dvae", "graph", "D-VAE latent graph (ours)", _graph_planner, takes_dim=True),
        Method("vae", "graph", "plain-VAE latent graph (DAMON-like)", _graph_planner),
        Method("ambient", "graph", "graph in the 18-D sample space", _graph_planner, dim=18),
        Method("rrt", "ompl", "OMPL RRT, replanning", _ompl_planner, budget_s=0.05),
        Method("rrtstar", "ompl", "OMPL RRT*, replanning", _ompl_planner, budget_s=0.05),
        Method("rrtconnect", "ompl", "OMPL RRTConnect, replanning", _ompl_planner, budget_s=0.05),
        Method("bitstar", "ompl", "OMPL BIT*, replanning", _ompl_planner, budget_s=0.05),
        Method("rrtconnect-st", "ompl-st", "OMPL RRTConnect in space-time", _ompl_spacetime_planner, budget_s=0.5),
        Method("direct", "direct", "IK + one straight joint-space line, blind to obstacles", _direct_planner),
    )
}
#: Per-call wall-clock budget (s) of each OMPL method when `--ompl-budget` is not given (from METHODS).
OMPL_BUDGETS = {b: m.budget_s for b, m in METHODS.items() if m.budget_s is not None}


def names(kind: str | None = None) -> list[str]:
    """The method names of the registry (of one planner kind), '<base>-<D>' standing for a dimension."""
    return [n for b, m in METHODS.items() if kind in (None, m.kind) for n in ((b, f"{b}-<D>") if m.takes_dim else (b,))]


def valid_names() -> str:
    """The list shown when a name is unknown."""
    return f"{', '.join(names())}; each optionally +{'|+'.join(ESTIMATORS)} (default +{DEFAULT_ESTIMATOR})"


def methods_help() -> str:
    """The `--methods` help text of `dvi evaluate`."""
    return f"Comma-separated methods: {valid_names()}."


def parse_method(name: str) -> MethodSpec:
    """'dvae-3+oracle' -> MethodSpec; an unknown name raises InputError listing the valid ones."""
    text = name.strip().lower()
    stem, plus, est = text.partition("+")
    unknown = InputError(f"unknown method {name!r}; valid: {valid_names()}")
    if plus and not est:
        raise unknown
    base, dim = stem, None
    if base not in METHODS:
        head, _, tail = stem.rpartition("-")
        if not (tail.isascii() and tail.isdigit() and head in METHODS and METHODS[head].takes_dim):
            raise unknown
        base, dim = head, int(tail)
    est = est or DEFAULT_ESTIMATOR
    if est not in ESTIMATORS:
        raise InputError(f"unknown estimator {est!r} in method {name!r}; valid: {', '.join(ESTIMATORS)}")
    if dim is not None and dim < 1:
        raise InputError(f"latent dimension must be >= 1 in {name!r}")
    return MethodSpec(text, base, dim, est)


def spec_of(name: str) -> MethodSpec | None:
    """The spec of a stored method name, None for a name this registry does not know (older files)."""
    try:
        return parse_method(name)
    except InputError:
        return None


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


def resolve_graphs(
    specs: list[MethodSpec], graph: Path | None, graphs_dir: Path | None, extra: dict[str, Path]
) -> dict[str, Path]:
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
            raise InputError(
                f"method {s.name!r} needs its graph: pass --graphs DIR (with graph-{key}.h5) "
                f"or --extra-graph {key}=PATH"
            )
        if not path.is_file():
            raise ArtifactError(f"graph for method {s.name!r} not found: {path}")
        check_graph_model(path)
        out[key] = path
    return out


def graph_model_path(path: Path) -> Path | None:
    """The model file a graph was built from: its `model` attribute when that is a path, else the `model`
    input recorded in the provenance of the graph or of its embedding; None for an ambient graph."""
    from dvi.data.artifact import read_header
    from dvi.data.schema import EMBEDDING, GRAPH

    attrs, inputs = read_header(path, GRAPH)
    space = str(attrs.get("space", "latent"))
    model = str(attrs.get("model", ""))
    embedding = str(attrs.get("embedding", "")) or inputs.get("embedding", {}).get("path", "")
    recorded = inputs.get("model", {}).get("path", "")
    if space == "ambient":
        return None
    if model.endswith(".h5") or "/" in model:
        return Path(model)
    if recorded:
        return Path(recorded)
    if embedding and Path(embedding).is_file():
        recorded = read_header(embedding, EMBEDDING)[1].get("model", {}).get("path", "")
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
    return float(settings.ompl_budget_s) if settings.ompl_budget_s is not None else float(spec.method.budget_s)


def build_planner(
    spec: MethodSpec, graphs: dict[str, Path], settings: PlannerSettings, clock: Clock = time.perf_counter
):
    """The `Planner` of a method (built in the process that will use it), on `clock` (s; the loop's)."""
    return spec.method.build(spec, graphs, settings, clock)


def method_attrs(spec: MethodSpec, graphs: dict[str, Path], settings: PlannerSettings) -> dict:
    """Attributes describing planner and estimator, stored on /methods/<name>."""
    attrs = {
        "planner": spec.base if spec.kind != "graph" else f"latent-graph:{spec.graph_key}",
        "planner_kind": spec.kind,
        "estimator": spec.estimator,
    }
    if spec.kind == "graph":
        attrs["graph"] = str(graphs[spec.graph_key])
        attrs["edge_cost"] = settings.graph_edge_cost
        attrs["time_budget_s"] = float("nan") if settings.graph_budget_s is None else settings.graph_budget_s
    if spec.method.budget_s is not None:
        attrs["time_budget_s"] = ompl_budget(spec, settings)
        attrs["time_budget_source"] = "--ompl-budget" if settings.ompl_budget_s is not None else "benchmarks/tune.py"
        attrs["seed"] = settings.seed

    for key, value in estimator_parameters(spec.estimator).items():
        attrs[f"estimator_{key}"] = value
    attrs["estimator_source"] = PARAMETER_SOURCE
    return attrs
