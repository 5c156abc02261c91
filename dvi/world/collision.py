"""GJK robot-obstacle distances with python-fcl on the Panda's collision hulls.

This is the control loop's d_obs (the paper's GJK distance): the same hulls that
pybullet uses, posed by the numpy forward kinematics, against sphere, box and cylinder obstacles.
"""

from __future__ import annotations

import fcl
import numpy as np

from dvi.world.kinematics import link_frames
from dvi.world.meshes import COLLISION_LINKS, link_hull
from dvi.world.obstacles import BOX, SPHERE, Solids


def _convex(link: int) -> fcl.Convex:
    verts, tris = link_hull(link)
    faces = np.hstack([np.full((len(tris), 1), 3), tris]).ravel()
    return fcl.Convex(verts.astype(float), len(tris), faces.astype(np.int32))


class FclRobot:
    """The Panda's hulls as fcl collision objects, for GJK distances to obstacles."""

    def __init__(self) -> None:
        self._objects = {link: fcl.CollisionObject(_convex(link), fcl.Transform()) for link in COLLISION_LINKS}
        self._request = fcl.DistanceRequest(enable_nearest_points=False, enable_signed_distance=True)

    def set_q(self, q: np.ndarray) -> None:
        """Pose every link hull at configuration q (7,) rad."""
        frames = link_frames(np.asarray(q, dtype=float)[None])[0]
        for link, obj in self._objects.items():
            t = np.eye(4) if link < 0 else frames[link]
            obj.setTransform(fcl.Transform(t[:3, :3], t[:3, 3]))

    def sphere_distances(self, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """(M, 3) m centres, (M,) m radii -> (M,) signed distance (m) from the posed arm."""
        out = np.empty(len(radii))
        for m, (c, r) in enumerate(zip(np.asarray(centres, float), np.asarray(radii, float))):
            sphere = fcl.CollisionObject(fcl.Sphere(float(r)), fcl.Transform(c))
            best = np.inf
            for obj in self._objects.values():
                result = fcl.DistanceResult()
                best = min(best, fcl.distance(obj, sphere, self._request, result))
            out[m] = best
        return out

    def _nearest(self, other: fcl.CollisionObject) -> float:
        best = np.inf
        for obj in self._objects.values():
            best = min(best, fcl.distance(obj, other, self._request, fcl.DistanceResult()))
        return best

    def solid_distances(self, centres: np.ndarray, radii: np.ndarray, solids: Solids) -> np.ndarray:
        """(M,) signed distance (m) from the posed arm to obstacles of any shape: centres (M, 3) m, radii (M,)
        m, the solids among them in `solids` (`Obstacles.solids`; what radii add to their radii grows them)."""
        centres = np.asarray(centres, float).reshape(-1, 3)
        radii = np.asarray(radii, float).reshape(-1)
        out = np.empty(len(radii))
        spheres = solids.shapes == SPHERE
        out[spheres] = self.sphere_distances(centres[spheres], radii[spheres])
        rots, pads = solids.rotations(), solids.pads(radii)
        for m in np.flatnonzero(solids.shapes != SPHERE):
            h = solids.sizes[m]
            # fcl's Box takes full lengths, its Cylinder (radius, length) is centred on its z axis
            geom = fcl.Box(*(2.0 * h)) if solids.shapes[m] == BOX else fcl.Cylinder(float(h[0]), 2.0 * float(h[2]))
            solid = fcl.CollisionObject(geom, fcl.Transform(rots[m], centres[m]))
            out[m] = self._nearest(solid) - pads[m]
        return out

    def distance(self, q: np.ndarray, centres: np.ndarray, radii: np.ndarray, solids: Solids | None = None) -> float:
        """Smallest signed robot-obstacle distance (m) at q; +inf with no obstacles. Every obstacle is a
        sphere unless `solids` (`Obstacles.solids`) says otherwise."""
        if len(radii) == 0:
            return float("inf")
        self.set_q(q)
        if solids is None:
            return float(self.sphere_distances(centres, radii).min())
        return float(self.solid_distances(centres, radii, solids).min())
