"""The success rule of the scenarios contract (docs/design.md), judged on an executed trajectory (t, q) against a task's truth.

A task succeeds when the catch point comes within `catch_radius` of the true ball centre
(flying) or the target (static) at some t <= `time_limit`, with no robot-obstacle contact at
any instant up to then (exact pybullet mesh distance to each obstacle sphere at its true
position), no self-collision, the joints inside the datasheet limits and no joint faster
than its limit (and none accelerating past its limit), by finite differences of q.

The conservative sphere model decides most steps at once; only steps it cannot clear go to
the exact mesh check (`dvi.world.clearance`), so `min_clearance` is the exact smallest mesh distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dvi.tracking.flight import ball_state
from dvi.world.checker import self_collision_candidates
from dvi.world.clearance import clearance
from dvi.world.kinematics import catch_point
from dvi.world.limits import A_MAX, Q_MAX, Q_MIN, V_MAX
from dvi.world.panda import PandaWorld, shared_world

#: Relative tolerance on the speed and acceleration limits (rounding of the stored q).
LIMIT_TOLERANCE = 1e-3
#: Absolute tolerance (rad) on the joint position limits.
POSITION_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Verdict:
    """The truth about one executed episode."""

    success: bool
    caught: bool
    collided: bool
    self_collided: bool
    limits_ok: bool
    catch_time: float  # s, NaN if never
    min_clearance: float  # m, exact mesh distance, inf without obstacles
    closest: float  # m, closest catch-point approach to the ball/target
    reason: str  # "" on success, else the first failure
    hit_time: float = float("nan")  # s, first robot-obstacle contact; NaN if none


def target_positions(scenarios, task: int, t: np.ndarray) -> np.ndarray:
    """(T, 3) m: the true ball centre (flying) or the static target at times t (T,) s."""
    t = np.asarray(t, dtype=float)
    if int(scenarios.kind[task]) == 0:
        return np.repeat(np.asarray(scenarios.target[task], float)[None], len(t), axis=0)

    return ball_state(scenarios, task, t)[0]


def limit_violation(t: np.ndarray, q: np.ndarray, tolerance: float = LIMIT_TOLERANCE) -> str:
    """'' when q (T, 7) at t (T,) keeps every limit (the arm starts at rest), else what broke first."""
    bad = np.flatnonzero(((q < Q_MIN - POSITION_TOLERANCE) | (q > Q_MAX + POSITION_TOLERANCE)).any(axis=1))
    if bad.size:
        k = int(bad[0])
        j = int(np.flatnonzero((q[k] < Q_MIN - POSITION_TOLERANCE) | (q[k] > Q_MAX + POSITION_TOLERANCE))[0])
        return f"joint {j + 1} outside its limits at t={t[k]:.3f} s"
    if len(t) < 2:
        return ""
    h = np.diff(t)
    v = np.diff(q, axis=0) / h[:, None]
    over = np.abs(v) > V_MAX * (1 + tolerance)
    if over.any():
        k, j = np.argwhere(over)[0]
        return f"joint {j + 1} at {abs(v[k, j]):.3f} rad/s, over its speed limit {V_MAX[j]} at t={t[k]:.3f} s"
    v_all = np.vstack([np.zeros((1, 7)), v])  # at rest before the first step
    a = np.diff(v_all, axis=0) / h[:, None]
    over = np.abs(a) > A_MAX * (1 + tolerance)
    if over.any():
        k, j = np.argwhere(over)[0]
        return f"joint {j + 1} at {abs(a[k, j]):.2f} rad/s^2, over its acceleration limit {A_MAX[j]} at t={t[k]:.3f} s"
    return ""


def judge(scenarios, task: int, t: np.ndarray, q: np.ndarray, world: PandaWorld | None = None) -> Verdict:
    """The success rule applied to the executed t (T,) s, q (T, 7) rad of task `task`."""

    t = np.asarray(t, dtype=float).reshape(-1)
    q = np.asarray(q, dtype=float).reshape(-1, 7)
    limit = float(scenarios.time_limit[task])
    radius = float(scenarios.catch_radius)
    d = np.linalg.norm(catch_point(q) - target_positions(scenarios, task, t), axis=1)
    inside = (d <= radius) & (t <= limit + 1e-9)
    caught = bool(inside.any())
    k_end = int(np.argmax(inside)) if caught else len(t) - 1  # judge the trajectory up to the catch
    catch_time = float(t[k_end]) if caught else float("nan")
    tt, qq = t[: k_end + 1], q[: k_end + 1]

    world = world or shared_world()  # one client per process, not one per judged episode
    obstacles = scenarios.obstacles(task)
    judged = clearance(qq, obstacles.centres_at(tt), obstacles.radii, world=world, solids=obstacles.solids)
    min_clear, first_hit = judged.distance, judged.hit
    collided = first_hit is not None
    self_hit = None
    for k, pairs in enumerate(self_collision_candidates(qq)):
        if pairs:
            world.set_q(qq[k])
            if world.self_collision_pairs(pairs):
                self_hit = k
                break
    limits = limit_violation(tt, qq)
    success = caught and not collided and self_hit is None and not limits
    if success:
        reason = ""
    elif first_hit is not None:
        reason = f"collision with obstacle {first_hit[1]} at t={tt[first_hit[0]]:.3f} s"
    elif self_hit is not None:
        reason = f"self-collision at t={tt[self_hit]:.3f} s"
    elif limits:
        reason = limits
    else:
        reason = f"no catch by t={min(t[-1], limit):.2f} s (closest {d.min():.3f} m)"
    hit_time = float(tt[first_hit[0]]) if first_hit is not None else float("nan")
    return Verdict(
        success,
        caught,
        collided,
        self_hit is not None,
        not limits,
        catch_time,
        min_clear,
        float(d.min()),
        reason,
        hit_time,
    )
