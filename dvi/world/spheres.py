"""A conservative sphere model of the Panda, for fast vectorised distance bounds.

Each link's convex hull lies inside a cylinder around its principal axis (radius
rho = the largest distance of a hull vertex from the axis, spanning the vertices'
axial extent). Spheres of radius sqrt(rho^2 + (h/2)^2) + margin placed every h
along that axis cover the whole cylinder, so the union of spheres contains the hull:
a sphere-model distance is a lower bound of the mesh distance, and "free" by spheres
means free by meshes.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from dvi.world.kinematics import link_frames
from dvi.world.meshes import COLLISION_LINKS, link_hull

SPACING = 0.05  # m between sphere centres along a link's axis
MARGIN = 0.002  # m added to every radius, above pybullet's hull margin


@dataclass(frozen=True)
class SphereModel:
    """S spheres: `link` (S,) pybullet link index, `centre` (S, 3) m in that link's frame, `radius` (S,) m."""

    link: np.ndarray
    centre: np.ndarray
    radius: np.ndarray

    def world_centres(self, q: np.ndarray) -> np.ndarray:
        """(N, 7) rad -> (N, S, 3) m: sphere centres in the world frame."""
        frames = link_frames(q)
        n = frames.shape[0]
        full = np.concatenate([np.broadcast_to(np.eye(4), (n, 1, 4, 4)), frames], axis=1)
        t = full[:, self.link + 1]  # index 0 of `full` is the base (link -1)
        return np.einsum("nsij,sj->nsi", t[:, :, :3, :3], self.centre) + t[:, :, :3, 3]

    def distance_lower_bound(self, q: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Lower bound of the robot-to-sphere distance, m.

        q (N, 7) rad, obstacle centres (M, 3) m and radii (M,) m -> (N, M); negative
        values mean the spheres overlap (the meshes may or may not).
        """
        world = self.world_centres(q)
        d = np.linalg.norm(world[:, :, None, :] - np.asarray(centres)[None, None], axis=-1)
        return (d - self.radius[None, :, None]).min(axis=1) - np.asarray(radii)[None, :]


def _link_spheres(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = vertices.mean(axis=0)
    _, _, vt = np.linalg.svd(vertices - mean, full_matrices=False)
    axis = vt[0]
    s = (vertices - mean) @ axis
    rho = np.linalg.norm((vertices - mean) - s[:, None] * axis, axis=1).max()
    count = max(1, int(np.ceil((s.max() - s.min()) / SPACING)) + 1)
    if count == 1:
        ts = np.array([(s.max() + s.min()) / 2])
        half = (s.max() - s.min()) / 2
    else:
        ts = np.linspace(s.min(), s.max(), count)
        half = (ts[1] - ts[0]) / 2
    radius = np.sqrt(rho**2 + half**2) + MARGIN
    return mean + ts[:, None] * axis, np.full(count, radius)


@functools.cache
def panda_spheres() -> SphereModel:
    """The sphere model of every collision link of the Panda (fingers open)."""
    links, centres, radii = [], [], []
    for link in COLLISION_LINKS:
        c, r = _link_spheres(link_hull(link)[0])
        links.append(np.full(len(r), link))
        centres.append(c)
        radii.append(r)
    return SphereModel(np.concatenate(links), np.concatenate(centres), np.concatenate(radii))
