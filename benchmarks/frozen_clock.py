"""What planning time costs the throws: the closed loop with its planning clock frozen, beside the same
loop timed, on the same throws.

Every throw of --scenarios runs the closed loop (`dvi.evaluation.episode_runner.run_task`) twice per method: timed (real wall time
of every planning call, as `dvi evaluate` charges it) and frozen (a clock that never advances, so every
call takes no simulated time: the arm never waits for a plan). Optionally the frozen run also searches
wider: more candidates with other IK solutions (`--alternative-candidates`), more IK seeds per point
(`--goal-alternatives`); no budget needs widening, since a frozen clock never spends one (the planners
read the same clock as the loop). Each episode is judged on
the truth (`dvi.control.truth.judge`); the frozen runs are what-ifs, not evaluations (no re-check).

Beside the evaluation's methods, `dvae+truth-at-answer` is a what-if estimator: it answers when the EKF
first does (the same frames, the same release), but with the true flight. It tells what the EKF's
errors after its first answer cost, apart from the time before any estimator can answer.
`dvae+two-cameras` is another: the EKF also fuses the frames of a second camera (`--second-camera`, as
in `estimate_limit.py`, which measures what it does to the estimate); the scenarios format holds one.

    python benchmarks/frozen_clock.py --scenarios /tmp/dev/fly8.h5 [--ceiling /tmp/dev/fly8-ceiling.json] \
        --methods dvae,dvae+oracle \
        [--alternative-candidates 16 --goal-alternatives 64] \
        [--methods dvae,dvae+two-cameras --second-camera=-1.5,0,2:1.7,0,0.8]
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing as mp
import time

import numpy as np

from benchmarks._common import GRAPH, add_throw_arguments, fuse, parse_pose, second_camera, throws_of
from dvi.tracking.camera import Frame

#: The what-if method: `dvae`'s planner, the EKF's timing, the true flight.
TRUTH_AT_ANSWER = "dvae+truth-at-answer"
#: The what-if method: `dvae`'s planner, the EKF fed by the scenario's camera and a second one.
TWO_CAMERAS = "dvae+two-cameras"
WHAT_IF = (TRUTH_AT_ANSWER, TWO_CAMERAS)


class TruthAtAnswer:
    """An estimator that is ready exactly when the EKF is (fed the same frames) and then predicts the true
    flight (the oracle's)."""

    name = "truth-at-answer"

    def __init__(self, ekf, oracle) -> None:
        self.ekf, self.oracle = ekf, oracle

    def reset(self) -> None:
        self.ekf.reset()
        self.oracle.reset()

    def update(self, frame) -> None:
        self.ekf.update(frame)
        self.oracle.update(frame)

    def ready(self) -> bool:
        return self.ekf.ready()

    def position(self):
        return self.oracle.position()

    def predict(self, t):
        return self.oracle.predict(t)


class TwoCameras:
    """The EKF `ekf`, which also fuses the frames of `camera` (delivered as `SecondFrame`s, after the filter
    has started from the scenario's camera); everything else is the EKF's own."""

    name = "two-cameras"

    def __init__(self, ekf, camera) -> None:
        self.ekf, self.camera = ekf, camera

    def __getattr__(self, attr):
        return getattr(self.ekf, attr)

    def update(self, frame) -> None:
        if isinstance(frame, SecondFrame):
            if frame.seen:
                fuse(self.ekf, self.camera, dataclasses.replace(frame, valid=True))
        else:
            self.ekf.update(frame)


@dataclasses.dataclass(frozen=True)
class SecondFrame(Frame):
    """A second camera's frame: `valid` False, so that the loop's own use of the frames (the last sight,
    which it reads in the scenario's camera) skips it; `seen` is whether it saw the ball."""

    seen: bool = False


def _frames(sc, i: int, method: str, pose2):
    """The frames the loop is fed: the scenario camera's, and for TWO_CAMERAS the second camera's too."""
    from dvi.tracking.camera import camera_frames

    frames = camera_frames(sc, i)
    if method != TWO_CAMERAS:
        return frames
    two = camera_frames(second_camera(sc, *pose2), i)
    return frames + [SecondFrame(f.t_capture, f.t_available, f.u, f.v, f.depth, False, f.valid) for f in two]


def _episode(args) -> bool:
    path, i, method, frozen, wider, pose2 = args
    from dvi.control.options import ControlOptions
    from dvi.evaluation.episode_runner import frozen_clock, load_scenarios, run_task
    from dvi.evaluation.methods import parse_method, resolve_graphs
    from dvi.tracking.camera import Camera
    from dvi.tracking.estimators import make_estimator

    spec = parse_method("dvae" if method in WHAT_IF else method)
    options, overrides = ControlOptions(), {}
    if frozen and wider is not None:
        # On the frozen clock no budget is ever spent: widening the search is a matter of counts alone.
        candidates, overrides["goal_alternatives"] = wider
        options = options.with_values({"interception.alternative_candidates": candidates})
    sc = load_scenarios(path)
    estimator = frames = None
    if method == TRUTH_AT_ANSWER:
        estimator = TruthAtAnswer(make_estimator("ekf", sc, i), make_estimator("oracle", sc, i))
    elif method == TWO_CAMERAS:
        estimator = TwoCameras(make_estimator("ekf", sc, i), Camera.of(second_camera(sc, *pose2)))
        frames = _frames(sc, i, method, pose2)
    record = run_task(
        path,
        i,
        spec,
        resolve_graphs([spec], GRAPH, GRAPH.parent, {}),
        options=options,
        planner_overrides=overrides,
        estimator=estimator,
        frames=frames,
        clock=frozen_clock if frozen else time.perf_counter,
        recheck=False,
    )
    if record.crashed:
        raise RuntimeError(f"{path} task {i}, {method}: {record.failure_reason}")
    return record.success


def main() -> None:
    from dvi.errors import ArtifactError
    from dvi.planners.spacetime import SpaceTimePlannerOptions

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_throw_arguments(ap)
    ap.add_argument(
        "--methods", default="dvae,dvae+oracle", help=f"comma list of graph methods, {TRUTH_AT_ANSWER} or {TWO_CAMERAS}"
    )
    ap.add_argument(
        "--second-camera", default=None, help=f"EYE:LOOK_AT, m, 'x,y,z:x,y,z': the camera {TWO_CAMERAS} adds"
    )
    ap.add_argument(
        "--alternative-candidates", type=int, default=None, help="frozen runs: candidates with other IK solutions"
    )
    ap.add_argument(
        "--goal-alternatives",
        type=int,
        default=SpaceTimePlannerOptions().goal_alternatives,
        help="frozen runs: IK seeds per point (with the above; default the loop's)",
    )
    args = ap.parse_args()
    pose2 = None
    if TWO_CAMERAS in args.methods.split(","):
        if args.second_camera is None:
            ap.error(f"{TWO_CAMERAS} needs --second-camera")
        pose2 = parse_pose(args.second_camera, ap)
    wider = None if args.alternative_candidates is None else (args.alternative_candidates, args.goal_alternatives)
    try:
        throws, solved = throws_of(args.scenarios, args.ceiling)
    except (ValueError, ArtifactError) as e:
        ap.error(str(e))
    t0 = time.perf_counter()
    print(
        f"{len(throws)} throws of {', '.join(args.scenarios)}"
        + (f"; frozen runs search wider: {wider}" if wider else "")
    )
    with mp.get_context("fork").Pool(args.workers) as pool:
        for method in args.methods.split(","):
            row = []
            for frozen in (False, True):
                ok = np.array(pool.map(_episode, [(p, i, method, frozen, wider, pose2) for p, i in throws]), bool)
                cell = f"{'frozen' if frozen else 'timed'} {ok.sum()}/{len(ok)} = {100 * ok.mean():.1f}%"
                if solved is not None:
                    cell += f" (of the ceiling's {ok[solved].sum()}/{solved.sum()})"
                row.append(cell)
            print(f"  {method:14s} " + ", ".join(row))
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
