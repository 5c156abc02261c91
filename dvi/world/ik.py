"""Inverse kinematics of the catch point, compiled (numba): `solve_ik` and `ik_alternatives`.

Damped least squares on the catch point (`panda_grasptarget`) with the geometric Jacobian of
`dvi.world.kinematics`, one configuration at a time inside one compiled loop: the loop's interception
choice solves IK for dozens of points and seeds per planning call, where numpy's per-call overhead on
(N, 12, 4, 4) frames cost about 8 ms a batch.
"""

from __future__ import annotations

import numba
import numpy as np

from dvi.world.fast import frames_into, robot_tables
from dvi.world.kinematics import CATCH_LINK
from dvi.world.limits import Q_MAX, Q_MIN


@numba.njit(cache=True)
def _solve(q0s, targets, iterations, tolerance, damping, lo, hi, parent, kind, origins, catch_link):
    n = q0s.shape[0]
    qs = q0s.copy()
    errors = np.empty(n)
    frames = np.empty((12, 4, 4))
    jac = np.empty((3, 7))
    lam = damping * damping
    for i in range(n):
        q = qs[i]
        for it in range(iterations + 1):
            frames_into(q, parent, kind, origins, frames)
            px, py, pz = frames[catch_link, 0, 3], frames[catch_link, 1, 3], frames[catch_link, 2, 3]
            ex, ey, ez = targets[i, 0] - px, targets[i, 1] - py, targets[i, 2] - pz
            errors[i] = np.sqrt(ex * ex + ey * ey + ez * ez)
            if errors[i] < tolerance or it == iterations:
                break
            for j in range(7):  # joint j turns about the z axis of link j's frame
                ax, ay, az = frames[j, 0, 2], frames[j, 1, 2], frames[j, 2, 2]
                dx, dy, dz = px - frames[j, 0, 3], py - frames[j, 1, 3], pz - frames[j, 2, 3]
                jac[0, j] = ay * dz - az * dy
                jac[1, j] = az * dx - ax * dz
                jac[2, j] = ax * dy - ay * dx
            # (J J^T + lam I) y = e, a symmetric 3 x 3 system: solved by its adjugate.
            a = np.zeros((3, 3))
            for r in range(3):
                for c in range(3):
                    acc = 0.0
                    for j in range(7):
                        acc += jac[r, j] * jac[c, j]
                    a[r, c] = acc
                a[r, r] += lam
            c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
            c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
            c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
            det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
            c11 = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
            c12 = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
            c22 = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
            y0 = (c00 * ex + c01 * ey + c02 * ez) / det
            y1 = (c01 * ex + c11 * ey + c12 * ez) / det
            y2 = (c02 * ex + c12 * ey + c22 * ez) / det
            norm = 0.0
            dq = np.empty(7)
            for j in range(7):
                dq[j] = jac[0, j] * y0 + jac[1, j] * y1 + jac[2, j] * y2
                norm += dq[j] * dq[j]
            scale = min(1.0, 0.5 / max(np.sqrt(norm), 1e-12))  # at most 0.5 rad a step
            for j in range(7):
                q[j] = min(max(q[j] + scale * dq[j], lo[j]), hi[j])
    return qs, errors


def solve_ik(
    q0: np.ndarray,
    target: np.ndarray,
    iterations: int = 50,
    tolerance: float = 1e-4,
    damping: float = 1e-2,
    q_min: np.ndarray | None = None,
    q_max: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Damped least-squares IK on the catch point, batched, clamped to the joint limits: each row takes at
    most `iterations` steps of at most 0.5 rad and stops once within `tolerance` m.

    q0 (N, 7) rad, target (N, 3) m -> (q (N, 7), error (N,) m).
    """
    parent, kind, origins = robot_tables()[:3]
    q0 = np.ascontiguousarray(np.atleast_2d(np.asarray(q0, dtype=np.float64)))
    target = np.ascontiguousarray(np.atleast_2d(np.asarray(target, dtype=np.float64)))
    lo = np.asarray(Q_MIN if q_min is None else q_min, dtype=np.float64)
    hi = np.asarray(Q_MAX if q_max is None else q_max, dtype=np.float64)
    return _solve(
        q0, target, int(iterations), float(tolerance), float(damping), lo, hi, parent, kind, origins, CATCH_LINK
    )


#: rad (max-norm): IK solutions closer than this count as one.
DISTINCT = 0.05


def ik_alternatives(
    q_from: np.ndarray,
    points: np.ndarray,
    count: int,
    spread: float | tuple[float, ...],
    seed: int = 0,
    iterations: int = 40,
    tolerance: float = 5e-3,
    distinct: float = DISTINCT,
) -> list[np.ndarray]:
    """Other configurations that put the catch point on each of `points` (P, 3) m: IK from `count` seeds drawn
    around q_from (7,) rad (normal, `spread` rad per joint, a fixed `seed`), clamped to the joint limits.
    A tuple `spread` takes its scales in turn (seed k: spread[k % len]), near and far solutions together.

    The catch point is a position, so each point has a 4-D family of solutions; a straight motion to one
    of them may pass an obstacle that blocks the motion to another. Returns, per point, the solutions
    within `tolerance` m, at least `distinct` rad (max-norm) apart, ordered by their distance from q_from:
    a list of P arrays (K_p, 7), K_p <= count.
    """
    q_from = np.asarray(q_from, dtype=float).reshape(7)
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if count <= 0 or not len(points):
        return [np.zeros((0, 7)) for _ in points]
    scales = np.resize(np.asarray(spread, dtype=float).reshape(-1), count)[:, None]
    noise = np.random.default_rng(seed).normal(0.0, 1.0, (count, 7)) * scales
    seeds = np.clip(q_from[None] + noise, Q_MIN, Q_MAX)
    q, err = solve_ik(
        np.tile(seeds, (len(points), 1)),
        np.repeat(points, count, axis=0),
        iterations=iterations,
        tolerance=tolerance / 10,
    )
    out = []
    for p in range(len(points)):
        qs, ok = q[p * count : (p + 1) * count], err[p * count : (p + 1) * count] <= tolerance
        qs = qs[ok][np.argsort(np.abs(qs[ok] - q_from).max(axis=1))]
        near = np.abs(qs[:, None] - qs[None]).max(axis=2) < distinct  # (K, K)
        keep = np.ones(len(qs), dtype=bool)
        for k in range(len(qs)):  # greedy, nearest first: drop the later ones a kept solution duplicates
            if keep[k]:
                keep[k + 1 :] &= ~near[k, k + 1 :]
        out.append(qs[keep].reshape(-1, 7))
    return out
