"""A conservative sphere model of the Panda, for fast vectorised distance bounds.

Each link's convex hull is cut into slabs of width h across its principal axis. The
part of a convex hull inside a slab is a convex polytope whose vertices are hull
vertices inside the slab or crossings of hull edges with the slab's two planes; the
sphere centred on the axis in the middle of the slab, with radius the largest
distance to those points (+ a margin), contains that polytope. So the union of the
spheres contains the hull: a sphere-model distance is a lower bound of the mesh
distance, and "free" by spheres means free by meshes.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import numpy as np

from dvi.world.meshes import COLLISION_LINKS, link_hull

SPACING = 0.04  # m, slab width along a link's axis (one sphere a slab)
MARGIN = 0.002  # m added to every radius, above pybullet's hull margin


@dataclass(frozen=True)
class SphereModel:
    """S spheres: `link` (S,) pybullet link index, `centre` (S, 3) m in that link's frame, `radius` (S,) m."""

    link: np.ndarray
    centre: np.ndarray
    radius: np.ndarray

    def world_centres(self, q: np.ndarray) -> np.ndarray:
        """(N, 7) rad -> (N, S, 3) m: sphere centres in the world frame (`dvi.world.fast.model_world`).
        Gaps to obstacle spheres: `dvi.world.clearance.sphere_gaps`."""
        from dvi.world.fast import model_world  # cycle: dvi.world.fast imports this module

        return model_world(q, self.link, self.centre)


def _link_spheres(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = vertices.mean(axis=0)
    _, _, vt = np.linalg.svd(vertices - mean, full_matrices=False)
    axis = vt[0]
    s = (vertices - mean) @ axis
    count = max(1, int(np.ceil((s.max() - s.min()) / SPACING)))
    bounds = np.linspace(s.min(), s.max(), count + 1)
    edges = np.unique(
        np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1), axis=0
    )
    ea, eb = vertices[edges[:, 0]], vertices[edges[:, 1]]
    sa, sb = s[edges[:, 0]], s[edges[:, 1]]
    centres, radii = [], []
    for lo, hi in itertools.pairwise(bounds):
        pts = [vertices[(s >= lo) & (s <= hi)]]
        for plane in (lo, hi):  # crossings of hull edges with the slab's planes
            cross = (np.minimum(sa, sb) <= plane) & (np.maximum(sa, sb) >= plane) & (sa != sb)
            w = (plane - sa[cross]) / (sb[cross] - sa[cross])
            pts.append(ea[cross] + w[:, None] * (eb[cross] - ea[cross]))
        pts = np.concatenate(pts)
        centre = mean + (lo + hi) / 2 * axis
        centres.append(centre)
        radii.append(np.linalg.norm(pts - centre, axis=1).max() + MARGIN)
    return np.array(centres), np.array(radii)


@functools.cache
def panda_spheres() -> SphereModel:
    """The sphere model of every collision link of the Panda (fingers open)."""
    links, centres, radii = [], [], []
    for link in COLLISION_LINKS:
        c, r = _link_spheres(*link_hull(link))
        links.append(np.full(len(r), link))
        centres.append(c)
        radii.append(r)
    return SphereModel(np.concatenate(links), np.concatenate(centres), np.concatenate(radii))
