"""Robot-obstacle clearance: the conservative sphere bound first, pybullet's exact mesh where it is unsure.

The one home of that rule. The sphere model's distance is a lower bound of the mesh distance
by construction (`dvi.world.spheres`), so an instant the bound clears needs no mesh query;
`CollisionChecker`, the control loop's contact checks, the judge and the task generator all
ask here. (`dvi.evaluation.recheck` keeps an independent model on purpose.)

Obstacle centres come either as (M, 3), the same for every configuration, or as (N, M, 3), one
set per configuration (moving obstacles at the instants of a timed path:
`Obstacles.centres_at(times)`). Every obstacle is a sphere of its radius unless `solids`
(`Obstacles.solids`) gives the boxes and cylinders among them; those are measured as solids, and what the
radii passed add to their own radii (a margin) grows them by as much.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dvi.world.fast import obstacle_bound, solid_bound, sphere_world
from dvi.world.obstacles import SPHERE, Solids, local_distances
from dvi.world.panda import PandaWorld, shared_world
from dvi.world.spheres import panda_spheres


def sphere_gaps(
    sphere_centres: np.ndarray, centres: np.ndarray, radii: np.ndarray, solids: Solids | None = None
) -> np.ndarray:
    """(..., M) m: gaps between the Panda's sphere model and the obstacles, min over the model's spheres
    s of |c_s - c_m| - r_s - r_m for a sphere, of the signed distance from c_s to the solid minus r_s (and
    the margin, `Solids.pads`) for a box or cylinder (negative: they overlap; a lower bound of the mesh
    distance).

    sphere_centres (..., S, 3) m: the model's world centres (`sphere_world`) at one or more configurations;
    centres (M, 3) m, the same for every configuration, or (..., M, 3), one set per configuration;
    radii (M,) m."""
    world = np.asarray(sphere_centres, dtype=float)
    centres = np.asarray(centres, dtype=float)
    rel = world[..., :, None, :] - centres[..., None, :, :]  # (..., S, M, 3)
    d = np.linalg.norm(rel, axis=-1)  # (..., S, M)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    if solids is None:
        return (d - panda_spheres().radius[:, None]).min(axis=-2) - radii
    solid = solids.shapes != SPHERE
    local = np.einsum("...smi,mij->...smj", rel[..., solid, :], solids.rotations()[solid])  # R^T (p - c)
    d[..., solid] = local_distances(local, solids.shapes[solid], solids.sizes[solid])
    return (d - panda_spheres().radius[:, None]).min(axis=-2) - solids.pads(radii)


def sphere_bound(
    qs: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    sphere_centres: np.ndarray | None = None,
    solids: Solids | None = None,
) -> np.ndarray:
    """(N, M) m: lower bound of the mesh distance from the arm at each of qs (N, 7) to each obstacle.

    `sphere_centres` (N, S, 3), the model's world centres at qs, may be passed to save recomputing them.
    """
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    centres, radii = np.asarray(centres, dtype=float), np.asarray(radii, dtype=float).reshape(-1)
    if not len(radii):
        return np.zeros((len(qs), 0))
    s_radius = panda_spheres().radius
    world = sphere_world(qs) if sphere_centres is None else sphere_centres
    if centres.ndim == 2 and solids is None:  # compiled: the hot case of the collision checks
        return obstacle_bound(world, s_radius, np.ascontiguousarray(centres), np.ascontiguousarray(radii))
    if centres.ndim == 2:
        return solid_bound(
            world,
            s_radius,
            np.ascontiguousarray(centres),
            np.ascontiguousarray(solids.pads(radii)),
            np.ascontiguousarray(solids.shapes, dtype=np.int64),
            np.ascontiguousarray(solids.sizes, dtype=np.float64),
            np.ascontiguousarray(solids.rotations()),
        )
    return sphere_gaps(world, centres, radii, solids)


def _centres_of(centres: np.ndarray, n: int) -> np.ndarray:
    return centres[n] if centres.ndim == 3 else centres


def mesh_distance(
    world: PandaWorld, centre: np.ndarray, radius: float, solids: Solids | None, m: int, max_distance: float
) -> float:
    """Signed mesh distance (m) from the posed arm to obstacle m (a sphere of `radius`, or solid m of `solids`
    grown by its pad); inf beyond `max_distance`."""
    if solids is None or solids.shapes[m] == SPHERE:
        return world.sphere_distance(centre, radius, max_distance=max_distance)
    pad = float(radius - solids.radii[m])
    reach = max(max_distance + pad, 0.0)
    return world.solid_distance(int(solids.shapes[m]), centre, solids.sizes[m], solids.quats[m], reach) - pad


def _mesh_touches(world: PandaWorld, centre: np.ndarray, radius: float, solids: Solids | None, m: int) -> bool:
    if solids is None or solids.shapes[m] == SPHERE:
        return world.sphere_collides(centre, radius)
    return mesh_distance(world, centre, radius, solids, m, 0.0) < 0


def touches(
    world: PandaWorld, q: np.ndarray, centres: np.ndarray, radii: np.ndarray, solids: Solids | None = None
) -> bool:
    """Exact mesh check: the arm at q (7,) comes within radii (M,) of any of centres (M, 3) (or touches a
    solid of `solids`, grown by its pad)."""
    world.set_q(q)
    return any(_mesh_touches(world, c, float(r), solids, m) for m, (c, r) in enumerate(zip(centres, radii)))


def first_contact(
    qs: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    world: PandaWorld | None = None,
    sphere_centres: np.ndarray | None = None,
    solids: Solids | None = None,
) -> int | None:
    """Index of the first of qs (N, 7) whose meshes come within radii (M,) m of the obstacle centres
    ((M, 3) or (N, M, 3) m); None when every configuration is clear."""
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    centres = np.asarray(centres, dtype=float)
    unsure = sphere_bound(qs, centres, radii, sphere_centres, solids) < 0  # (N, M)
    if not unsure.any():
        return None
    world = world or shared_world()
    for n in np.flatnonzero(unsure.any(axis=1)):
        m = np.flatnonzero(unsure[n])
        some = None if solids is None else solids.take(m)
        if touches(world, qs[n], _centres_of(centres, n)[m], np.asarray(radii)[m], some):
            return int(n)
    return None


@dataclass(frozen=True)
class Clearance:
    """`distance` (m): the smallest robot-obstacle distance, exact on the meshes wherever it is below the
    `need` it was asked with (else a lower bound >= need); `hit` (config index, obstacle index) of the
    first configuration in penetration, None if none."""

    distance: float
    hit: tuple[int, int] | None = None


def clearance(
    qs: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    need: float = np.inf,
    world: PandaWorld | None = None,
    sphere_centres: np.ndarray | None = None,
    stop_below_need: bool = False,
    solids: Solids | None = None,
) -> Clearance:
    """Smallest mesh distance from the arm at qs (N, 7) to the obstacles (centres (M, 3) or (N, M, 3) m,
    radii (M,) m), and the first penetration.

    Pairs are checked on the meshes in the order of their sphere bound, until the bound shows no later
    pair can be closer (nor, below `need`, touch); with `stop_below_need` the search ends at the first
    exact distance below `need` (enough to reject).
    """
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    centres, radii = np.asarray(centres, dtype=float), np.asarray(radii, dtype=float).reshape(-1)
    if not len(radii) or not len(qs):
        return Clearance(float("inf"))
    bound = sphere_bound(qs, centres, radii, sphere_centres, solids)
    world = world or shared_world()
    best, hit = np.inf, None
    order = np.argsort(bound, axis=None)
    checked = 0
    for flat in order:
        k, m = np.unravel_index(flat, bound.shape)
        if bound[k, m] >= min(need, max(best, 0.0)):
            break  # no later pair can be closer, nor touch
        world.set_q(qs[k])
        reach = 10.0 if np.isinf(need) else need + 0.01
        d = mesh_distance(world, _centres_of(centres, k)[m], float(radii[m]), solids, int(m), reach)
        checked += 1
        best = min(best, d)
        if d < 0 and (hit is None or k < hit[0]):
            hit = (int(k), int(m))
        if stop_below_need and best < need:
            return Clearance(float(best), hit)
    rest = bound.reshape(-1)[order[checked:]]
    return Clearance(float(min(best, rest.min() if len(rest) else np.inf)), hit)
