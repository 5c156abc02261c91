"""Interception candidates: points of the predicted flight the arm could meet, with IK and a reach-time bound.

`interception_candidates` samples the estimator's prediction on a `candidate_step_s` grid inside the
catch region and solves IK for each; `rank` orders them the way the controller chooses (slack class,
then the distance to the goal already held or the time to get there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dvi.control.options import ControlOptions
from dvi.planners.base import Route
from dvi.world.kinematics import solve_ik
from dvi.world.limits import A_MAX, V_MAX


def rest_to_rest_time(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Shortest time (s) of a straight joint-space move from rest to rest, q0 (7,) to each of q1 (N, 7)."""
    d = np.abs(np.atleast_2d(q1) - np.asarray(q0)[None])
    tri = d < V_MAX**2 / A_MAX
    per_joint = np.where(tri, 2.0 * np.sqrt(d / A_MAX), d / V_MAX + V_MAX / A_MAX)
    return per_joint.max(axis=1)


@dataclass(frozen=True)
class Candidate:
    time: float  # s, when the ball is predicted there
    point: np.ndarray  # (3,) m
    q: np.ndarray | None  # (7,) IK solution from the arm's state, None if IK missed
    lower_bound: float  # s, straight-line rest-to-rest time
    plan: tuple[np.ndarray, np.ndarray] | None = None  # (q, t) found during the selection
    route: str = Route.SPACETIME_SEGMENT  # what found `plan`


def interception_candidates(estimator, t_from: float, t_limit: float, q_from: np.ndarray,
                            options: ControlOptions) -> list[Candidate]:  # fmt: skip
    """Predicted ball positions inside the catch region at grid times in [t_from, t_limit), with IK."""
    from dvi.tracking.workspace import in_reach

    step = options.candidate_step_s
    taus = np.arange(math.ceil(t_from / step) * step, t_limit - 1e-9, step)
    if not len(taus):
        return []
    points = np.asarray(estimator.predict(taus), dtype=float).reshape(-1, 3)
    ok = in_reach(points) & np.all(np.isfinite(points), axis=1)
    if not ok.any():
        return []
    idx = np.flatnonzero(ok)
    q_ik, err = solve_ik(np.repeat(q_from[None], len(idx), axis=0), points[idx], iterations=40)
    lb = rest_to_rest_time(q_from, q_ik)
    return [
        Candidate(float(taus[j]), points[j], q_ik[n] if err[n] <= options.ik_tolerance else None, float(lb[n]))
        for n, j in enumerate(idx)
    ]


def choose_candidate(cands: list[Candidate], t_ready: float, options: ControlOptions,
                     duration: float | None = None) -> Candidate | None:  # fmt: skip
    """The earliest candidate the arm can reach: from t_ready, in the straight-line lower bound (x factor)
    or, when `duration` (s) of an actual plan is known, in that time; None if there are none.
    When none is in time, the one with the least lateness."""
    good = [c for c in cands if c.q is not None]
    if not good:
        return None
    need = [(duration if duration is not None else c.lower_bound * options.lower_bound_factor) for c in good]
    slack = [c.time - (t_ready + n + options.arrival_margin_s) for c, n in zip(good, need)]
    for want in (options.preferred_slack_s, 0.0):
        for c, s in zip(good, slack):
            if s >= want:
                return c
    return good[int(np.argmax(slack))]


def rank(cands: list[Candidate], need: np.ndarray, t_start: float, options: ControlOptions,
         held_point: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Order (indices), slack (s) and class of `cands` given the time `need` (s) to reach each from t_start.

    Class 0: slack >= the slack wanted (correction_slack_s while a goal is held, else preferred_slack_s),
    1: slack >= 0, 2: late. Within a class: the distance to the held goal point (a correction, not a new
    choice) or, for a first choice, the straight-line time; late ones least late first.
    """
    o = options
    slack = np.array([c.time for c in cands]) - (t_start + need + o.arrival_margin_s)
    want = o.correction_slack_s if held_point is not None else o.preferred_slack_s
    cls = np.where(slack >= want, 0, np.where(slack >= 0.0, 1, 2))
    if held_point is not None:
        second = np.array([np.linalg.norm(c.point - held_point) for c in cands])
    else:
        second = np.array([c.lower_bound for c in cands])
    second = np.where(cls == 2, -slack, second)
    return np.lexsort((second, cls)), slack, cls
