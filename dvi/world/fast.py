"""Compiled (numba) kinematics of the Panda and its sphere model, for hot loops.

`frames_into` is the forward kinematics of `dvi.world.kinematics` for one
configuration without numpy overhead; `sphere_world` poses the sphere model for a
batch. Both are checked against the numpy versions in tests.
"""

from __future__ import annotations

import functools

import numba
import numpy as np

from dvi.world.kinematics import JOINTS, ORIGINS
from dvi.world.limits import FINGER_OPENING
from dvi.world.spheres import panda_spheres


@functools.cache
def robot_tables() -> tuple[np.ndarray, ...]:
    """Kinematic and sphere tables for the kernels: parent, kind, origins, sphere link/centre/radius."""
    parent = np.array([j[0] for j in JOINTS], dtype=np.int64)
    kind = np.array([{"f": 0, "r": 1, "p": 2}[j[3]] for j in JOINTS], dtype=np.int64)
    origins = ORIGINS.copy()
    for i, j in enumerate(JOINTS):  # fold the fixed finger opening into the origin of prismatic joints
        if j[3] == "p":
            slide = np.eye(4)
            slide[:3, 3] = np.asarray(j[4], dtype=float) * FINGER_OPENING
            origins[i] = origins[i] @ slide
    m = panda_spheres()
    return parent, kind, origins, m.link.astype(np.int64), m.centre.astype(np.float64), m.radius.astype(np.float64)


@numba.njit(cache=True)
def frames_into(q, parent, kind, origins, out):
    """World frames (12, 4, 4) of one configuration q (7,) into `out`."""
    for i in range(12):
        p = parent[i]
        for r in range(4):
            for c in range(4):
                acc = 0.0
                if p < 0:
                    acc = origins[i, r, c]
                else:
                    for k in range(4):
                        acc += out[p, r, k] * origins[i, k, c]
                out[i, r, c] = acc
        if kind[i] == 1:  # revolute about local z: right-multiply by Rz(q)
            cq, sq = np.cos(q[i]), np.sin(q[i])
            for r in range(4):
                a0, a1 = out[i, r, 0], out[i, r, 1]
                out[i, r, 0] = a0 * cq + a1 * sq
                out[i, r, 1] = -a0 * sq + a1 * cq


@numba.njit(cache=True)
def _sphere_world(qs, parent, kind, origins, s_link, s_centre):
    n, s_count = qs.shape[0], s_link.shape[0]
    out = np.empty((n, s_count, 3))
    frames = np.empty((12, 4, 4))
    for i in range(n):
        frames_into(qs[i], parent, kind, origins, frames)
        for s in range(s_count):
            l = s_link[s]
            cx, cy, cz = s_centre[s, 0], s_centre[s, 1], s_centre[s, 2]
            if l < 0:
                out[i, s, 0], out[i, s, 1], out[i, s, 2] = cx, cy, cz
            else:
                for r in range(3):
                    out[i, s, r] = frames[l, r, 0] * cx + frames[l, r, 1] * cy + frames[l, r, 2] * cz + frames[l, r, 3]
    return out


def sphere_world(qs: np.ndarray) -> np.ndarray:
    """(N, 7) rad -> (N, S, 3) m: world centres of the sphere model (as SphereModel.world_centres)."""
    parent, kind, origins, s_link, s_centre, _ = robot_tables()
    return _sphere_world(np.ascontiguousarray(qs, dtype=np.float64).reshape(-1, 7), parent, kind, origins, s_link,
                         s_centre)


@numba.njit(cache=True)
def obstacle_bound(world, s_radius, centres, radii):
    """(N, S, 3) sphere centres, (S,) radii, obstacles (M, 3), (M,) -> (N, M) lower bound of the clearance (m)."""
    n, s_count, m_count = world.shape[0], world.shape[1], centres.shape[0]
    out = np.empty((n, m_count))
    for i in range(n):
        for m in range(m_count):
            best = np.inf
            for s in range(s_count):
                dx = world[i, s, 0] - centres[m, 0]
                dy = world[i, s, 1] - centres[m, 1]
                dz = world[i, s, 2] - centres[m, 2]
                d = np.sqrt(dx * dx + dy * dy + dz * dz) - s_radius[s]
                if d < best:
                    best = d
            out[i, m] = best - radii[m]
    return out


@numba.njit(cache=True)
def pair_overlap(world, s_radius, sa, sb, starts, ends):
    """(N, P) bool: for each link pair p (sphere pairs sa/sb[starts[p]:ends[p]]), whether any two spheres overlap."""
    n, p_count = world.shape[0], starts.shape[0]
    out = np.zeros((n, p_count), dtype=np.bool_)
    for i in range(n):
        for p in range(p_count):
            for k in range(starts[p], ends[p]):
                a, b = sa[k], sb[k]
                dx = world[i, a, 0] - world[i, b, 0]
                dy = world[i, a, 1] - world[i, b, 1]
                dz = world[i, a, 2] - world[i, b, 2]
                rr = s_radius[a] + s_radius[b]
                if dx * dx + dy * dy + dz * dz < rr * rr:
                    out[i, p] = True
                    break
    return out


@numba.njit(cache=True)
def moving_clear(world, s_radius, u, taus, c, v, r, margin, margin_rate, margin_max, cap, cap_rate):
    """(J,) bool: the robot spheres at world[i] (n, S, 3), each at time taus[j] + u[i] (s), keep clear of every
    obstacle m (centre c[m] + t v[m], radius r[m]) by min(margin + margin_rate t, margin_max, cap[m] + cap_rate t) m.

    Pairs (i, s, m) that stay farther than margin_max from the obstacle's segment over all asked times are
    left out first; each departure then stops at its first violation."""
    n, s_count, m_count, j_count = world.shape[0], world.shape[1], c.shape[0], taus.shape[0]
    out = np.ones(j_count, dtype=np.bool_)
    if m_count == 0 or j_count == 0 or n == 0:
        return out
    t_lo, t_hi = taus.min() + u.min(), taus.max() + u.max()
    near_i = np.empty(n * s_count * m_count, dtype=np.int64)
    near_s = np.empty_like(near_i)
    near_m = np.empty_like(near_i)
    count = 0
    for m in range(m_count):
        ax, ay, az = c[m, 0] + t_lo * v[m, 0], c[m, 1] + t_lo * v[m, 1], c[m, 2] + t_lo * v[m, 2]
        dx, dy, dz = (t_hi - t_lo) * v[m, 0], (t_hi - t_lo) * v[m, 1], (t_hi - t_lo) * v[m, 2]
        dd = max(dx * dx + dy * dy + dz * dz, 1e-18)
        for i in range(n):
            for s in range(s_count):
                px, py, pz = world[i, s, 0] - ax, world[i, s, 1] - ay, world[i, s, 2] - az
                f = min(max((px * dx + py * dy + pz * dz) / dd, 0.0), 1.0)
                ex, ey, ez = px - f * dx, py - f * dy, pz - f * dz
                need = s_radius[s] + r[m] + margin_max
                if ex * ex + ey * ey + ez * ez < need * need:
                    near_i[count], near_s[count], near_m[count] = i, s, m
                    count += 1
    for j in range(j_count):
        for k in range(count):
            i, s, m = near_i[k], near_s[k], near_m[k]
            t = taus[j] + u[i]
            mg = min(margin + margin_rate * max(t, 0.0), margin_max, cap[m] + cap_rate * max(t, 0.0))
            qx = world[i, s, 0] - (c[m, 0] + t * v[m, 0])
            qy = world[i, s, 1] - (c[m, 1] + t * v[m, 1])
            qz = world[i, s, 2] - (c[m, 2] + t * v[m, 2])
            if np.sqrt(qx * qx + qy * qy + qz * qz) - s_radius[s] - r[m] - mg < 0.0:
                out[j] = False
                break
    return out
