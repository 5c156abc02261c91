"""The report of an evaluation: `report.md` + PNG figures + one animated GIF, with the paper's numbers beside ours.

`build_report(evaluation_path, out_dir)` reads a `dvi.evaluation/1` file (and the scenarios
and graph files it names) and writes into `out_dir`; `write_report` is the same into a folder that
appears complete or not at all (what `dvi evaluate --report` and `dvi report` call). A report holds:

- success ratio per method on static and flying tasks (the paper's bar chart),
- planning time per method (median, p95 of every call's wall time),
- the embedding-dimension ablation (`dvae-<D>`, `dvae`, `ambient` = R^18),
- the estimator ablation (`<method>+ols|poly|bspline|oracle` beside `+ekf`),
- the latent embedding (copied from `<artifacts>/figures/embedding.png`, else plotted),
- success against task difficulty (throw speed, obstacle speed, number of obstacles),
- one interception in 3-D (the arm at the catch and at each planning call, ball, obstacles),
- the timeline and an animated GIF (`dvi show`'s renderer) of that episode and of a failure of `dvae`,
- the independent re-check agreement and the failure reasons,
- `episodes.csv` and `calls.csv`: the tables every number above is grouped from (`dvi.evaluation.tables`).
"""

from __future__ import annotations

import json
import os
import re
import shutil
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from dvi.control.controller import NO_CHOICE
from dvi.control.truth import target_positions
from dvi.data.artifact import atomic_dir, check_folder_output, read_header
from dvi.data.schema import GRAPH, MethodResult, Scenarios, read_embedding, read_evaluation, read_scenarios
from dvi.errors import ArtifactError, DviError, InputError
from dvi.evaluation.difficulty import difficulty_figure
from dvi.evaluation.episode import episode_from_result, pick_failure, resolve_scenarios
from dvi.evaluation.machines import machines_lines
from dvi.evaluation.methods import DEFAULT_ESTIMATOR, spec_of
from dvi.evaluation.records import FAILURE_CLASSES
from dvi.evaluation.render import (
    RenderOptions,
    arm_points,
    default_still_time,
    interest_points,
    render_frames,
    write_frames,
)
from dvi.evaluation.tables import (
    KINDS,
    calls_frame,
    episodes_frame,
    markdown,
    method_summary,
    success_rates,
)
from dvi.evaluation.tables import write_frames as write_tables
from dvi.evaluation.timeline import timeline_figure
from dvi.planners.base import Route
from dvi.tasks.scenarios import SIDE_FROM_DEG, throw_directions
from dvi.tracking.estimators import describe_parameters
from dvi.world.kinematics import catch_point

#: The paper's numbers (its Table I; README.md, "Results"), by our method names.
PAPER_SUCCESS = {
    "dvae": ("> 95%", "> 94%"),
    "vae": ("> 95% (DAMON)", "~ 80% (DAMON)"),
    "rrt": ("> 80%", "< 70%"),
    "rrtstar": ("> 80%", "< 70%"),
    "rrtconnect": ("> 80% (RRT variants)", "< 70% (RRT variants)"),
    "bitstar": ("> 80% (RRT variants)", "< 70% (RRT variants)"),
}
PAPER_ESTIMATOR = {"ekf": "98.6%", "ols": "15.6%", "poly": "52.3%", "bspline": "71.8%", "oracle": "-"}
PAPER_DIMENSION = {2: ("97.23%", "5.36 s"), 18: ("32.38%", "47.61 s")}


def _pct(x: float) -> str:
    return "-" if not np.isfinite(x) else f"{100 * x:.1f}%"


def _table(header: list[str], rows: list[list[str]]) -> str:
    return markdown(pd.DataFrame(rows, columns=header))


def _is_paper_method(name: str, base: str) -> bool:
    """`name` is the paper's `base` method as the paper ran it (with the default estimator)."""
    spec = spec_of(name)
    return spec is not None and spec.stem == base and spec.estimator == DEFAULT_ESTIMATOR


def _graph_header(r: MethodResult) -> dict:
    """Root attributes of the graph a method used, {} when it used none or the file is gone."""

    g = r.attrs.get("graph")
    return read_header(str(g), GRAPH)[0] if g and Path(str(g)).is_file() else {}


def _graph_dim(r: MethodResult) -> int | None:
    d = _graph_header(r).get("latent_dim")
    return None if d is None else int(d)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def success_figure(episodes: pd.DataFrame, path: Path) -> None:
    """Bars of success per method and kind, from `tables.episodes_frame`."""
    plt = _plt()
    rates = success_rates(episodes)["rate"].unstack("kind")
    names = list(rates.index)
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(5, 1.1 * len(names)), 3.6))
    for off, label in zip((-0.2, 0.2), KINDS):
        ax.bar(x + off, 100 * np.nan_to_num(rates[label].to_numpy(float)), 0.4, label=label)
    ax.set_xticks(x, names, rotation=30, ha="right")
    ax.set_ylabel("success ratio R_s (%)")
    ax.set_ylim(0, 105)
    ax.legend()
    ax.set_title("Success per method (static and flying targets)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def timing_figure(calls: pd.DataFrame, path: Path) -> None:
    """Box plot of the wall time per planning call per method, from `tables.calls_frame`."""
    plt = _plt()
    per = {n: g["plan_ms"].to_numpy(float) for n, g in calls.groupby("method", observed=True)}
    names = list(per)
    fig, ax = plt.subplots(figsize=(max(5, 1.1 * len(names)), 3.6))
    if names:
        ax.boxplot([np.maximum(per[n], 1e-3) for n in names], showfliers=False)
        ax.set_xticks(np.arange(1, len(names) + 1), names, rotation=30, ha="right")
        ax.set_yscale("log")
    ax.set_ylabel("wall time per planning call (ms)")
    ax.set_title("Planning time per call")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def dimension_figure(points: list[tuple[int, str, float, float]], path: Path) -> None:
    plt = _plt()
    points = sorted(points)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 3.2))
    d = [p[0] for p in points]
    a1.plot(d, [100 * p[2] for p in points], "o-")
    a1.set_xlabel("graph dimension D")
    a1.set_ylabel("success (%)")
    a2.plot(d, [p[3] for p in points], "o-")
    a2.set_xlabel("graph dimension D")
    a2.set_ylabel("median plan time (ms)")
    for ax in (a1, a2):
        ax.set_xscale("log", base=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def embedding_figure(results: dict[str, MethodResult], out: Path) -> str:
    """Copy the embed stage's figure if there is one, else plot z[:, :2]; returns a note for the report."""
    for r in results.values():
        g = r.attrs.get("graph")
        if not g or not Path(str(g)).is_file():
            continue
        emb = str(_graph_header(r).get("embedding", ""))
        candidates = [Path(str(g)).parent / "figures" / "embedding.png"]
        if emb:
            candidates += [Path(emb).parent / "figures" / "embedding.png", Path(emb).with_suffix(".png")]
        for c in candidates:
            if c.is_file():
                shutil.copyfile(c, out)
                return f"copied from `{c}`"
        if emb and Path(emb).is_file():
            e = read_embedding(emb)
            plt = _plt()
            fig, ax = plt.subplots(figsize=(4.5, 4))
            n = len(e.z)
            idx = np.random.default_rng(0).choice(n, size=min(n, 20000), replace=False)
            z = e.z[idx]
            y = z[:, 1] if e.latent_dim > 1 else np.zeros(len(z))
            ax.scatter(z[:, 0], y, c=e.collision[idx], s=1, cmap="coolwarm", alpha=0.5)
            ax.set_title(f"latent embedding (D={e.latent_dim}), red = colliding")
            fig.tight_layout()
            fig.savefig(out, dpi=110)
            plt.close(fig)
            return f"plotted from `{emb}`"
    return ""


def _pick_episode(results: dict[str, MethodResult], kind: np.ndarray) -> tuple[str, int] | None:
    """A successful flying episode (with replans, if any) of the first graph method, else of any method."""
    specs = {n: spec_of(n) for n in results}
    order = sorted(
        results,
        key=lambda n: (
            specs[n] is None or specs[n].base != "dvae",
            specs[n] is not None and specs[n].estimator != DEFAULT_ESTIMATOR,
            n,
        ),
    )
    for name in order:
        r = results[name]
        ok = np.flatnonzero(r.success & (kind == 1))
        ok = [i for i in ok if i in r.episodes]
        if ok:
            best = max(ok, key=lambda i: (min(r.replans[i], 6), -i))
            return name, int(best)
    for name in order:
        r = results[name]
        eps = [i for i in r.episodes if len(r.episodes[i][0]) > 1]
        if eps:
            return name, int(eps[0])
    return None


def interception_figure(sc, name: str, r: MethodResult, i: int, path: Path) -> None:
    """3-D view of episode i: the arm at the catch (or the closest approach) and, faded, at each planning
    call; the catch point's path, the ball's true path (or the target) and the obstacles with their paths."""

    plt = _plt()
    ep = episode_from_result(sc, name, r, i)
    t, q = ep.t, ep.q
    ee = catch_point(q)
    pts = interest_points(ep)
    lo, hi = pts.min(axis=0) - 0.05, pts.max(axis=0) + 0.05
    inside = lambda p: np.where(((p >= lo) & (p <= hi)).all(axis=1)[:, None], p, np.nan)  # noqa: E731
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    t_key = default_still_time(ep)
    calls = ep.calls
    timed = np.isfinite(calls.t)
    for n, tk in enumerate(calls.t[timed]):  # the arm at each planning call, faded
        arm = arm_points(ep.q_at(np.array([tk])))[0]
        ax.plot(*arm.T, "-", color="0.45", lw=2, alpha=0.22, label="arm at a planning call" if n == 0 else None)
    arm = arm_points(ep.q_at(np.array([t_key])))[0]
    key = "arm at the catch" if ep.success else "arm at the closest approach"
    ax.plot(*arm.T, "o-", color="0.15", lw=4, ms=4, label=f"{key} ({t_key:.2f} s)")
    ax.plot(*ee.T, "b-", lw=2, label="catch point")
    if int(sc.kind[i]) == 1:
        tb = np.linspace(0, float(sc.time_limit[i]), 300)
        ball = target_positions(sc, i, tb)
        ax.plot(*inside(ball).T, "--", color="goldenrod", lw=1.2, label="ball (truth)")
        ax.scatter(*target_positions(sc, i, np.array([t_key]))[0], color="gold", edgecolors="k", s=60, depthshade=False)
    else:
        ax.scatter(*sc.target[i], c="g", s=40, label="target")
    obstacles = sc.obstacles(i)
    centres = obstacles.centres_at(np.array([0.0, t_key, t[-1]]))
    radii = obstacles.radii
    u, v = np.mgrid[0 : 2 * np.pi : 16j, 0 : np.pi : 8j]
    for m, rad in enumerate(radii):
        c = centres[1, m]
        ax.plot_wireframe(
            c[0] + rad * np.cos(u) * np.sin(v),
            c[1] + rad * np.sin(u) * np.sin(v),
            c[2] + rad * np.cos(v),
            color="r",
            lw=0.4,
        )
        ax.plot(*centres[[0, 2], m].T, "r:", lw=1.2)
    if timed.any():
        cp = catch_point(ep.q_at(calls.t[timed]))
        ax.scatter(*cp.T, c="k", s=12, depthshade=False, label=f"planning calls ({int(timed.sum())})")
    ax.scatter(*ee[-1], c="b", marker="*", s=80, label="end")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(max(0.0, lo[2]), hi[2])
    ax.set_box_aspect(np.maximum(hi - np.array([lo[0], lo[1], max(0.0, lo[2])]), 1e-3))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"{name}, task {i}: {ep.outcome()}", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def episode_gif(sc, r: MethodResult, i: int, path: Path, frames: int = 40, size=(640, 480), name: str = "") -> None:
    """Render episode i with `dvi show`'s renderer (`dvi.evaluation.render`) and save an animated GIF."""

    ep = episode_from_result(sc, name or str(r.attrs.get("planner", "method")), r, i)
    speed = 0.5  # half real time: the throws last under a second
    times = np.linspace(0.0, ep.duration, max(2, frames))
    fps = (len(times) - 1) / max(ep.duration / speed, 1e-3)
    opts = RenderOptions(width=int(size[0]), height=int(size[1]), fps=min(max(fps, 1.0), 50.0), speed=speed)
    write_frames(render_frames(ep, opts, times=times), path, ".gif", opts.fps, opts.hold_s)


#: Plan routes tabulated, in this order.
ROUTES = tuple(Route)


def _cell(rate: float, n: int, more: str = "") -> str:
    """'75.0% (n=4)', '-' for no task run."""
    return f"{_pct(rate)} (n={n}{more})" if n else "-"


def failure_class_section(episodes: pd.DataFrame) -> list[str]:
    """Markdown lines: per method and task kind, the failed episodes by `dvi.evaluation.records.FAILURE_CLASSES`."""

    e = episodes[episodes["run"] & episodes["failure_class"].notna()]
    failed = e[~e["success"]]
    counts = pd.crosstab([failed["method"], failed["kind"]], failed["failure_class"].astype(str))
    counts = counts.reindex(
        columns=list(FAILURE_CLASSES) + [c for c in counts.columns if c not in FAILURE_CLASSES], fill_value=0
    )
    keys = e.groupby(["method", "kind"], observed=True).size().index  # the (method, kind) pairs that were run
    counts = counts.reindex(keys, fill_value=0)
    if counts.empty:
        return []
    table = pd.DataFrame(
        {"method": keys.get_level_values(0), "kind": keys.get_level_values(1), "failed": counts.sum(axis=1).to_numpy()}
    )
    for c in FAILURE_CLASSES:
        table[c] = counts[c].to_numpy()
    table["other"] = counts.drop(columns=list(FAILURE_CLASSES)).sum(axis=1).to_numpy(int)
    return [
        "## Why episodes failed",
        "",
        "Failed episodes by class (`dvi.evaluation.records.failure_class`): a hit is 'standing' when no joint "
        "moved faster than 0.05 rad/s at the contact and 'evading' during an escape; a miss is 'goal occupied' "
        "when the last failed planning call found the goal configuration occupied, 'no path' when no call to "
        "the goal ever succeeded, else 'too slow'.",
        "",
        markdown(table),
        "",
    ]


def _rates_with_hits(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per (method, kind) of the tasks run: `rate`, `n` and `hit` (episodes with a robot-obstacle contact)."""
    rates = success_rates(episodes)
    run = episodes[episodes["run"]]
    rates["hit"] = run.groupby(["method", "kind"], observed=False)["collided"].sum().astype(int)
    return rates


def beside_section(episodes: pd.DataFrame, other_path, label: str, other_label: str) -> list[str]:
    """Markdown lines: success per method on these tasks and on another evaluation's, side by side."""
    other_attrs, other = read_evaluation(other_path, with_episodes=False)
    other_kind = np.asarray(read_scenarios(_scenarios_of(Path(other_path), other_attrs)).kind)
    ours, theirs = _rates_with_hits(episodes), _rates_with_hits(episodes_frame(other, other_kind))
    rows = []
    for name in episodes["method"].cat.categories:
        cells = [name]
        for table in (ours, theirs):
            for k in KINDS:
                if (name, k) not in table.index:
                    cells.append("-")
                    continue
                row = table.loc[(name, k)]
                cells.append(_cell(row["rate"], int(row["n"]), f", {int(row['hit'])} hit"))
        rows.append(cells)
    return [
        f"## {label.capitalize()} and {other_label} tasks side by side",
        "",
        f"This evaluation ({label}) and `{other_path}` ({other_label}); success, task count and episodes with a "
        "robot-obstacle contact.",
        "",
        _table(
            ["method", f"static ({label})", f"flying ({label})", f"static ({other_label})", f"flying ({other_label})"],
            rows,
        ),
        "",
    ]


def ceiling_solved(ceiling_path, n_tasks: int, scenarios_sha256: str) -> np.ndarray:
    """(n_tasks,) bool: the tasks that the labels of `benchmarks/ceiling.py` in `ceiling_path` call solved
    (False past its last label); `ArtifactError` when the file is no such labels or labels other scenarios."""

    try:
        labels = json.loads(Path(ceiling_path).read_text())
        solved = np.asarray(labels["solved"], bool)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ArtifactError(f"{ceiling_path} is not a ceiling file of benchmarks/ceiling.py ({exc})") from None
    if labels.get("scenarios_sha256") != scenarios_sha256:
        raise ArtifactError(f"{ceiling_path} labels other tasks than this evaluation's (scenario hash differs)")
    full = np.zeros(n_tasks, bool)
    full[: len(solved)] = solved[:n_tasks]
    return full


def direction_section(episodes: pd.DataFrame, directions: np.ndarray, solved: np.ndarray | None) -> list[str]:
    """Markdown lines: success per method on the throws from the front and from the side (`throw_directions`
    (N,) per task), over all of them and (with `solved` (N,) bool) over those the ceiling solves; none
    unless both directions occur."""
    found = set(directions[directions != ""])
    if found != {"front", "side"}:
        return []
    columns = [(f"{d} (all)", directions == d) for d in ("front", "side")]
    if solved is not None:
        columns += [(f"{d} (ceiling solves)", (directions == d) & solved) for d in ("front", "side")]
    rates = [success_rates(episodes, pd.Series(mask[episodes["task"]], episodes.index)) for _, mask in columns]
    rows = [
        [name, *[_cell(r.at[(name, "flying"), "rate"], int(r.at[(name, "flying"), "n"])) for r in rates]]
        for name in episodes["method"].cat.categories
    ]
    header = ["method"] + [label for label, _ in columns]
    return [
        "## Throws from the front and from the side",
        "",
        f"Success on the throws released within {SIDE_FROM_DEG:g} degrees of the +x axis (seen from the base) "
        "and on those from farther round (`dvi.tasks.scenarios.throw_directions`). How well the camera sees "
        "a throw depends on its direction: its depth, the noisiest of its three measurements, may run along "
        "the flight or across it.",
        "",
        _table(header, rows),
        "",
    ]


def ceiling_section(episodes: pd.DataFrame, kind: np.ndarray, ceiling_path, full: np.ndarray) -> list[str]:
    """Markdown lines: success per method over all tasks and over those `benchmarks/ceiling.py` solves
    (`full` (N,) bool, from `ceiling_solved` of the file `ceiling_path`)."""
    every, within = success_rates(episodes), success_rates(episodes, pd.Series(full[episodes["task"]], episodes.index))
    rows = [
        [name, *[_cell(t.at[(name, k), "rate"], int(t.at[(name, k), "n"])) for k in KINDS for t in (every, within)]]
        for name in episodes["method"].cat.categories
    ]
    return [
        "## Against what is possible",
        "",
        f"`{ceiling_path}` (`benchmarks/ceiling.py`: the true ball, unlimited planning time, every route the "
        "space-time planner knows, from rest when the arm can first act; a lower bound of what is possible) "
        f"solves {int((full & (kind == 0)).sum())} of {int((kind == 0).sum())} static and "
        f"{int((full & (kind == 1)).sum())} of {int((kind == 1).sum())} flying tasks. The closed loop can do "
        "better than it (it replans as the obstacles move, keeps momentum, and catches on the way).",
        "",
        _table(["method", "static (all)", "static (ceiling solves)", "flying (all)", "flying (ceiling solves)"], rows),
        "",
    ]


def routes_table(calls: pd.DataFrame) -> pd.DataFrame:
    """Per method with recorded routes: calls, successful calls per `ROUTES` entry, other successes, a throw's
    choices that found no point to plan for (`NO_CHOICE`), other failures."""
    c = calls[calls["route"].notna()]
    ok = c["success"].fillna(False).astype(bool)
    by = c.groupby("method", observed=True)
    out = pd.DataFrame({"calls": by.size()})
    answered = pd.crosstab(c.loc[ok, "method"], c.loc[ok, "route"]).reindex(out.index, fill_value=0)
    for how in ROUTES:
        out[str(how)] = answered.get(str(how), 0)
    out["other"] = answered.sum(axis=1) - out[[str(h) for h in ROUTES]].sum(axis=1)
    nothing = ~ok & (c["route"] == NO_CHOICE)
    out["no point to plan for"] = nothing.groupby(c["method"], observed=True).sum()
    out["failed"] = (~ok & ~nothing).groupby(c["method"], observed=True).sum()
    return out.astype(int).reset_index()


@dataclass(frozen=True)
class ReportConfig:
    """What a report shows beyond its evaluation: GIFs (`gif`), another evaluation's success beside this one's
    (`beside`, with the two task sets' names `label` and `beside_label`), success over the tasks a ceiling
    file of `benchmarks/ceiling.py` solves (`ceiling`); `scenarios` overrides the path the evaluation names."""

    gif: bool = True
    beside: Path | None = None
    label: str = "blocking"
    beside_label: str = "easy"
    ceiling: Path | None = None
    scenarios: Path | None = None


def _scenarios_of(evaluation: Path, attrs: dict, override: Path | None = None) -> Path:
    """The scenarios file an evaluation was made from (`override`, else the path it names; same SHA-256)."""
    return resolve_scenarios(
        evaluation, str(attrs.get("scenarios", "")), override, str(attrs.get("scenarios_sha256", ""))
    )


@dataclass(frozen=True)
class ReportInputs:
    """What every section of a report is made from: the evaluation read once, its tables, where figures go."""

    evaluation_path: Path
    out_dir: Path
    config: ReportConfig
    attrs: dict
    results: dict[str, MethodResult]
    sc: Scenarios
    kind: np.ndarray  # (S,) scenario kinds
    episodes: pd.DataFrame  # dvi.evaluation.tables.episodes_frame
    calls: pd.DataFrame  # dvi.evaluation.tables.calls_frame
    summary: pd.DataFrame  # dvi.evaluation.tables.method_summary


def read_report_inputs(evaluation_path, out_dir, config: ReportConfig = ReportConfig()) -> ReportInputs:
    """The evaluation, its scenarios and its tables, for the sections of `build_report`."""
    attrs, results = read_evaluation(evaluation_path)
    override = Path(config.scenarios) if config.scenarios is not None else None
    sc = read_scenarios(_scenarios_of(Path(evaluation_path), attrs, override))
    kind = np.asarray(sc.kind)
    episodes, calls = episodes_frame(results, kind), calls_frame(results)
    return ReportInputs(
        evaluation_path,
        Path(out_dir),
        config,
        attrs,
        results,
        sc,
        kind,
        episodes,
        calls,
        method_summary(episodes, calls),
    )


def _leaves(options: dict) -> dict:
    """The control options of a stored config by leaf name (grouped as `ControlOptions` is, or flat as older
    files stored them)."""
    out = {}
    for key, value in options.items():
        out.update(_leaves(value) if isinstance(value, dict) else {key: value})
    return out


def header_section(x: ReportInputs) -> list[str]:
    """Title, the evaluation and scenarios files, and the control loop's main thresholds."""
    kind, attrs = x.kind, x.attrs
    lines = [
        "# dvi evaluation report",
        "",
        f"Evaluation `{x.evaluation_path}`; scenarios `{attrs['scenarios']}` "
        f"({int((kind == 0).sum())} static, {int((kind == 1).sum())} flying tasks).",
    ]
    cfg = json.loads(str(attrs.get("config", "{}")) or "{}")
    ctl = _leaves(cfg.get("control", {}))
    if ctl:
        lines.append(
            f"Control loop: dt = {ctl.get('dt', 0):.5f} s, lambda_obs = {ctl.get('lambda_obs')} m, "
            f"lambda_obj = {ctl.get('lambda_obj')} m; planning time is real wall time "
            f"(workers: {cfg.get('workers', 1)})."
        )
    lines.append("")
    return lines


def comparison_sections(x: ReportInputs) -> list[str]:
    """The sets side by side (--beside), against the ceiling (--ceiling), and throws by direction."""
    lines = []
    if x.config.beside is not None:
        lines += beside_section(x.episodes, x.config.beside, x.config.label, x.config.beside_label)
    solved = None
    if x.config.ceiling is not None:
        solved = ceiling_solved(x.config.ceiling, len(x.kind), str(x.attrs.get("scenarios_sha256", "")))
        lines += ceiling_section(x.episodes, x.kind, x.config.ceiling, solved)
    lines += direction_section(x.episodes, throw_directions(x.sc), solved)
    return lines


def success_section(x: ReportInputs) -> list[str]:
    """Success ratio per method and kind beside the paper's (writes success.png)."""
    success_figure(x.episodes, x.out_dir / "success.png")
    rows = []
    for name, row in x.summary.iterrows():
        spec = spec_of(name)
        paper = ("-", "-")
        if spec is not None and spec.estimator == DEFAULT_ESTIMATOR:
            paper = PAPER_SUCCESS.get(spec.stem, paper)
        rows.append(
            [
                name,
                f"{_pct(row['static_success'])} (n={int(row['static_n'])})",
                paper[0],
                f"{_pct(row['flying_success'])} (n={int(row['flying_n'])})",
                paper[1],
            ]
        )
    return [
        "## Success ratio per method",
        "",
        _table(["method", "static (ours)", "static (paper)", "flying (ours)", "flying (paper)"], rows),
        "",
        "![success](success.png)",
        "",
    ]


def difficulty_section(x: ReportInputs) -> list[str]:
    """Success against throw speed, obstacle speed and obstacle count (writes difficulty.png)."""

    difficulty_figure(x.results, x.sc, x.out_dir / "difficulty.png")
    return [
        "## Success against task difficulty",
        "",
        "Success ratio per bin of throw speed, fastest obstacle "
        "speed and number of obstacles (n = tasks in the bin), one line per method.",
        "",
        "![difficulty](difficulty.png)",
        "",
    ]


def planning_time_section(x: ReportInputs) -> list[str]:
    """Planning calls' median / p95 wall time per method (writes planning_time.png)."""
    timing_figure(x.calls, x.out_dir / "planning_time.png")
    fmt = lambda v, spec=".2f": "-" if pd.isna(v) else f"{v:{spec}}"  # noqa: E731
    rows = [
        [
            name,
            int(row["calls"]),
            fmt(row["plan_ms_median"]),
            fmt(row["plan_ms_p95"]),
            fmt(row["replans_mean"], ".1f"),
            fmt(row["catch_time_median_s"]),
            "lowest of all (no number)" if _is_paper_method(name, "dvae") else "-",
        ]
        for name, row in x.summary.iterrows()
    ]
    return [
        "## Planning time",
        "",
        "Wall time of every planning call (ms); the arm kept moving meanwhile.",
        "",
        _table(
            ["method", "calls", "median ms", "p95 ms", "calls/episode", "median task time s (successes)", "paper"], rows
        ),
        "",
        "![planning time](planning_time.png)",
        "",
    ]


def routes_section(x: ReportInputs) -> list[str]:
    """What answered the planning calls (none when no call succeeded)."""
    routes = routes_table(x.calls)
    if not len(routes):
        return []
    return [
        "## How the plans were found",
        "",
        "Successful planning calls by what answered them (`dvi.planners.base.Route`): the straight "
        "joint-space segment free as it is; the straight segment after a wait for the moving obstacles "
        "to pass; the straight segment (timed, with waits) to another IK solution of the goal point; "
        "the control loop's own timed straight segment (OMPL methods); two straight segments "
        "through one graph node, timed among the moving obstacles (space-time detour); a graph route "
        "timed among them (space-time search); the planner's own search among the obstacles "
        "as handed over (OMPL, frozen and swept); an escape from an approaching obstacle (evasion). "
        "A throw's choice that found no point to plan for (the arm kept its motion) is a call too.",
        "",
        markdown(routes),
        "",
    ]


def dimension_section(x: ReportInputs) -> list[str]:
    """Success and planning time by the graph's dimension (writes dimension.png when there are any)."""
    # The graph's dimension from the name (dvae-3, ambient), else from the graph file.
    episodes, results = x.episodes, x.results
    every = episodes[episodes["run"]].groupby("method", observed=False)["success"].mean().astype(float)
    points = []
    for name, row in x.summary.iterrows():
        spec = spec_of(name)
        if spec is None or spec.estimator != DEFAULT_ESTIMATOR:
            continue
        d = spec.dim if spec.dim is not None else (_graph_dim(results[name]) or 2) if spec.method.takes_dim else None
        if d is None:
            continue
        points.append((d, name, float(every[name]), float(row["plan_ms_median"])))
    lines = ["## Embedding dimension ablation", ""]
    if not points:
        return lines + ["(no dvae-<D> / ambient methods in this evaluation)", ""]
    dimension_figure(points, x.out_dir / "dimension.png")
    rows = [
        [
            d,
            name,
            _pct(rate),
            f"{ms:.2f}",
            PAPER_DIMENSION.get(d, ("-", "-"))[0],
            PAPER_DIMENSION.get(d, ("-", "-"))[1],
        ]
        for d, name, rate, ms in sorted(points)
    ]
    return lines + [
        "Success over all tasks and median planning time per call, by the graph's dimension "
        "(18 = the ambient graph). The paper's time is its experiment time T, not a per-call time.",
        "",
        _table(["D", "method", "success (ours)", "median plan ms (ours)", "success (paper)", "time (paper)"], rows),
        "",
        "![dimension](dimension.png)",
        "",
    ]


def estimator_section(x: ReportInputs) -> list[str]:
    """Flying success of each planner run with more than one estimator, with the estimators' parameters."""
    summary, episodes = x.summary, x.episodes
    per = summary.assign(
        planner=episodes.groupby("method", observed=False)["planner"].first(),
        estimator=[(s.estimator if s else DEFAULT_ESTIMATOR) for s in map(spec_of, summary.index)],
    )
    per = per.reset_index().drop_duplicates(["planner", "estimator"], keep="last")
    per = per[per.groupby("planner")["estimator"].transform("size") >= 2]
    rows = []
    for planner in dict.fromkeys(per["planner"]):  # in the evaluation's order
        for _, row in per[per["planner"] == planner].iterrows():
            r = x.results[row["method"]]
            params = {
                k[len("estimator_") :]: v
                for k, v in r.attrs.items()
                if k.startswith("estimator_") and k != "estimator_source"
            }
            rows.append(
                [
                    planner,
                    row["estimator"],
                    f"{_pct(row['flying_success'])} (n={int(row['flying_n'])})",
                    PAPER_ESTIMATOR.get(row["estimator"], "-"),
                    describe_parameters(params) if params else "-",
                ]
            )
    lines = ["## Estimator ablation (flying tasks)", ""]
    if not rows:
        return lines + ["(no method was run with more than one estimator)", ""]
    return lines + [
        "Each estimator's parameters as run (defaults from `benchmarks/tune.py` on dev throws; docs/tracking.md).",
        "",
        _table(["planner", "estimator", "success (ours)", "success (paper)", "parameters"], rows),
        "",
    ]


def embedding_section(x: ReportInputs) -> list[str]:
    """The latent embedding figure (copied or plotted), when there is one."""
    note = embedding_figure(x.results, x.out_dir / "embedding.png")
    lines = ["## Latent embedding", ""]
    return lines + (
        [f"![embedding](embedding.png) ({note})", ""] if note else ["(no embedding figure or file found)", ""]
    )


def episode_section(x: ReportInputs) -> list[str]:
    """One interception in 3-D, its timeline and that of a failure of `dvae` (and their GIFs with --gif)."""

    results, kind, sc, out_dir = x.results, x.kind, x.sc, x.out_dir
    pick = _pick_episode(results, kind)
    lines = ["## One episode", ""]
    if pick is None:
        return lines + ["(no episode recorded)", ""]
    name, i = pick
    interception_figure(sc, name, results[name], i, out_dir / "interception.png")
    lines += [
        f"Method `{name}`, task {i} ({'flying' if kind[i] == 1 else 'static'}): "
        f"{'success' if results[name].success[i] else 'failure'}, {results[name].replans[i]} planning calls.",
        "",
        "![interception](interception.png)",
        "",
    ]
    shown = [(name, i, "")]
    fail = pick_failure(results["dvae"], kind) if "dvae" in results else None
    shown += [("dvae", fail, "-failure")] if fail is not None else []
    for gname, gi, tag in shown:
        ep = episode_from_result(sc, gname, results[gname], gi)
        timeline_figure(ep, out_dir / f"timeline{tag}.png")
        lines += [
            f"`{gname}`, task {gi} ({'flying' if ep.flying else 'static'}): {ep.outcome()} "
            f"(`dvi show -e {x.evaluation_path} -m {gname} -t {gi}`).",
            "",
            f"![timeline](timeline{tag}.png)",
            "",
        ]
        if x.config.gif:
            try:
                episode_gif(sc, results[gname], gi, out_dir / f"episode{tag}.gif", name=gname)
                lines += [f"![episode](episode{tag}.gif)", ""]
            except Exception as exc:  # the report stands without its animation
                lines += [f"(GIF not rendered: {type(exc).__name__}: {exc})", ""]
    return lines


def machines_section(x: ReportInputs) -> list[str]:
    """Where the episodes ran (`dvi.evaluation.machines`)."""

    return ["## Where the episodes ran", "", *machines_lines(x.results), ""]


def recheck_section(x: ReportInputs) -> list[str]:
    """The judge's successes, those the independent re-check confirms, and the recorded ones."""
    rows = [
        [name, int(row["judged_successes"]), int(row["recheck_agree"]), int(row["successes"])]
        for name, row in x.summary.iterrows()
    ]
    return [
        "## Independent re-check",
        "",
        "Every success of the loop's judge re-checked from the stored t, q and "
        "the scenario alone (`dvi.evaluation.recheck`); only confirmed ones count as successes.",
        "",
        _table(["method", "successes (judge)", "confirmed by re-check", "recorded successes"], rows),
        "",
    ]


def failure_reasons_section(episodes: pd.DataFrame) -> list[str]:
    """Per method, its five most common failure reasons (numbers replaced by '#')."""
    lines = ["## Failure reasons", ""]
    failed = episodes[episodes["run"] & ~episodes["success"] & episodes["failure_reason"].notna()]
    for name, g in failed.groupby("method", observed=True):
        fails = Counter(re.sub(r"[-\d.]+", "#", s) for s in g["failure_reason"].astype(str))  # numbers vary
        if fails:
            lines.append(f"- `{name}`: " + "; ".join(f"{k} x{v}" for k, v in fails.most_common(5)))
    lines.append("")
    return lines


def build_report(evaluation_path, out_dir, config: ReportConfig = ReportConfig()) -> Path:
    """Write report.md, its figures, episodes.csv and calls.csv into out_dir, with what `config` adds;
    returns the report's path."""
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    x = read_report_inputs(evaluation_path, out_dir, config)
    write_tables(x.results, x.kind, x.out_dir)
    lines = [
        *header_section(x),
        *comparison_sections(x),
        *success_section(x),
        *difficulty_section(x),
        *planning_time_section(x),
        *routes_section(x),
        *dimension_section(x),
        *estimator_section(x),
        *embedding_section(x),
        *episode_section(x),
        *machines_section(x),
        *recheck_section(x),
        *failure_class_section(x.episodes),
        *failure_reasons_section(x.episodes),
    ]
    path = x.out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path


# --------------------------------------------------------------------------- a report folder, whole or not at all

#: What a report folder may hold; `--force` replaces only a folder like that, never one with other files.
REPORT_SUFFIXES = (".md", ".png", ".gif", ".svg", ".csv", ".json", ".html")


def check_report_inputs(config: ReportConfig) -> None:
    """Refuse a missing --beside, --ceiling or --scenarios file before anything runs (one line each)."""
    for flag, path in (("--beside", config.beside), ("--ceiling", config.ceiling), ("--scenarios", config.scenarios)):
        if path is not None and not Path(path).is_file():
            raise InputError(f"{flag} file not found: {path}")


def check_report_folder(folder: Path, force: bool, keep_out: dict[str, Path], what: str = "--report") -> None:
    """Refuse a report folder (`what` names its option) that would hold one of `keep_out` (option -> path:
    the inputs and other outputs), that holds files a report does not make, or that exists without `force`."""

    check_folder_output(folder, force, what=what)
    root = os.path.abspath(folder)
    for name, p in keep_out.items():
        if os.path.commonpath([root, os.path.abspath(p)]) == root:
            raise InputError(f"{what} {folder} would hold {name} ({p}); give the report its own folder")
    if Path(folder).is_dir():
        other = [p.name for p in Path(folder).iterdir() if not (p.is_file() and p.suffix in REPORT_SUFFIXES)]
        if other:
            raise InputError(
                f"{what} {folder} holds files that are not a report ({other[0]}); give the report its own folder"
            )


class ReportError(DviError):
    """The report could not be built (a figure or table failed on this evaluation)."""

    exit_code = 2


def write_report(
    evaluation: Path, folder: Path, config: ReportConfig, force: bool = False, what: str = "--report"
) -> Path:
    """Build the report of `evaluation` into `folder`, which appears complete or not at all (an old report
    is replaced only by a whole new one); returns report.md's path. Any failure that is not a `DviError` is a
    `ReportError` of one line."""

    with atomic_dir(folder, force, what=what) as tmp:
        try:
            build_report(evaluation, tmp, config)
        except (DviError, KeyboardInterrupt):
            raise
        except Exception as exc:
            raise ReportError(f"the report could not be built ({type(exc).__name__}: {exc})") from None
    return Path(folder) / "report.md"
