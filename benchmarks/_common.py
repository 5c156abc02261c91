"""What several benchmark scripts share: the default graph, the throw-set arguments, median / p95, the
throws of scenario files with their ceiling labels, control-option overrides, and a second camera.

Scripts import it as `benchmarks._common` (run them from the repository root with PYTHONPATH=$PWD).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

#: The latent graph `dvae` plans on unless a script is told another.
GRAPH = Path("artifacts/graph.h5")
#: Added to a task's seed for the second camera's noise, so that its draws are not the first camera's.
SECOND_SEED = 1_000_003


def add_throw_arguments(ap: argparse.ArgumentParser) -> None:
    """--scenarios (repeatable), --ceiling (one per --scenarios, optional) and --workers (default 2)."""
    ap.add_argument("--scenarios", required=True, action="append", help="scenarios file (repeat for several)")
    ap.add_argument(
        "--ceiling",
        action="append",
        default=[],
        help="benchmarks/ceiling.py output of each --scenarios, in the same order (optional)",
    )
    ap.add_argument("--workers", type=int, default=2)


def median_p95(values) -> tuple[float, float]:
    """(median, 95th percentile) of `values` (np.percentile's linear interpolation)."""
    v = np.asarray(values, float)
    return float(np.median(v)), float(np.percentile(v, 95))


def throws_of(scenarios: list[str], ceilings: list[str]) -> tuple[list[tuple[str, int]], np.ndarray | None]:
    """The throws of the scenario files, as (path, task), and which of them the ceiling solves ((N,) bool,
    from `ceilings[n]`, the `benchmarks/ceiling.py` labels of `scenarios[n]`), or None without ceilings.

    A ceiling file that labels other tasks is an `ArtifactError`; a count that differs is a ValueError."""
    from dvi.data.artifact import sha256_file
    from dvi.data.schema import read_scenarios
    from dvi.evaluation.report import ceiling_solved

    if ceilings and len(ceilings) != len(scenarios):
        raise ValueError(f"give one ceiling file per scenarios file, or none ({len(ceilings)} for {len(scenarios)})")
    throws, solved = [], []
    for n, path in enumerate(scenarios):
        kind = np.asarray(read_scenarios(path).kind)
        idx = np.flatnonzero(kind == 1)
        throws += [(path, int(i)) for i in idx]
        if ceilings:
            solved.append(ceiling_solved(ceilings[n], len(kind), sha256_file(path))[idx])
    return throws, (np.concatenate(solved) if ceilings else None)


def second_camera(sc, eye, look):
    """The scenarios with the camera moved to `eye` looking at `look` (m) and other noise seeds."""
    from dvi.data.camera import look_at

    return dataclasses.replace(sc, camera_pose=look_at(eye, look), seed=np.asarray(sc.seed) + SECOND_SEED)


def parse_pose(text: str, ap: argparse.ArgumentParser) -> tuple[np.ndarray, np.ndarray]:
    """'x,y,z:x,y,z' (m) -> (eye (3,), look_at (3,)), or the parser's error."""
    try:
        eye, look = (np.array([float(v) for v in part.split(",")]) for part in text.split(":"))
        if eye.shape != (3,) or look.shape != (3,):
            raise ValueError
    except ValueError:
        ap.error(f"--second-camera must be 'x,y,z:x,y,z' (m), got {text!r}")
    return eye, look


def fuse(est, camera, frame) -> None:
    """One update of the started EKF `est` with `frame` of `camera` (a frame of its own time, or later)."""
    if not frame.valid or not est.initialised or frame.t_capture < est.t:
        return
    if frame.t_capture > est.t:  # in steps of at most max_step, as the estimator's own update
        dt = frame.t_capture - est.t
        steps = max(1, int(np.ceil(dt / est.max_step - 1e-9)))
        for _ in range(steps):
            est.ekf.predict(dt / steps)
        est.t = frame.t_capture
    own = est.ekf.camera
    est.ekf.camera = camera
    try:
        est.ekf.update(frame.z)
    finally:
        est.ekf.camera = own
