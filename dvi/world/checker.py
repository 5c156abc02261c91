"""Collision checking of configurations, segments and paths against sphere, box and cylinder obstacles.

The sphere model gives a compiled lower bound on every robot-obstacle distance; only
configurations it cannot clear go to pybullet's exact mesh check (`dvi.world.clearance`). Self-collision is
checked the same way on the link pairs that can collide (the wrist pairs through the
certified table of `dvi.world.wrist`). Results are exact on the
meshes (up to the discretisation `resolution` of segments).
"""

from __future__ import annotations

import functools

import numpy as np

from dvi.world.clearance import mesh_distance, sphere_bound, touches
from dvi.world.fast import pair_overlap, sphere_world
from dvi.world.limits import within_limits
from dvi.world.obstacles import Obstacles, Solids
from dvi.world.panda import SELF_COLLISION_PAIRS, PandaWorld, shared_world
from dvi.world.paths import interpolate
from dvi.world.spheres import panda_spheres
from dvi.world.wrist import WRIST_BASE, WRIST_LINKS, wrist_clear

_WRIST_PAIRS = tuple((WRIST_BASE, link) for link in WRIST_LINKS)
_OTHER_PAIRS = tuple(p for p in SELF_COLLISION_PAIRS if p not in _WRIST_PAIRS)


@functools.cache
def _sphere_pairs() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sphere index pairs (sa, sb) of the non-wrist self-collision link pairs, with each pair's [start, end)."""
    model = panda_spheres()
    sa, sb, starts, ends = [], [], [], []
    for a, b in _OTHER_PAIRS:
        ia, ib = np.flatnonzero(model.link == a), np.flatnonzero(model.link == b)
        starts.append(len(sa))
        sa.extend(np.repeat(ia, len(ib)))
        sb.extend(np.tile(ib, len(ia)))
        ends.append(len(sa))
    return tuple(np.array(x, dtype=np.int64) for x in (sa, sb, starts, ends))


def self_collision_candidates(q: np.ndarray, world: np.ndarray | None = None) -> list[list[tuple[int, int]]]:
    """Per configuration of q (N, 7), the self-collision link pairs that need the exact check.

    The wrist pairs are cleared by the certified table of `dvi.world.wrist`, the others
    by the sphere model; pairs not listed are certainly apart. `world` may pass the
    sphere centres (N, S, 3) if already computed.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    model = panda_spheres()
    world = sphere_world(q) if world is None else world
    near = pair_overlap(world, model.radius, *_sphere_pairs())
    wrist_unsure = ~wrist_clear(q)
    out: list[list[tuple[int, int]]] = [[] for _ in range(len(q))]
    for i in np.flatnonzero(near.any(axis=1) | wrist_unsure):  # most configurations need no exact check
        pairs = [_OTHER_PAIRS[k] for k in np.flatnonzero(near[i])]
        out[i] = pairs + list(_WRIST_PAIRS) if wrist_unsure[i] else pairs
    return out


class CollisionChecker:
    """Exact checks against a fixed set of obstacles (a snapshot of the world).

    centres (M, 3) m, radii (M,) m, and `solids` (`Obstacles.solids`) for the boxes and cylinders among
    them (None: all spheres; `from_obstacles` takes both from an `Obstacles`); `margin` (m) inflates every
    obstacle (a box or cylinder by its Minkowski sum with a ball), so "free"
    means a clearance of at least `margin`. `self_collision` also rejects
    configurations whose non-adjacent links touch. `exact=False` settles obstacle checks on the
    conservative sphere model alone (a configuration it cannot clear counts as blocked): never wrong
    about "free", faster, and stricter near obstacles.
    """

    def __init__(
        self,
        centres: np.ndarray,
        radii: np.ndarray,
        margin: float = 0.0,
        self_collision: bool = True,
        world: PandaWorld | None = None,
        exact: bool = True,
        solids: Solids | None = None,
    ) -> None:
        self.exact = bool(exact)
        self.centres = np.asarray(centres, dtype=float).reshape(-1, 3)
        self.margin = float(margin)
        self.radii = np.asarray(radii, dtype=float).reshape(-1) + margin
        self.solids = solids
        self.self_collision = self_collision
        self.world = world or shared_world()
        self.exact_checks = 0  # configurations sent to pybullet, for benchmarks

    @classmethod
    def from_obstacles(cls, obstacles: Obstacles, margin: float = 0.0, **options) -> CollisionChecker:
        """The checker of `obstacles` where they are now (their shapes included); options as `__init__`."""
        return cls(obstacles.centres, obstacles.radii, margin, solids=obstacles.solids, **options)

    def configs_free(self, q: np.ndarray) -> np.ndarray:
        """(N, 7) rad -> (N,) bool: inside the datasheet limits, clear of every obstacle (and of itself)."""
        return self._free(q, stop_at_blocked=False)

    def _free(self, q: np.ndarray, stop_at_blocked: bool) -> np.ndarray:
        """`configs_free`; with `stop_at_blocked`, the exact checks end at the first blocked configuration
        (the rest of the answer is then meaningless: for all-or-nothing questions only)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        free = within_limits(q)
        world = sphere_world(q)
        unsure = sphere_bound(q, self.centres, self.radii, world, self.solids) < 0  # (N, M)
        if not self.exact and unsure.shape[1]:
            free &= ~unsure.any(axis=1)
            unsure = np.zeros_like(unsure)
        pairs = self_collision_candidates(q, world) if self.self_collision else [[] for _ in q]
        has_pairs = np.array([bool(p) for p in pairs], dtype=bool)
        for i in np.flatnonzero(free & (unsure.any(axis=1) | has_pairs)):
            self.exact_checks += 1
            m = np.flatnonzero(unsure[i])
            if len(m):  # `touches` places the arm at q[i]
                some = None if self.solids is None else self.solids.take(m)
                if touches(self.world, q[i], self.centres[m], self.radii[m], some):
                    free[i] = False
                    if stop_at_blocked:
                        break
                    continue
            else:
                self.world.set_q(q[i])
            if pairs[i] and self.world.self_collision_pairs(pairs[i]):
                free[i] = False
                if stop_at_blocked:
                    break
        return free

    def config_free(self, q: np.ndarray) -> bool:
        return bool(self.configs_free(np.asarray(q)[None])[0])

    def segment_free(self, q0: np.ndarray, q1: np.ndarray, resolution: float = 0.01) -> bool:
        """True when every configuration on the straight joint-space segment is free (steps <= resolution rad).

        Every 8th configuration is checked first and the exact checks stop at the first blocked one, so a
        blocked segment is refused after a few mesh queries; a free one costs what checking all of them does."""
        q = interpolate(q0, q1, resolution)
        coarse = np.zeros(len(q), dtype=bool)
        coarse[::8] = True
        coarse[-1] = True
        return bool(self._free(q[coarse], True).all() and self._free(q[~coarse], True).all())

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
        if self.solids is None:
            return min(self.world.sphere_distance(c, r - self.margin) for c, r in zip(self.centres, self.radii))
        return min(
            mesh_distance(self.world, c, r - self.margin, self.solids, m, 10.0)
            for m, (c, r) in enumerate(zip(self.centres, self.radii))
        )
