"""Compiled (numba) kinematics of the Panda and its sphere model, for hot loops.

`frames_into` is the forward kinematics of `dvi.world.kinematics` for one
configuration without numpy overhead; `sphere_world` poses the sphere model for a
batch. Both are checked against the numpy versions in tests. `moving_clear` and
`straight_departures` are the checks against moving spheres that `dvi.planners.timed`
times its motions with (tested there against plain numpy and against `time_route`); they see every
obstacle as its bounding sphere (conservative). `solid_bound` is `obstacle_bound` for boxes and cylinders.
"""

from __future__ import annotations

import functools

import numba
import numpy as np

from dvi.world.kinematics import JOINTS, ORIGINS
from dvi.world.limits import FINGER_OPENING
from dvi.world.spheres import panda_spheres
from dvi.world.timing import trapezoid_samples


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
    """World frames (12, 4, 4) of one configuration q (7,) into `out`. The frames are rigid transforms (last
    row 0 0 0 1), so only their top three rows are multiplied."""
    for i in range(12):
        p = parent[i]
        for r in range(3):
            for c in range(4):
                if p < 0:
                    acc = origins[i, r, c]
                else:
                    acc = (
                        out[p, r, 0] * origins[i, 0, c]
                        + out[p, r, 1] * origins[i, 1, c]
                        + out[p, r, 2] * origins[i, 2, c]
                    )
                    if c == 3:
                        acc += out[p, r, 3]
                out[i, r, c] = acc
        out[i, 3, 0], out[i, 3, 1], out[i, 3, 2], out[i, 3, 3] = 0.0, 0.0, 0.0, 1.0
        if kind[i] == 1:  # revolute about local z: right-multiply by Rz(q)
            cq, sq = np.cos(q[i]), np.sin(q[i])
            for r in range(3):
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
            link = s_link[s]
            cx, cy, cz = s_centre[s, 0], s_centre[s, 1], s_centre[s, 2]
            if link < 0:
                out[i, s, 0], out[i, s, 1], out[i, s, 2] = cx, cy, cz
            else:
                for r in range(3):
                    out[i, s, r] = (
                        frames[link, r, 0] * cx + frames[link, r, 1] * cy + frames[link, r, 2] * cz + frames[link, r, 3]
                    )
    return out


def model_world(qs: np.ndarray, s_link: np.ndarray, s_centre: np.ndarray) -> np.ndarray:
    """(N, 7) rad -> (N, S, 3) m: world centres of the spheres s_centre (S, 3) m fixed in links s_link (S,)
    (pybullet link index, -1: the base); the one definition of the model's world centres."""
    parent, kind, origins = robot_tables()[:3]
    return _sphere_world(
        np.ascontiguousarray(qs, dtype=np.float64).reshape(-1, 7),
        parent,
        kind,
        origins,
        np.ascontiguousarray(s_link, dtype=np.int64),
        np.ascontiguousarray(s_centre, dtype=np.float64),
    )


def sphere_world(qs: np.ndarray) -> np.ndarray:
    """(N, 7) rad -> (N, S, 3) m: world centres of the Panda's sphere model (`panda_spheres`)."""
    _, _, _, s_link, s_centre, _ = robot_tables()
    return model_world(qs, s_link, s_centre)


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
def local_distance(lx, ly, lz, shape, hx, hy, hz):
    """Signed distance (m, negative inside) from a point (lx, ly, lz) in an obstacle's own frame to its core: a
    sphere's centre point, a box (half-extents hx, hy, hz) or a cylinder (radius hx, half-length hz along z);
    `dvi.world.obstacles.local_distances` in scalar form."""
    if shape == 1:
        qx, qy, qz = abs(lx) - hx, abs(ly) - hy, abs(lz) - hz
        ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
        return np.sqrt(ox * ox + oy * oy + oz * oz) + min(max(qx, max(qy, qz)), 0.0)
    if shape == 2:
        qr, qa = np.sqrt(lx * lx + ly * ly) - hx, abs(lz) - hz
        orr, oa = max(qr, 0.0), max(qa, 0.0)
        return np.sqrt(orr * orr + oa * oa) + min(max(qr, qa), 0.0)
    return np.sqrt(lx * lx + ly * ly + lz * lz)


@numba.njit(cache=True)
def solid_bound(world, s_radius, centres, pads, shapes, sizes, rots):
    """`obstacle_bound` for obstacles of any shape: (N, S, 3) sphere centres, (S,) radii, obstacle centres (M, 3),
    pads (M,) (`Solids.pads`), shapes (M,), sizes (M, 3), rotations (M, 3, 3) world_R_obstacle -> (N, M) lower
    bound of the clearance (m). Spheres take `obstacle_bound`'s arithmetic, so their values are the same."""
    n, s_count, m_count = world.shape[0], world.shape[1], centres.shape[0]
    out = np.empty((n, m_count))
    for i in range(n):
        for m in range(m_count):
            best = np.inf
            shape = shapes[m]
            for s in range(s_count):
                dx = world[i, s, 0] - centres[m, 0]
                dy = world[i, s, 1] - centres[m, 1]
                dz = world[i, s, 2] - centres[m, 2]
                if shape == 0:
                    d = np.sqrt(dx * dx + dy * dy + dz * dz) - s_radius[s]
                else:  # into the obstacle's frame: local = R^T (p - c)
                    lx = rots[m, 0, 0] * dx + rots[m, 1, 0] * dy + rots[m, 2, 0] * dz
                    ly = rots[m, 0, 1] * dx + rots[m, 1, 1] * dy + rots[m, 2, 1] * dz
                    lz = rots[m, 0, 2] * dx + rots[m, 1, 2] * dy + rots[m, 2, 2] * dz
                    d = local_distance(lx, ly, lz, shape, sizes[m, 0], sizes[m, 1], sizes[m, 2]) - s_radius[s]
                if d < best:
                    best = d
            out[i, m] = best - pads[m]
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
def _near_pairs(world, s_radius, t_lo, t_hi, c, v, r, margin_max):
    """Pairs (i, s, m) of sample i's robot sphere s and obstacle m that come within margin_max of each other
    at some time in [t_lo, t_hi] s (the obstacle's swept segment): (3, count) indices."""
    n, s_count, m_count = world.shape[0], world.shape[1], c.shape[0]
    near = np.empty((3, n * s_count * m_count), dtype=np.int64)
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
                    near[0, count], near[1, count], near[2, count] = i, s, m
                    count += 1
    return near[:, :count]


@numba.njit(cache=True)
def _clear_at(world, s_radius, u, tau, near, c, v, r, margin, margin_rate, margin_max, cap, cap_rate):
    """Whether the motion departing at tau keeps the margin on the `near` pairs (stops at the first violation)."""
    for k in range(near.shape[1]):
        i, s, m = near[0, k], near[1, k], near[2, k]
        t = tau + u[i]
        mg = min(margin + margin_rate * max(t, 0.0), margin_max, cap[m] + cap_rate * max(t, 0.0))
        qx = world[i, s, 0] - (c[m, 0] + t * v[m, 0])
        qy = world[i, s, 1] - (c[m, 1] + t * v[m, 1])
        qz = world[i, s, 2] - (c[m, 2] + t * v[m, 2])
        if np.sqrt(qx * qx + qy * qy + qz * qz) - s_radius[s] - r[m] - mg < 0.0:
            return False
    return True


@numba.njit(cache=True)
def moving_clear(world, s_radius, u, taus, c, v, r, margin, margin_rate, margin_max, cap, cap_rate):
    """(J,) bool: the robot spheres at world[i] (n, S, 3), each at time taus[j] + u[i] (s), keep clear of every
    obstacle m (centre c[m] + t v[m], radius r[m]) by min(margin + margin_rate t, margin_max, cap[m] + cap_rate t) m.

    Pairs (i, s, m) that stay farther than margin_max from the obstacle's segment over all asked times are
    left out first; each departure then stops at its first violation."""
    j_count = taus.shape[0]
    out = np.ones(j_count, dtype=np.bool_)
    if c.shape[0] == 0 or j_count == 0 or world.shape[0] == 0:
        return out
    near = _near_pairs(world, s_radius, taus.min() + u.min(), taus.max() + u.max(), c, v, r, margin_max)
    for j in range(j_count):
        out[j] = _clear_at(world, s_radius, u, taus[j], near, c, v, r, margin, margin_rate, margin_max, cap, cap_rate)
    return out


#: `straight_departures` checks every this many samples of a segment before all of them: most moves are
#: blocked at every departure, and a coarse pass finds that without the kinematics of every sample (the
#: stride was chosen on captured selection calls, docs/history.md).
STRIDE = 16


@numba.njit(cache=True)
def straight_departures(
    q0,
    goals,
    vs,
    acc,
    duration,
    resolution,
    max_dt,
    deps,
    fine,
    rest_dt,
    hold,
    horizon,
    c,
    v,
    r,
    margin,
    margin_rate,
    margin_max,
    cap,
    cap_rate,
    tables,
    stride=STRIDE,
):
    """Per goal k of goals (K, 7): the earliest of the departure times deps (J,) s, ascending, at which the
    straight rest-to-rest move q0 -> goals[k] (trapezoid vs, acc, duration (K,) of `segment_profiles`,
    sampled as `dvi.world.timing.straight_samples`) keeps clear of the moving obstacles (as `moving_clear`,
    margins capped by cap (M,) m) and arrives by `horizon` s, and then its goal stays clear at rest on
    the times fine (F,) s (step rest_dt) from its arrival to hold[k] s (margins not capped). Returns the
    departures (K,) s and the arrivals (K,) s, -1 where none.

    The caller passes only departures the start allows (a wait there is clear until then); `tables` are
    `robot_tables()`. Each departure is checked on every `stride`-th sample (and the last) before all of them:
    the same answers, with the kinematics of every sample computed only for a goal whose move one
    departure passes on those."""
    parent, kind, origins, s_link, s_centre, s_radius = tables
    k_count, j_count, f_count = goals.shape[0], deps.shape[0], fine.shape[0]
    out = np.full(k_count, -1.0)
    arrive = np.full(k_count, -1.0)
    no_cap = np.full(c.shape[0], np.inf)
    zero = np.zeros(1)
    for k in range(k_count):
        d = goals[k] - q0
        span = 0.0
        for a in range(7):
            span = max(span, abs(d[a]))
        if span <= 1e-12:
            u, s = zero, zero
            move = 0.0
        else:
            u, s = trapezoid_samples(span, vs[k], acc[k], duration[k], resolution, max_dt)
            move = u[-1]
        last = 0
        while last < j_count and deps[last] + move <= horizon + 1e-9:
            last += 1
        if last == 0:
            continue
        n = u.shape[0]
        q = np.empty((n, 7))
        for i in range(n):
            for a in range(7):
                q[i, a] = q0[a] + s[i] * d[a]
        t_lo, t_hi = deps[0], deps[last - 1] + move
        # A departure that fails on some of the samples fails on all of them: most moves among the obstacles are
        # blocked at every departure, and the kinematics of all their samples is most of the cost.
        sub = np.unique(np.append(np.arange(0, n, max(stride, 1)), n - 1))
        coarse = sub.shape[0] < n
        world_c = _sphere_world(q[sub], parent, kind, origins, s_link, s_centre)
        near_c = _near_pairs(world_c, s_radius, t_lo, t_hi, c, v, r, margin_max)
        u_c = u[sub]
        world = world_c
        near = near_c
        full = not coarse
        rest = world_c[-1:]
        rest_near = _near_pairs(rest, s_radius, fine[0], fine[-1], c, v, r, margin_max)
        rest_ok = np.zeros(f_count, dtype=np.int8)  # 0 unknown, 1 clear, -1 blocked
        for j in range(last):
            if coarse and not _clear_at(
                world_c, s_radius, u_c, deps[j], near_c, c, v, r, margin, margin_rate, margin_max, cap, cap_rate
            ):
                continue
            if not full:
                world = _sphere_world(q, parent, kind, origins, s_link, s_centre)
                near = _near_pairs(world, s_radius, t_lo, t_hi, c, v, r, margin_max)
                full = True
            if not _clear_at(
                world, s_radius, u, deps[j], near, c, v, r, margin, margin_rate, margin_max, cap, cap_rate
            ):
                continue
            arrival = deps[j] + move
            until = max(hold[k], arrival) + 1e-9
            ok = True
            f = int(np.floor(arrival / rest_dt + 1e-9))
            while f < f_count and fine[f] <= until:
                if rest_ok[f] == 0:
                    clear = _clear_at(
                        rest,
                        s_radius,
                        zero,
                        fine[f],
                        rest_near,
                        c,
                        v,
                        r,
                        margin,
                        margin_rate,
                        margin_max,
                        no_cap,
                        cap_rate,
                    )
                    rest_ok[f] = 1 if clear else -1
                if rest_ok[f] < 0:
                    ok = False
                    break
                f += 1
            if ok:
                out[k], arrive[k] = deps[j], arrival
                break
    return out, arrive
