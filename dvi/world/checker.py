"""Collision checking of configurations, segments and paths against sphere obstacles.

The sphere model gives a vectorised lower bound on every robot-obstacle distance;
only configurations it cannot clear go to pybullet's exact mesh check. Self-collision
is checked the same way on the non-adjacent link pairs. Results are exact on the
meshes (up to the discretisation `resolution` of segments).
"""

from __future__ import annotations

import functools

import numpy as np

from dvi.world.limits import within_limits
from dvi.world.panda import SELF_COLLISION_PAIRS, PandaWorld
from dvi.world.spheres import panda_spheres


@functools.cache
def _sphere_pair_index() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sphere index pairs (a, b) of every self-collision link pair, grouped by link pair, and group starts."""
    model = panda_spheres()
    sa, sb, starts = [], [], []
    for a, b in SELF_COLLISION_PAIRS:
        ia, ib = np.flatnonzero(model.link == a), np.flatnonzero(model.link == b)
        starts.append(len(sa))
        sa.extend(np.repeat(ia, len(ib)))
        sb.extend(np.tile(ib, len(ia)))
    return np.array(sa), np.array(sb), np.array(starts)


def self_collision_candidates(q: np.ndarray, centres: np.ndarray | None = None) -> list[list[tuple[int, int]]]:
    """Per configuration of q (N, 7), the self-collision link pairs whose bounding spheres overlap.

    Pairs not listed are certainly apart; listed ones need the exact check.
    """
    model = panda_spheres()
    sa, sb, starts = _sphere_pair_index()
    c = model.world_centres(q) if centres is None else centres
    gap = np.linalg.norm(c[:, sa] - c[:, sb], axis=-1) - model.radius[sa] - model.radius[sb]
    near = np.minimum.reduceat(gap, starts, axis=1) < 0
    return [[SELF_COLLISION_PAIRS[k] for k in np.flatnonzero(row)] for row in near]


def interpolate(q0: np.ndarray, q1: np.ndarray, resolution: float) -> np.ndarray:
    """(K, 7) configurations from q0 to q1 inclusive, no joint moving more than `resolution` rad a step."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    steps = max(1, int(np.ceil(np.abs(q1 - q0).max() / resolution)))
    s = np.linspace(0.0, 1.0, steps + 1)[:, None]
    return q0 + s * (q1 - q0)


class CollisionChecker:
    """Exact checks against a fixed set of sphere obstacles (a snapshot of the world).

    centres (M, 3) m, radii (M,) m; `margin` (m) inflates every obstacle, so "free"
    means a clearance of at least `margin`. `self_collision` also rejects
    configurations whose non-adjacent links touch.
    """

    def __init__(
        self,
        centres: np.ndarray,
        radii: np.ndarray,
        margin: float = 0.0,
        self_collision: bool = True,
        world: PandaWorld | None = None,
    ) -> None:
        self.centres = np.asarray(centres, dtype=float).reshape(-1, 3)
        self.margin = float(margin)
        self.radii = np.asarray(radii, dtype=float).reshape(-1) + margin
        self.self_collision = self_collision
        self.world = world or PandaWorld()
        self.model = panda_spheres()
        self.exact_checks = 0  # configurations sent to pybullet, for benchmarks

    def configs_free(self, q: np.ndarray) -> np.ndarray:
        """(N, 7) rad -> (N,) bool: inside the datasheet limits, clear of every obstacle (and of itself)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        free = within_limits(q)
        centres = self.model.world_centres(q)
        if len(self.radii):
            d = np.linalg.norm(centres[:, :, None, :] - self.centres[None, None], axis=-1)
            bound = (d - self.model.radius[None, :, None]).min(axis=1) - self.radii[None, :]  # (N, M)
            unsure = bound < 0
        else:
            unsure = np.zeros((len(q), 0), dtype=bool)
        pairs = self_collision_candidates(q, centres) if self.self_collision else [[] for _ in q]
        for i in range(len(q)):
            if not free[i] or (not unsure[i].any() and not pairs[i]):
                continue
            self.world.set_q(q[i])
            self.exact_checks += 1
            for m in np.flatnonzero(unsure[i]):
                if self.world.sphere_collides(self.centres[m], self.radii[m]):
                    free[i] = False
                    break
            if free[i] and pairs[i] and self.world.self_collision_pairs(pairs[i]):
                free[i] = False
        return free

    def config_free(self, q: np.ndarray) -> bool:
        return bool(self.configs_free(np.asarray(q)[None])[0])

    def segment_free(self, q0: np.ndarray, q1: np.ndarray, resolution: float = 0.01) -> bool:
        """True when every configuration on the straight joint-space segment is free (steps <= resolution rad)."""
        return bool(self.configs_free(interpolate(q0, q1, resolution)).all())

    def first_blocked_segment(self, path: np.ndarray, resolution: float = 0.01) -> int:
        """Index k of the first blocked segment path[k] -> path[k+1] of a (K, 7) path; -1 if all are free."""
        path = np.asarray(path, dtype=float)
        if len(path) == 1:
            return -1 if self.config_free(path[0]) else 0
        for k in range(len(path) - 1):
            if not self.segment_free(path[k], path[k + 1], resolution):
                return k
        return -1

    def path_free(self, path: np.ndarray, resolution: float = 0.01) -> bool:
        return self.first_blocked_segment(path, resolution) < 0

    def clearance(self, q: np.ndarray) -> float:
        """Exact mesh distance (m) from the arm at q (7,) to the nearest (uninflated) obstacle; inf if none."""
        if not len(self.radii):
            return float("inf")
        self.world.set_q(q)
        return min(self.world.sphere_distance(c, r - self.margin) for c, r in zip(self.centres, self.radii))
