"""The one obstacle type: spheres, oriented boxes and cylinders (MoveIt's primitives), each static or
translating at constant velocity (no rotation).

Scenario files store them as padded slots (`dvi.data.schema.Scenarios.obstacles(i)` turns a task's
slots into this type); planners, the control loop, the judge and the report all take it. Every obstacle
also has a bounding-sphere radius (`radii`), so code that only knows spheres stays conservative; the
solid-aware checks (`dvi.world.clearance`) take the shapes through `Obstacles.solids`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

SPHERE, BOX, CYLINDER = 0, 1, 2
SHAPE_NAMES = {SPHERE: "sphere", BOX: "box", CYLINDER: "cylinder"}
QUAT_TOLERANCE = 1e-6  # how far from 1 a quaternion's norm may be before it is refused


def bounding_radii(shapes: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """(M,) m: the radius of the smallest sphere about each centre that holds the solid (sizes (M, 3) m:
    sphere [r, r, r], box half-extents, cylinder [r, r, half-length])."""
    shapes, sizes = np.asarray(shapes).reshape(-1), np.asarray(sizes, dtype=float).reshape(-1, 3)
    return np.where(
        shapes == BOX,
        np.linalg.norm(sizes, axis=1),
        np.where(shapes == CYLINDER, np.hypot(sizes[:, 0], sizes[:, 2]), sizes[:, 0]),
    )


def rotations(quats: np.ndarray) -> np.ndarray:
    """(M, 4) unit quaternions [x, y, z, w] -> (M, 3, 3) rotation matrices (world_R_obstacle)."""
    x, y, z, w = np.asarray(quats, dtype=float).reshape(-1, 4).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=1,
    )


def local_distances(local: np.ndarray, shapes: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """(..., M) m: signed distance (negative inside) from points given in each obstacle's own frame,
    local (..., M, 3) m, to its core: a sphere's centre point (its radius is left to the caller), a box
    (half-extents sizes[m]) or a cylinder (radius sizes[m, 0], half-length sizes[m, 2] along z)."""
    local = np.asarray(local, dtype=float)
    shapes, sizes = np.asarray(shapes).reshape(-1), np.asarray(sizes, dtype=float).reshape(-1, 3)
    point = np.linalg.norm(local, axis=-1)
    q = np.abs(local) - sizes  # box: per-axis excess
    box = np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)
    radial = np.hypot(local[..., 0], local[..., 1]) - sizes[:, 0]
    axial = np.abs(local[..., 2]) - sizes[:, 2]
    cylinder = np.hypot(np.maximum(radial, 0.0), np.maximum(axial, 0.0)) + np.minimum(np.maximum(radial, axial), 0.0)
    return np.where(shapes == BOX, box, np.where(shapes == CYLINDER, cylinder, point))


class Solids(NamedTuple):
    """The shapes of M obstacles, for the solid-aware checks: `shapes` (M,) int, `sizes` (M, 3) m, `quats`
    (M, 4) [x, y, z, w] and `radii` (M,) m, the obstacles' own (bounding) radii.

    The checks take obstacle radii beside it; what a caller adds to them (a margin, `radii + margin`) grows a
    box or cylinder by the same margin (`pads`), so the usual call patterns keep their meaning."""

    shapes: np.ndarray
    sizes: np.ndarray
    quats: np.ndarray
    radii: np.ndarray

    def pads(self, radii: np.ndarray) -> np.ndarray:
        """(M,) m subtracted from the distance to each obstacle's core: a sphere's radius from `radii`, and for
        a box or cylinder what `radii` adds to its own radius (0 for its own radii)."""
        radii = np.asarray(radii, dtype=float).reshape(-1)
        return np.where(self.shapes == SPHERE, radii, radii - self.radii)

    def take(self, keep: np.ndarray) -> Solids:
        """The solids selected by a boolean mask or index array."""
        return Solids(self.shapes[keep], self.sizes[keep], self.quats[keep], self.radii[keep])

    def rotations(self) -> np.ndarray:
        """(M, 3, 3) world_R_obstacle."""
        return rotations(self.quats)


def _validated(c: np.ndarray, r: np.ndarray, shapes, sizes, quats) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    m = len(c)
    s = np.zeros(m, dtype=np.int64) if shapes is None else np.asarray(shapes).reshape(-1)
    if len(s) != m:
        raise ValueError(f"obstacle shapes {s.shape} do not match the {m} centres")
    if s.dtype.kind not in "iu" and not np.all(np.asarray(s, dtype=float) == np.round(np.asarray(s, dtype=float))):
        raise ValueError(f"obstacle shapes must be integer codes 0 (sphere), 1 (box) or 2 (cylinder); got {s.tolist()}")
    s = s.astype(np.int64)
    bad = ~np.isin(s, list(SHAPE_NAMES))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"obstacle {k} has shape code {int(s[k])}; valid codes: 0 (sphere), 1 (box), 2 (cylinder)")
    if sizes is None:
        if (s != SPHERE).any():
            raise ValueError("obstacle sizes are needed for boxes and cylinders")
        z = np.repeat(r[:, None], 3, axis=1)
    else:
        z = np.asarray(sizes, dtype=float).reshape(-1, 3)
        if len(z) != m:
            raise ValueError(f"obstacle sizes {z.shape} do not match the {m} centres")
        # a sphere may be a point (radius 0); a box or cylinder needs a positive size on every axis
        bad = ~np.isfinite(z).all(axis=1) | np.where(s == SPHERE, (z < 0).any(axis=1), (z <= 0).any(axis=1))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"obstacle {k} ({SHAPE_NAMES[int(s[k])]}) has size {z[k].tolist()}; sizes must be finite and positive"
            )
    if quats is None:
        u = np.tile([0.0, 0.0, 0.0, 1.0], (m, 1))
    else:
        u = np.asarray(quats, dtype=float).reshape(-1, 4)
        if len(u) != m:
            raise ValueError(f"obstacle quaternions {u.shape} do not match the {m} centres")
        norm = np.linalg.norm(u, axis=1)
        bad = ~(np.abs(norm - 1.0) <= QUAT_TOLERANCE)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"obstacle {k} has quaternion {u[k].tolist()} of norm {norm[k]:.9g}; "
                f"quaternions [x, y, z, w] must have unit norm (within {QUAT_TOLERANCE:g})"
            )
        u = u / norm[:, None]
    return s, z, u


@dataclass(frozen=True)
class Obstacles:
    """M obstacles at one instant: centres (M, 3) m, radii (M,) m (a sphere's radius; a box's or cylinder's
    bounding-sphere radius), velocities (M, 3) m/s (zero: static), shapes (M,) int (`SPHERE`, `BOX`,
    `CYLINDER`), sizes (M, 3) m (sphere [r, r, r], box half-extents, cylinder [r, r, half-length along its
    z]) and quats (M, 4) [x, y, z, w] (world_R_obstacle).

    `at(dt)` moves them on at their constant velocities; `centres_at(times)` gives their centres
    at several look-ahead times at once. `Obstacles.primitives` builds boxes and cylinders with their radii.
    """

    centres: np.ndarray
    radii: np.ndarray
    velocities: np.ndarray | None = None  # None is taken as zero
    shapes: np.ndarray | None = None  # None: all spheres
    sizes: np.ndarray | None = None  # None: [r, r, r] for every sphere
    quats: np.ndarray | None = None  # None: identity [0, 0, 0, 1]

    def __post_init__(self) -> None:
        c = np.asarray(self.centres, dtype=float).reshape(-1, 3)
        r = np.asarray(self.radii, dtype=float).reshape(-1)
        v = np.zeros_like(c) if self.velocities is None else np.asarray(self.velocities, dtype=float).reshape(-1, 3)
        if not len(c) == len(r) == len(v):
            raise ValueError(f"obstacle centres {c.shape}, radii {r.shape} and velocities {v.shape} do not match")
        s, z, u = _validated(c, r, self.shapes, self.sizes, self.quats)
        object.__setattr__(self, "centres", c)
        object.__setattr__(self, "radii", r)
        object.__setattr__(self, "velocities", v)
        object.__setattr__(self, "shapes", s)
        object.__setattr__(self, "sizes", z)
        object.__setattr__(self, "quats", u)

    @classmethod
    def primitives(
        cls,
        centres: np.ndarray,
        shapes: np.ndarray,
        sizes: np.ndarray,
        quats: np.ndarray | None = None,
        velocities: np.ndarray | None = None,
    ) -> Obstacles:
        """Obstacles of any shape, each radius the bounding-sphere radius of its solid (`bounding_radii`)."""
        shapes = np.asarray(shapes).reshape(-1)
        sizes = np.asarray(sizes, dtype=float).reshape(-1, 3)
        radii = bounding_radii(shapes, sizes) if len(shapes) == len(sizes) else np.zeros(len(shapes))
        return cls(centres, radii, velocities, shapes, sizes, quats)

    @staticmethod
    def none() -> Obstacles:
        return Obstacles(np.zeros((0, 3)), np.zeros(0))

    @staticmethod
    def from_rows(rows: np.ndarray) -> Obstacles:
        """Static spheres from rows (M, 4) x, y, z, r in m (the `dvi plan --obstacle` form)."""
        rows = np.asarray(rows, dtype=float).reshape(-1, 4)
        return Obstacles(rows[:, :3], rows[:, 3])

    def __len__(self) -> int:
        return len(self.radii)

    @property
    def all_spheres(self) -> bool:
        return bool((self.shapes == SPHERE).all())

    @property
    def solids(self) -> Solids | None:
        """The shapes for the solid-aware checks of `dvi.world.clearance`; None when every obstacle is a sphere
        (the checks then take the sphere path)."""
        if self.all_spheres:
            return None
        return Solids(self.shapes, self.sizes, self.quats, self.radii)

    @property
    def still(self) -> np.ndarray:
        """(M,) bool: the obstacles that do not move (speed <= 1e-9 m/s)."""
        return np.linalg.norm(self.velocities, axis=1) <= 1e-9

    @property
    def moving(self) -> bool:
        return not self.still.all()

    def _with(self, **fields: np.ndarray) -> Obstacles:
        """A copy with some fields replaced by arrays already in their checked form (not checked again, so the
        quaternions keep their bits)."""
        out = object.__new__(Obstacles)
        for name in ("centres", "radii", "velocities", "shapes", "sizes", "quats"):
            object.__setattr__(out, name, fields.get(name, getattr(self, name)))
        return out

    def split(self) -> tuple[Obstacles, Obstacles]:
        """(the obstacles that stand still, the ones that move)."""
        still = self.still
        return self.subset(still), self.subset(~still)

    def at(self, dt: float) -> Obstacles:
        """The obstacles moved on for dt seconds at their constant velocities."""
        if dt == 0 or not self.moving:
            return self
        return self._with(centres=self.centres + dt * self.velocities)

    def centres_at(self, times: np.ndarray) -> np.ndarray:
        """Centres (T, M, 3) m at look-ahead times (T,) s from now."""
        times = np.asarray(times, dtype=float).reshape(-1)
        return self.centres[None] + times[:, None, None] * self.velocities[None]

    def frozen(self) -> Obstacles:
        """The same obstacles standing still where they are now."""
        return self._with(velocities=np.zeros_like(self.velocities))

    def inflated(self, margin: float) -> Obstacles:
        """Every radius grown by `margin` m, and every size on every axis (for a box or cylinder a superset of
        its Minkowski sum with a ball of that radius: conservative)."""
        return self._with(radii=self.radii + margin, sizes=self.sizes + margin)

    def subset(self, keep: np.ndarray) -> Obstacles:
        """The obstacles selected by a boolean mask or index array."""
        names = ("centres", "radii", "velocities", "shapes", "sizes", "quats")
        return self._with(**{name: getattr(self, name)[keep] for name in names})

    def sweep_times(self, sweep_s: float, step: float | np.ndarray) -> list[np.ndarray]:
        """Per obstacle, look-ahead times (n_m,) s from 0 to sweep_s at which its centre is sampled at most
        step m apart (step: one or (M,) m): 1 + ceil(speed sweep_s / step) times evenly spaced, or [0] for an
        obstacle that does not move (or sweep_s = 0)."""
        steps = np.broadcast_to(np.asarray(step, dtype=float), self.radii.shape)
        out = []
        for v, h in zip(self.velocities, steps):
            speed = float(np.linalg.norm(v))
            n = 1 + (int(np.ceil(speed * sweep_s / h)) if sweep_s > 0 and speed > 0 else 0)
            out.append(np.linspace(0.0, sweep_s, n) if n > 1 else np.zeros(1))
        return out

    def swept(self, sweep_s: float, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Capsules covering each obstacle's bounding sphere from now to `sweep_s` s ahead, inflated by `margin`
        m: segment ends a (M, 3), b (M, 3) m and radii (M,) m (contiguous, for the compiled kernels)."""
        a = np.ascontiguousarray(self.centres)
        b = np.ascontiguousarray(a + max(sweep_s, 0.0) * self.velocities)
        return a, b, np.ascontiguousarray(self.radii + margin)
