"""The Panda in its own pybullet DIRECT client: exact mesh distances and self-collision.

Each `PandaWorld` owns one client, so several can live in one process or one per
worker process. Distances are pybullet's GJK/EPA on the URDF's collision hulls.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np

from dvi.world._quiet import quiet_stdout

with quiet_stdout():
    import pybullet
    import pybullet_data
    from pybullet_utils.bullet_client import BulletClient

import contextlib

from dvi.world.limits import FINGER_OPENING
from dvi.world.meshes import COLLISION_LINKS
from dvi.world.obstacles import BOX, CYLINDER, SHAPE_NAMES

ARM_JOINTS = list(range(7))
FINGER_JOINTS = [9, 10]
PROBE_RADIUS = 1e-4  # m; the probe sphere that stands for a point obstacle
MAX_SOLID_PROBES = 256  # box and cylinder probes kept per world (one per size); past it they are rebuilt


def _chain_distance(a: int, b: int) -> int:
    """Joints between links a and b along the chain (both fingers hang off the hand)."""
    order = {-1: 0, 0: 1, 1: 2, 2: 3, 3: 4, 4: 5, 5: 6, 6: 7, 8: 8, 9: 9, 10: 9}
    return abs(order[a] - order[b])


#: Non-adjacent link pairs (more than one joint apart along the chain).
NON_ADJACENT_PAIRS = tuple((a, b) for a, b in itertools.combinations(COLLISION_LINKS, 2) if _chain_distance(a, b) >= 2)

#: Non-adjacent pairs that never touched in 20,000 uniform configurations over the whole
#: datasheet range (MoveIt Setup Assistant's "never in collision" rule, 4 us a query
#: saved for each): link3 and link4 reach nothing, link7 never meets the fingers, ...
#: Adjacent links touch at every configuration and are left out too.
NEVER_COLLIDING_PAIRS = (
    (-1, 1),
    (-1, 2),
    (-1, 3),
    (0, 2),
    (0, 3),
    (1, 3),
    (2, 4),
    (2, 5),
    (2, 6),
    (2, 8),
    (2, 9),
    (2, 10),
    (3, 5),
    (3, 6),
    (3, 8),
    (3, 9),
    (3, 10),
    (5, 8),
    (5, 9),
    (5, 10),
    (6, 9),
    (6, 10),
)

#: The link pairs checked for self-collision (22 of the 44 non-adjacent ones).
SELF_COLLISION_PAIRS = tuple(p for p in NON_ADJACENT_PAIRS if p not in NEVER_COLLIDING_PAIRS)


class PandaWorld:
    """A fixed-base Panda at the origin in a private pybullet DIRECT client."""

    def __init__(self) -> None:
        with quiet_stdout():
            self.client = BulletClient(connection_mode=pybullet.DIRECT)
        self.client.setAdditionalSearchPath(pybullet_data.getDataPath())
        self.robot = self.client.loadURDF("franka_panda/panda.urdf", useFixedBase=True)
        shape = self.client.createCollisionShape(pybullet.GEOM_SPHERE, radius=PROBE_RADIUS)
        self.probe = self.client.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape)
        self._solids: dict[tuple[int, float, float, float], int] = {}
        self.set_q(np.zeros(7))

    def close(self) -> None:
        with contextlib.suppress(pybullet.error):
            self.client.disconnect()

    def set_q(self, q: np.ndarray) -> None:
        """Place the arm at q (7,) rad, fingers open."""
        values = [[float(x)] for x in q] + [[FINGER_OPENING], [FINGER_OPENING]]
        self.client.resetJointStatesMultiDof(self.robot, ARM_JOINTS + FINGER_JOINTS, values)

    def link_pose(self, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) m and quaternion (4,) xyzw of link `link`'s frame."""
        state = self.client.getLinkState(self.robot, link, computeForwardKinematics=True)
        return np.array(state[4]), np.array(state[5])

    def point_distance(self, point: np.ndarray, max_distance: float = 10.0) -> float:
        """Signed distance (m) from the arm's meshes to a point; inf beyond `max_distance`."""
        self.client.resetBasePositionAndOrientation(self.probe, [float(x) for x in point], [0, 0, 0, 1])
        contacts = self.client.getClosestPoints(self.robot, self.probe, max_distance + PROBE_RADIUS)
        if not contacts:
            return float("inf")
        return min(c[8] for c in contacts) + PROBE_RADIUS

    def sphere_distance(self, centre: np.ndarray, radius: float, max_distance: float = 10.0) -> float:
        """Signed distance (m) from the arm's meshes to a sphere (negative = penetration)."""
        return self.point_distance(centre, max_distance + radius) - radius

    def _solid_probe(self, shape: int, size: np.ndarray) -> int:
        """The probe body of a box (half-extents `size`) or cylinder (radius size[0], half-length size[2])."""
        key = (int(shape), *(float(x) for x in size))
        body = self._solids.get(key)
        if body is not None:
            return body
        if len(self._solids) >= MAX_SOLID_PROBES:
            for old in self._solids.values():
                self.client.removeBody(old)
            self._solids.clear()
        if shape == BOX:
            col = self.client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[float(x) for x in size])
        elif shape == CYLINDER:  # pybullet's cylinder is centred on its z axis, `height` its full length
            col = self.client.createCollisionShape(
                pybullet.GEOM_CYLINDER, radius=float(size[0]), height=2.0 * float(size[2])
            )
        else:
            raise ValueError(
                f"no solid probe for shape {shape}; valid: {BOX} ({SHAPE_NAMES[BOX]}), "
                f"{CYLINDER} ({SHAPE_NAMES[CYLINDER]})"
            )
        body = self.client.createMultiBody(baseMass=0, baseCollisionShapeIndex=col)
        # pybullet keeps a 1 mm margin inside boxes and cylinders, rounding their edges (0.7 mm short at a
        # corner); without it they are exact
        self.client.changeDynamics(body, -1, collisionMargin=0.0)
        self._solids[key] = body
        return body

    def solid_distance(
        self, shape: int, centre: np.ndarray, size: np.ndarray, quat: np.ndarray, max_distance: float = 10.0
    ) -> float:
        """Signed distance (m, negative = penetration) from the arm's meshes to a box (`BOX`, half-extents
        size (3,) m) or cylinder (`CYLINDER`, radius size[0], half-length size[2] along its z) centred at
        `centre` (3,) m with orientation quat (4,) [x, y, z, w]; inf beyond `max_distance`."""
        body = self._solid_probe(shape, size)
        self.client.resetBasePositionAndOrientation(body, [float(x) for x in centre], [float(x) for x in quat])
        contacts = self.client.getClosestPoints(self.robot, body, max_distance)
        if not contacts:
            return float("inf")
        return min(c[8] for c in contacts)

    def sphere_collides(self, centre: np.ndarray, radius: float) -> bool:
        """True when the arm's meshes come within `radius` of `centre` (mesh check, exact)."""
        return self.point_distance(centre, radius) < radius

    def self_collides(self, margin: float = 0.0) -> bool:
        """True when any non-adjacent pair of links is closer than `margin` (m)."""
        for a, b in SELF_COLLISION_PAIRS:
            if self.client.getClosestPoints(self.robot, self.robot, margin, linkIndexA=a, linkIndexB=b):
                return True
        return False

    def self_collision_pairs(self, pairs, margin: float = 0.0) -> bool:
        """Like `self_collides`, over the given (a, b) link pairs only."""
        for a, b in pairs:
            if self.client.getClosestPoints(self.robot, self.robot, margin, linkIndexA=int(a), linkIndexB=int(b)):
                return True
        return False


@functools.cache
def shared_world() -> PandaWorld:
    """One `PandaWorld` per process (each worker process gets its own on first use)."""
    return PandaWorld()
