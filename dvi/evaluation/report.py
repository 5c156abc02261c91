"""The report of an evaluation: `report.md` + PNG figures + one animated GIF, with the paper's numbers beside ours.

`build_report(evaluation_path, out_dir)` reads a `dvi.evaluation/1` file (and the scenarios
and graph files it names) and writes:

- success ratio per method on static and flying tasks (the paper's bar chart),
- planning time per method (median, p95 of every call's wall time),
- the embedding-dimension ablation (`dvae-<D>`, `dvae`, `ambient` = R^18),
- the estimator ablation (`<method>+ols|poly|bspline|oracle` beside `+ekf`),
- the latent embedding (copied from `<artifacts>/figures/embedding.png`, else plotted),
- one interception in 3-D (catch-point path, ball, obstacles, replan points),
- an animated GIF of that episode rendered with pybullet's TinyRenderer,
- the independent re-check agreement and the failure reasons.
"""

from __future__ import annotations

import json
import re
import shutil
from collections import Counter
from pathlib import Path

import numpy as np

from dvi.data.schema import MethodResult, read_evaluation, read_scenarios
from dvi.planners.base import Route

#: The paper's numbers (paper.md), by our method names.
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


def _base(name: str) -> tuple[str, str]:
    """'dvae-3+oracle' -> ('dvae-3', 'oracle'); estimator defaults to ekf."""
    base, _, est = name.partition("+")
    return base, est or "ekf"


def _pct(x: float) -> str:
    return "-" if not np.isfinite(x) else f"{100 * x:.1f}%"


def _run_mask(r: MethodResult) -> np.ndarray:
    reasons = np.asarray(r.extra.get("failure_reason", np.array([""] * len(r.success))), dtype=str)
    return reasons != "not run"


def _rate(r: MethodResult, mask: np.ndarray) -> tuple[float, int]:
    m = mask & _run_mask(r)
    return (float(r.success[m].mean()) if m.any() else float("nan")), int(m.sum())


def _table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


def _graph_dim(r: MethodResult) -> int | None:
    g = r.attrs.get("graph")
    if not g or not Path(str(g)).is_file():
        return None
    import h5py

    with h5py.File(str(g), "r") as f:
        return int(f.attrs["latent_dim"]) if "latent_dim" in f.attrs else None


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def success_figure(results: dict[str, MethodResult], kind: np.ndarray, path: Path) -> None:
    plt = _plt()
    names = list(results)
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(5, 1.1 * len(names)), 3.6))
    for off, (label, k) in zip((-0.2, 0.2), (("static", 0), ("flying", 1))):
        vals = [100 * np.nan_to_num(_rate(results[n], kind == k)[0]) for n in names]
        ax.bar(x + off, vals, 0.4, label=label)
    ax.set_xticks(x, names, rotation=30, ha="right")
    ax.set_ylabel("success ratio R_s (%)")
    ax.set_ylim(0, 105)
    ax.legend()
    ax.set_title("Success per method (static and flying targets)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def timing_figure(results: dict[str, MethodResult], path: Path) -> None:
    plt = _plt()
    names = [n for n in results if len(results[n].plan_ms)]
    fig, ax = plt.subplots(figsize=(max(5, 1.1 * len(names)), 3.6))
    if names:
        ax.boxplot([np.maximum(results[n].plan_ms, 1e-3) for n in names], showfliers=False)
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
        import h5py

        with h5py.File(str(g), "r") as f:
            emb = str(f.attrs.get("embedding", ""))
        candidates = [Path(str(g)).parent / "figures" / "embedding.png"]
        if emb:
            candidates += [Path(emb).parent / "figures" / "embedding.png", Path(emb).with_suffix(".png")]
        for c in candidates:
            if c.is_file():
                shutil.copyfile(c, out)
                return f"copied from `{c}`"
        if emb and Path(emb).is_file():
            from dvi.data.schema import read_embedding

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
    order = sorted(results, key=lambda n: (not n.startswith("dvae"), "+" in n, n))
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
    from dvi.control.truth import obstacle_tracks, target_positions
    from dvi.world.kinematics import catch_point

    plt = _plt()
    t, q = r.episodes[i]
    ee = catch_point(q)
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*ee.T, "b-", lw=2, label="catch point")
    if int(sc.kind[i]) == 1:
        tb = np.linspace(0, float(sc.time_limit[i]), 200)
        ball = target_positions(sc, i, tb)
        ax.plot(*ball.T, "g--", lw=1, label="ball (truth)")
    else:
        ax.scatter(*sc.target[i], c="g", s=40, label="target")
    centres, radii = obstacle_tracks(sc, i, np.array([0.0, t[-1]]))
    u, v = np.mgrid[0 : 2 * np.pi : 16j, 0 : np.pi : 8j]
    for m, rad in enumerate(radii):
        c = centres[-1, m]
        ax.plot_wireframe(c[0] + rad * np.cos(u) * np.sin(v), c[1] + rad * np.sin(u) * np.sin(v),
                          c[2] + rad * np.cos(v), color="r", lw=0.4)  # fmt: skip
        ax.plot(*centres[:, m].T, "r:", lw=1)
    sel = r.plan_episode == i
    pt = np.asarray(r.extra.get("plan_t", np.zeros(len(r.plan_ms))))[sel]
    if len(pt):
        k = np.clip(np.round(pt / (t[1] - t[0]) if len(t) > 1 else 0).astype(int), 0, len(t) - 1)
        ax.scatter(*ee[k].T, c="k", s=12, label=f"replans ({len(k)})")
    ax.scatter(*ee[-1], c="b", marker="*", s=80, label="end")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"{name}, task {i}: {'caught' if r.success[i] else 'missed'} at t={t[-1]:.2f} s")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def episode_gif(sc, r: MethodResult, i: int, path: Path, frames: int = 40, size=(320, 240)) -> None:
    """Render episode i with pybullet's TinyRenderer (~40 ms a frame) and save an animated GIF."""
    from PIL import Image

    from dvi.control.truth import obstacle_tracks, target_positions
    from dvi.world._quiet import quiet_stdout

    with quiet_stdout():
        import pybullet
        import pybullet_data
        from pybullet_utils.bullet_client import BulletClient

        client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        client.setAdditionalSearchPath(pybullet_data.getDataPath())
        client.loadURDF("plane.urdf", [0, 0, 0])
        robot = client.loadURDF("franka_panda/panda.urdf", useFixedBase=True)
        t, q = r.episodes[i]
        ks = np.unique(np.linspace(0, len(t) - 1, frames).round().astype(int))
        ball = target_positions(sc, i, t[ks])
        centres, radii = obstacle_tracks(sc, i, t[ks])

        def sphere(radius, rgba):
            vis = client.createVisualShape(pybullet.GEOM_SPHERE, radius=float(radius), rgbaColor=rgba)
            return client.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=[0, 0, -5])

        ball_id = sphere(sc.ball_radius, [0.1, 0.8, 0.1, 1])
        obs_ids = [sphere(rad, [0.9, 0.2, 0.2, 0.6]) for rad in radii]
        view = client.computeViewMatrix([2.0, -1.4, 1.3], [0.3, 0.0, 0.5], [0, 0, 1])
        proj = client.computeProjectionMatrixFOV(55, size[0] / size[1], 0.05, 10.0)
        images = []
        for n, k in enumerate(ks):
            for j in range(7):
                client.resetJointState(robot, j, float(q[k, j]))
            for j in (9, 10):
                client.resetJointState(robot, j, 0.04)
            client.resetBasePositionAndOrientation(ball_id, ball[n].tolist(), [0, 0, 0, 1])
            for m, oid in enumerate(obs_ids):
                client.resetBasePositionAndOrientation(oid, centres[n, m].tolist(), [0, 0, 0, 1])
            img = client.getCameraImage(size[0], size[1], view, proj, renderer=pybullet.ER_TINY_RENDERER)[2]
            images.append(Image.fromarray(np.asarray(img, dtype=np.uint8).reshape(size[1], size[0], 4)[:, :, :3]))
        duration = max(20, int(1000 * (t[-1] / max(len(ks) - 1, 1))))
        images[0].save(path, save_all=True, append_images=images[1:], duration=duration, loop=0)
    finally:
        client.disconnect()


#: Plan routes tabulated, in this order.
ROUTES = (Route.DIRECT, Route.WAIT_DIRECT, Route.SPACETIME_SEGMENT, Route.SPACETIME_SEARCH, Route.SEARCH,
          Route.EVASION, Route.ALREADY)  # fmt: skip


def failure_class_section(results: dict[str, MethodResult], kind: np.ndarray) -> list[str]:
    """Markdown lines: per method and task kind, the failed episodes by `dvi.evaluation.run.FAILURE_CLASSES`."""
    from dvi.evaluation.run import FAILURE_CLASSES

    rows = []
    for name, r in results.items():
        classes = np.asarray(r.extra.get("failure_class", []), dtype=str)
        if not len(classes):
            continue
        run = _run_mask(r)
        for label, k in (("static", 0), ("flying", 1)):
            m = run & (kind == k) & ~r.success
            if not (run & (kind == k)).any():
                continue
            counts = Counter(classes[m])
            rows.append([name, label, str(int(m.sum())), *[str(counts.get(c, 0)) for c in FAILURE_CLASSES],
                         str(sum(v for c, v in counts.items() if c not in FAILURE_CLASSES))])  # fmt: skip
    if not rows:
        return []
    return ["## Why episodes failed", "",
            "Failed episodes by class (`dvi.evaluation.run.failure_class`): a hit is 'standing' when no joint "
            "moved faster than 0.05 rad/s at the contact and 'evading' during an escape; a miss is 'goal occupied' "
            "when the last failed planning call found the goal configuration occupied, 'no path' when no call to "
            "the goal ever succeeded, else 'too slow'.", "",
            _table(["method", "kind", "failed", *FAILURE_CLASSES, "other"], rows), ""]  # fmt: skip


def beside_section(results: dict[str, MethodResult], kind: np.ndarray, other_path, label: str,
                   other_label: str) -> list[str]:  # fmt: skip
    """Markdown lines: success per method on these tasks and on another evaluation's, side by side."""
    other_attrs, other = read_evaluation(other_path, with_episodes=False)
    other_kind = np.asarray(read_scenarios(str(other_attrs["scenarios"])).kind)
    rows = []
    for name, r in results.items():
        cells = [name]
        for res, knd in ((r, kind), (other.get(name), other_kind)):
            for k in (0, 1):
                if res is None:
                    cells.append("-")
                    continue
                rate, n = _rate(res, knd == k)
                coll = int((res.collided & _run_mask(res) & (knd == k)).sum())
                cells.append(f"{_pct(rate)} (n={n}, {coll} hit)" if n else "-")
        rows.append(cells)
    return [f"## {label.capitalize()} and {other_label} tasks side by side", "",
            f"This evaluation ({label}) and `{other_path}` ({other_label}); success, task count and episodes with a "
            "robot-obstacle contact.", "",
            _table(["method", f"static ({label})", f"flying ({label})", f"static ({other_label})",
                    f"flying ({other_label})"], rows), ""]  # fmt: skip


def build_report(evaluation_path, out_dir, gif: bool = True, beside=None, label: str = "these",
                 beside_label: str = "other") -> Path:  # fmt: skip
    """Write report.md and its figures into out_dir; returns the report's path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    attrs, results = read_evaluation(evaluation_path)
    sc = read_scenarios(str(attrs["scenarios"]))
    kind = np.asarray(sc.kind)
    lines = ["# dvi evaluation report", "", f"Evaluation `{evaluation_path}`; scenarios `{attrs['scenarios']}` "
             f"({int((kind == 0).sum())} static, {int((kind == 1).sum())} flying tasks)."]  # fmt: skip
    cfg = json.loads(str(attrs.get("config", "{}")) or "{}")
    ctl = cfg.get("control", {})
    if ctl:
        lines.append(f"Control loop: dt = {ctl.get('dt', 0):.5f} s, lambda_obs = {ctl.get('lambda_obs')} m, "
                     f"lambda_obj = {ctl.get('lambda_obj')} m; planning time is real wall time "
                     f"(workers: {cfg.get('workers', 1)}).")  # fmt: skip
    lines.append("")
    if beside is not None:
        lines += beside_section(results, kind, beside, label, beside_label)

    # Success per method.
    success_figure(results, kind, out_dir / "success.png")
    rows = []
    for name, r in results.items():
        b, _ = _base(name)
        paper = PAPER_SUCCESS.get(b, ("-", "-")) if "+" not in name else ("-", "-")
        s_rate, s_n = _rate(r, kind == 0)
        f_rate, f_n = _rate(r, kind == 1)
        rows.append([name, f"{_pct(s_rate)} (n={s_n})", paper[0], f"{_pct(f_rate)} (n={f_n})", paper[1]])
    lines += ["## Success ratio per method", "", _table(["method", "static (ours)", "static (paper)",
              "flying (ours)", "flying (paper)"], rows), "", "![success](success.png)", ""]  # fmt: skip

    # Planning time.
    timing_figure(results, out_dir / "planning_time.png")
    rows = []
    for name, r in results.items():
        ms = r.plan_ms
        run = _run_mask(r)
        ok = r.success & run
        ct = r.catch_time[ok]
        rows.append([name, len(ms), f"{np.median(ms):.2f}" if len(ms) else "-",
                     f"{np.percentile(ms, 95):.2f}" if len(ms) else "-",
                     f"{r.replans[run].mean():.1f}" if run.any() else "-",
                     f"{np.median(ct):.2f}" if len(ct) else "-",
                     "lowest of all (no number)" if _base(name)[0] == "dvae" and "+" not in name else "-"])  # fmt: skip
    lines += ["## Planning time", "", "Wall time of every planning call (ms); the arm kept moving meanwhile.", "",
              _table(["method", "calls", "median ms", "p95 ms", "calls/episode", "median task time s (successes)",
                      "paper"], rows), "", "![planning time](planning_time.png)", ""]  # fmt: skip

    # What answered the planning calls: the graph methods try one straight segment first.
    rows = []
    for name, r in results.items():
        route = np.asarray(r.extra.get("plan_route", []), dtype=str)
        ok = np.asarray(r.extra.get("plan_success", np.zeros(len(route), bool)), dtype=bool)[: len(route)]
        if not len(route):
            continue
        counts = [int(np.sum(ok & (route == str(how)))) for how in ROUTES]
        other = int(np.sum(ok)) - sum(counts)
        rows.append([name, str(len(route)), *map(str, counts), str(other), str(int(np.sum(~ok)))])
    if rows:
        lines += ["## How the plans were found", "",
                  "Successful planning calls by what answered them (`dvi.planners.base.Route`): the straight "
                  "joint-space segment free as it is; the straight segment after a wait for the moving obstacles "
                  "to pass; the control loop's own timed straight segment (OMPL methods); a graph route timed "
                  "among the moving obstacles (space-time search); the planner's own search among the obstacles "
                  "as handed over (OMPL, frozen and swept); an escape from an approaching obstacle (evasion).", "",
                  _table(["method", "calls", *[str(r) for r in ROUTES], "other", "failed"], rows), ""]  # fmt: skip

    # Dimension ablation.
    points = []
    for name, r in results.items():
        b, est = _base(name)
        if est != "ekf":
            continue
        m = re.fullmatch(r"dvae-(\d+)", b)
        d = int(m[1]) if m else (_graph_dim(r) or 2) if b == "dvae" else 18 if b == "ambient" else None
        if d is None:
            continue
        rate, n = _rate(r, np.ones(len(kind), bool))
        points.append((d, name, rate, float(np.median(r.plan_ms)) if len(r.plan_ms) else float("nan")))
    lines += ["## Embedding dimension ablation", ""]
    if points:
        dimension_figure(points, out_dir / "dimension.png")
        rows = [[d, name, _pct(rate), f"{ms:.2f}", PAPER_DIMENSION.get(d, ("-", "-"))[0],
                 PAPER_DIMENSION.get(d, ("-", "-"))[1]] for d, name, rate, ms in sorted(points)]  # fmt: skip
        lines += ["Success over all tasks and median planning time per call, by the graph's dimension "
                  "(18 = the ambient graph). The paper's time is its experiment time T, not a per-call time.", "",
                  _table(["D", "method", "success (ours)", "median plan ms (ours)", "success (paper)",
                          "time (paper)"], rows), "", "![dimension](dimension.png)", ""]  # fmt: skip
    else:
        lines += ["(no dvae-<D> / ambient methods in this evaluation)", ""]

    # Estimator ablation.
    groups: dict[str, dict[str, MethodResult]] = {}
    for name, r in results.items():
        b, est = _base(name)
        groups.setdefault(b, {})[est] = r
    rows = []
    for b, per in groups.items():
        if len(per) < 2:
            continue
        for est, r in per.items():
            rate, n = _rate(r, kind == 1)
            rows.append([b, est, f"{_pct(rate)} (n={n})", PAPER_ESTIMATOR.get(est, "-")])
    lines += ["## Estimator ablation (flying tasks)", ""]
    lines += [_table(["planner", "estimator", "success (ours)", "success (paper)"], rows), ""] if rows else [
        "(no method was run with more than one estimator)", ""]  # fmt: skip

    # Embedding.
    note = embedding_figure(results, out_dir / "embedding.png")
    lines += ["## Latent embedding", ""]
    lines += [f"![embedding](embedding.png) ({note})", ""] if note else ["(no embedding figure or file found)", ""]

    # One interception.
    pick = _pick_episode(results, kind)
    lines += ["## One episode", ""]
    if pick is not None:
        name, i = pick
        interception_figure(sc, name, results[name], i, out_dir / "interception.png")
        lines += [f"Method `{name}`, task {i} ({'flying' if kind[i] == 1 else 'static'}): "
                  f"{'success' if results[name].success[i] else 'failure'}, {results[name].replans[i]} planning calls.",
                  "", "![interception](interception.png)", ""]  # fmt: skip
        if gif:
            try:
                episode_gif(sc, results[name], i, out_dir / "episode.gif")
                lines += ["![episode](episode.gif)", ""]
            except Exception as exc:  # the report stands without its animation
                lines += [f"(GIF not rendered: {type(exc).__name__}: {exc})", ""]
    else:
        lines += ["(no episode recorded)", ""]

    # Re-check and failures.
    rows = []
    for name, r in results.items():
        judged = np.asarray(r.extra.get("judge_success", r.success), bool)
        rc = np.asarray(r.extra.get("recheck_success", r.success), bool)
        rows.append([name, int(judged.sum()), int(rc[judged].sum()), int(r.success.sum())])
    lines += ["## Independent re-check", "", "Every success of the loop's judge re-checked from the stored t, q and "
              "the scenario alone (`dvi.evaluation.recheck`); only confirmed ones count as successes.", "",
              _table(["method", "successes (judge)", "confirmed by re-check", "recorded successes"], rows), ""]  # fmt: skip
    lines += failure_class_section(results, kind)
    lines += ["## Failure reasons", ""]
    for name, r in results.items():
        reasons = np.asarray(r.extra.get("failure_reason", []), dtype=str)
        if len(reasons) != len(r.success):
            continue
        run = _run_mask(r)
        fails = Counter(re.sub(r"[-\d.]+", "#", s) for s in reasons[run & ~r.success])
        if fails:
            lines.append(f"- `{name}`: " + "; ".join(f"{k} x{v}" for k, v in fails.most_common(5)))
    lines.append("")
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path
