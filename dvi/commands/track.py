"""`dvi track`: EKF and baseline estimates of every thrown ball, from simulated RGB-D frames."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import typer
from rich.table import Table

from dvi.commands._common import console, parse_floats, progress_bar, stage
from dvi.data.artifact import atomic_path, check_writable, together
from dvi.data.schema import read_scenarios, write_tracks
from dvi.errors import InputError


@stage
def main(
    scenarios: Path = typer.Option(..., "--scenarios", "-s", help="Input dvi.scenarios/1 file."),
    out: Path = typer.Option(Path("artifacts/tracks.h5"), "--out", "-o", help="Output dvi.tracks/1 file."),
    estimator: str = typer.Option(
        "all",
        "--estimator",
        "-e",
        help="ekf | ols | poly | bspline | oracle, a comma list of them, or all (= ekf,ols,poly,bspline).",
    ),
    lookahead: str = typer.Option("0.1,0.2,0.3,0.5", "--lookahead", help="Prediction horizons, s (comma list)."),
    window: int | None = typer.Option(
        None,
        "--window",
        help="Frames every regression baseline fits (0 = all so far). Default: each one's own tuned window "
        "(`estimator_parameters`, docs/tracking.md).",
    ),
    process_noise: float | None = typer.Option(
        None,
        "--process-noise",
        help="EKF white-acceleration spectral density, (m/s^2)^2 s. Default: the tuned value (docs/tracking.md).",
    ),
    outlier_rate: float = typer.Option(0.0, "--outlier-rate", help="Fraction (0-1) of camera frames corrupted."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing output."),
) -> None:
    """Track every flying task's ball with the EKF and the OLS, polynomial and B-spline baselines; write dvi.tracks/1, print errors per lookahead, save <out dir>/figures/tracking.png."""
    # the stage's library: imported when the command runs, so `dvi --help` stays fast
    from dvi.tracking.estimators import describe_parameters
    from dvi.tracking.track import COMPARED, TrackConfig, plot_tracking, run_tracking

    names = COMPARED if estimator.strip() == "all" else tuple(n.strip() for n in estimator.split(",") if n.strip())
    parts = [p for p in lookahead.replace(" ", "").split(",") if p]
    la = parse_floats(lookahead, len(parts), "--lookahead") if parts else np.array([])
    if len(la) == 0:
        raise InputError("--lookahead needs at least one time (s)")
    config = TrackConfig(
        estimators=names, lookahead=tuple(la.tolist()), window=window, q=process_noise, outlier_rate=outlier_rate
    )
    figure = out.parent / "figures" / "tracking.png"
    check_writable(out, force, {"scenarios": scenarios})
    check_writable(figure, force, {"scenarios": scenarios}, what="figure")
    sc = read_scenarios(scenarios)
    n_flying = int((sc.kind == 1).sum())
    with progress_bar() as bar:
        task = bar.add_task("track", total=n_flying, info="")
        result = run_tracking(sc, config, progress=lambda k: bar.advance(task, k))

    extra = {"p_est_time": "t: the estimate carried forward over the camera latency"}
    for n in names:
        extra[f"params_{n}"] = json.dumps(result.params.get(n, {}))
        extra[f"err_{n}"] = result.err[n]
        extra[f"D_{n}"] = result.D[n]
        extra[f"err_now_{n}"] = result.err_now[n]
    with together():  # the tracks and the figure appear together or not at all
        write_tracks(
            out, la, result.tracks, config=config, inputs={"scenarios": scenarios}, force=force, extra_attrs=extra
        )
        with atomic_path(figure, force, suffix=".png") as tmp:
            plot_tracking(sc, result, tmp)

    h_ref = int(np.argmin(np.abs(la - 0.3)))
    table = Table(title=f"ball tracking, {len(result.tasks)} throws, {result.frames_scored} frames scored")
    table.add_column("estimator")
    table.add_column(f"D @ {la[h_ref]:g} s (m)", justify="right")
    table.add_column("now (mm)", justify="right")
    for h in la:
        table.add_column(f"{h:g} s (mm)", justify="right")
    ref = result.err.get("ekf")
    if ref is not None:
        table.add_column(f"x EKF @ {la[h_ref]:g} s", justify="right")
    for n in names:
        row = [n, f"{result.D[n][h_ref]:.3f}", f"{result.err_now[n] * 1000:.1f}"]
        row += [f"{e * 1000:.1f}" for e in result.err[n]]
        if ref is not None:
            row.append(f"{result.err[n][h_ref] / ref[h_ref]:.1f}")
        table.add_row(*row)
    console.print(table)
    for n in names:
        if result.params.get(n):
            console.print(f"{n}: {describe_parameters(result.params[n])}")
    console.print(f"wrote {out} and {figure}")
