"""The Panda's collision meshes, as convex hulls in each link's frame.

pybullet turns each collision `.obj` of the URDF into the convex hull of its
vertices, so the hull *is* the geometry that pybullet checks against; python-fcl
and the sphere model are built from the same hulls.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from dvi.world._quiet import quiet_stdout

with quiet_stdout():
    import pybullet_data
from scipy.spatial import ConvexHull

MESH_DIR = Path(pybullet_data.getDataPath()) / "franka_panda" / "meshes" / "collision"

#: pybullet link index -> collision mesh file (-1 is the base, panda_link0).
LINK_MESHES = {
    -1: "link0.obj",
    0: "link1.obj",
    1: "link2.obj",
    2: "link3.obj",
    3: "link4.obj",
    4: "link5.obj",
    5: "link6.obj",
    6: "link7.obj",
    8: "hand.obj",
    9: "finger.obj",
    10: "finger.obj",
}
#: Links with collision geometry, in a fixed order used by every vectorised routine.
COLLISION_LINKS = tuple(LINK_MESHES)


def _read_obj_vertices(path: Path) -> np.ndarray:
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    return np.asarray(rows, dtype=float)


@functools.cache
def link_hull(link: int) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull of link `link` in its own frame: (vertices (V, 3) m, triangles (F, 3) int)."""
    verts = _read_obj_vertices(MESH_DIR / LINK_MESHES[link])
    if link == 10:  # the right finger's collision origin is turned by pi about z
        verts = verts * np.array([-1.0, -1.0, 1.0])
    hull = ConvexHull(verts)
    used = np.unique(hull.simplices)
    remap = np.full(len(verts), -1)
    remap[used] = np.arange(len(used))
    return verts[used], remap[hull.simplices]
