"""Compiled (numba) kernels of the latent-graph planner: sphere-model node checks and lazy A*.

Node checks run the Panda's forward kinematics and the conservative sphere model
(`dvi.world.spheres`) inside the search, so a node is tested against today's
obstacles only when the search pops it (lazy masking): no per-node storage, about a
microsecond a node. Obstacles are capsules (a, b, r): a static sphere has a == b; a
moving one swept over a horizon runs from its centre now to where it will be.

Node states (int8): UNKNOWN 0, FREE 1 (sphere bound >= 0: certainly free of the
meshes), UNSURE 2 (some robot sphere overlaps an obstacle: the mesh may or may not;
treated as blocked until an exact check says otherwise), BLOCKED 3 (exactly checked).
"""

from __future__ import annotations

import heapq

import numba
import numpy as np

from dvi.world.fast import frames_into as _frames
from dvi.world.fast import robot_tables
from dvi.world.limits import Q_MAX, Q_MIN

UNKNOWN, FREE, UNSURE, BLOCKED = 0, 1, 2, 3


@numba.njit(cache=True)
def _seg_dist(x, y, z, a, b):
    """Distance from point (x, y, z) to segment a-b (3,)."""
    dx, dy, dz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    px, py, pz = x - a[0], y - a[1], z - a[2]
    ll = dx * dx + dy * dy + dz * dz
    s = 0.0
    if ll > 0.0:
        s = (px * dx + py * dy + pz * dz) / ll
        s = min(1.0, max(0.0, s))
    ex, ey, ez = px - s * dx, py - s * dy, pz - s * dz
    return np.sqrt(ex * ex + ey * ey + ez * ez)


@numba.njit(cache=True)
def sphere_bound(q, obs_a, obs_b, obs_r, parent, kind, origins, s_link, s_centre, s_radius, frames):
    """Smallest sphere-model clearance (m) of configuration q (7,) to the capsules; < 0 = spheres overlap."""
    _frames(q, parent, kind, origins, frames)
    best = np.inf
    for s in range(s_link.shape[0]):
        link = s_link[s]
        cx, cy, cz = s_centre[s, 0], s_centre[s, 1], s_centre[s, 2]
        if link < 0:
            x, y, z = cx, cy, cz
        else:
            x = frames[link, 0, 0] * cx + frames[link, 0, 1] * cy + frames[link, 0, 2] * cz + frames[link, 0, 3]
            y = frames[link, 1, 0] * cx + frames[link, 1, 1] * cy + frames[link, 1, 2] * cz + frames[link, 1, 3]
            z = frames[link, 2, 0] * cx + frames[link, 2, 1] * cy + frames[link, 2, 2] * cz + frames[link, 2, 3]
        for m in range(obs_r.shape[0]):
            d = _seg_dist(x, y, z, obs_a[m], obs_b[m]) - s_radius[s] - obs_r[m]
            if d < best:
                best = d
    return best


@numba.njit(cache=True)
def _node_state(q, q_min, q_max, obs_a, obs_b, obs_r, parent, kind, origins, s_link, s_centre, s_radius, frames):
    for j in range(7):
        if q[j] < q_min[j] or q[j] > q_max[j]:
            return BLOCKED
    if obs_r.shape[0] == 0:
        return FREE
    if sphere_bound(q, obs_a, obs_b, obs_r, parent, kind, origins, s_link, s_centre, s_radius, frames) >= 0.0:
        return FREE
    return UNSURE


@numba.njit(cache=True)
def node_states(qs, obs_a, obs_b, obs_r, parent, kind, origins, s_link, s_centre, s_radius, q_min, q_max):
    """States (N,) int8 of every row of qs (N, 7): FREE, UNSURE or BLOCKED (outside the limits)."""
    out = np.empty(qs.shape[0], dtype=np.int8)
    frames = np.empty((12, 4, 4))
    for i in range(qs.shape[0]):
        out[i] = _node_state(
            qs[i], q_min, q_max, obs_a, obs_b, obs_r, parent, kind, origins, s_link, s_centre, s_radius, frames
        )
    return out


@numba.njit(cache=True)
def _heuristic(x, n, goal_x):
    best = np.inf
    for g in range(goal_x.shape[0]):
        acc = 0.0
        for d in range(x.shape[1]):
            t = x[n, d] - goal_x[g, d]
            acc += t * t
        if acc < best:
            best = acc
    return np.sqrt(best)


@numba.njit(cache=True)
def astar(
    indptr,
    indices,
    weights,
    x,
    qs,
    state,
    edge_blocked,
    sources,
    source_cost,
    is_goal,
    goal_cost,
    goal_x,
    obs_a,
    obs_b,
    obs_r,
    parent_t,
    kind,
    origins,
    s_link,
    s_centre,
    s_radius,
    q_min,
    q_max,
    max_expansions,
    h_weight=1.0,
):
    """Multi-source, multi-goal (weighted) A* with lazy node checks.

    Costs: edge e costs weights[e]; starting at sources[i] costs source_cost[i]; ending at a goal
    node n costs goal_cost[n]. The heuristic is the distance in x (N, D) to the nearest goal_x row,
    admissible when weights are distances in x; `h_weight` > 1 inflates it (weighted A*: fewer
    expansions, a path at most h_weight times the shortest). Nodes are checked (into `state`) when popped; edges
    with edge_blocked[e] are skipped. Returns (path nodes from source to goal, expansions); an empty
    path when no goal is reachable within max_expansions.
    """
    n = indptr.shape[0] - 1
    g = np.full(n, np.inf)
    h = np.full(n, -1.0)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    frames = np.empty((12, 4, 4))
    heap = [(0.0, np.int64(0))]
    heap.pop()
    for i in range(sources.shape[0]):
        s = sources[i]
        if source_cost[i] < g[s]:
            g[s] = source_cost[i]
            h[s] = _heuristic(x, s, goal_x)
            heapq.heappush(heap, (g[s] + h_weight * h[s], np.int64(s)))
    expansions = 0
    end = -1
    while len(heap) > 0 and expansions < max_expansions:
        _f, u = heapq.heappop(heap)
        if u >= n:  # a terminal entry: goal node u - n, reached at its optimal total cost
            end = u - n
            break
        if closed[u]:
            continue
        if state[u] == UNKNOWN:
            state[u] = _node_state(
                qs[u], q_min, q_max, obs_a, obs_b, obs_r, parent_t, kind, origins, s_link, s_centre, s_radius, frames
            )
        if state[u] != FREE:
            closed[u] = True
            continue
        closed[u] = True
        expansions += 1
        gu = g[u]
        if is_goal[u]:
            heapq.heappush(heap, (gu + goal_cost[u], np.int64(u + n)))
        for e in range(indptr[u], indptr[u + 1]):
            if edge_blocked[e]:
                continue
            v = indices[e]
            if closed[v] or state[v] >= UNSURE:
                continue
            ng = gu + weights[e]
            if ng < g[v]:
                g[v] = ng
                parent[v] = u
                if h[v] < 0.0:
                    h[v] = _heuristic(x, v, goal_x)
                heapq.heappush(heap, (ng + h_weight * h[v], np.int64(v)))
    if end < 0:
        return np.zeros(0, dtype=np.int64), expansions
    count = 0
    v = end
    while v >= 0:
        count += 1
        v = parent[v]
    path = np.empty(count, dtype=np.int64)
    v = end
    for i in range(count - 1, -1, -1):
        path[i] = v
        v = parent[v]
    return path, expansions


def states_of(qs: np.ndarray, a: np.ndarray, b: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(N,) int8 node states of configurations qs (N, 7) against capsules (vectorised full mask)."""
    parent, kind, origins, s_link, s_centre, s_radius = robot_tables()
    return node_states(
        np.ascontiguousarray(qs, dtype=np.float64),
        a,
        b,
        r,
        parent,
        kind,
        origins,
        s_link,
        s_centre,
        s_radius,
        Q_MIN,
        Q_MAX,
    )
