"""Boxes and cylinders: exact point distances, the sphere model's bound against pybullet's meshes, the compiled
kernel against numpy, fcl against pybullet, and the obstacle type keeping its shapes through every transform."""

import numpy as np
import pytest

from dvi.world.checker import CollisionChecker
from dvi.world.clearance import clearance, first_contact, sphere_bound, sphere_gaps
from dvi.world.collision import FclRobot
from dvi.world.fast import sphere_world
from dvi.world.kinematics import catch_point, link_frames
from dvi.world.limits import Q_READY, sample_uniform
from dvi.world.obstacles import BOX, CYLINDER, SPHERE, Obstacles, local_distances, rotations


def _random_quats(rng, m):
    q = rng.normal(size=(m, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _box_surface(h, step):
    """Points on the faces of a box of half-extents h, at most `step` apart on each face."""
    pts = []
    for axis in range(3):
        a, b = [k for k in range(3) if k != axis]
        ua = np.linspace(-h[a], h[a], int(np.ceil(2 * h[a] / step)) + 1)
        ub = np.linspace(-h[b], h[b], int(np.ceil(2 * h[b] / step)) + 1)
        ga, gb = np.meshgrid(ua, ub, indexing="ij")
        for sign in (-1.0, 1.0):
            p = np.zeros((ga.size, 3))
            p[:, a], p[:, b], p[:, axis] = ga.ravel(), gb.ravel(), sign * h[axis]
            pts.append(p)
    return np.concatenate(pts)


def _cylinder_surface(r, hl, step):
    """Points on the side and caps of a cylinder (radius r, half-length hl along z), at most ~`step` apart."""
    theta = np.linspace(0, 2 * np.pi, int(np.ceil(2 * np.pi * r / step)) + 1)
    z = np.linspace(-hl, hl, int(np.ceil(2 * hl / step)) + 1)
    tt, zz = np.meshgrid(theta, z, indexing="ij")
    side = np.stack([r * np.cos(tt.ravel()), r * np.sin(tt.ravel()), zz.ravel()], axis=1)
    caps = []
    for rho in np.linspace(0, r, int(np.ceil(r / step)) + 1):
        phi = np.linspace(0, 2 * np.pi, max(int(np.ceil(2 * np.pi * rho / step)), 1) + 1)
        for sign in (-1.0, 1.0):
            caps.append(np.stack([rho * np.cos(phi), rho * np.sin(phi), np.full_like(phi, sign * hl)], axis=1))
    return np.concatenate([side, *caps])


def test_point_distances_to_a_box_and_a_cylinder_match_brute_force(rng):
    """The nearest of densely sampled surface points is at least the exact distance and within the
    sampling's reach of it; the sign says inside (negative) or outside."""
    step = 0.0025
    for shape in (BOX, CYLINDER):
        size = rng.uniform(0.02, 0.08, 3)
        if shape == CYLINDER:
            size[1] = size[0]
        surface = _box_surface(size, step) if shape == BOX else _cylinder_surface(size[0], size[2], step)
        local = rng.uniform(-1.5, 1.5, (300, 3)) * size
        exact = local_distances(local[:, None, :], np.array([shape]), size[None])[:, 0]
        brute = np.array([np.linalg.norm(surface - p, axis=1).min() for p in local])
        if shape == BOX:
            inside = (np.abs(local) <= size).all(axis=1)
        else:
            inside = (np.hypot(local[:, 0], local[:, 1]) <= size[0]) & (np.abs(local[:, 2]) <= size[2])
        assert 50 < inside.sum() < 250  # both sides of the surface were asked
        np.testing.assert_array_equal(exact < 0, inside)
        assert np.all(brute >= np.abs(exact) - 1e-12)
        assert np.all(brute - np.abs(exact) <= step)
    # a sphere's core is its centre point
    assert local_distances(np.array([[[3.0, 4.0, 0.0]]]), np.array([SPHERE]), np.ones((1, 3)))[0, 0] == 5.0


def test_rotations_are_the_quaternions_rotations(rng):
    quats = _random_quats(rng, 20)
    rot = rotations(quats)
    np.testing.assert_allclose(rot @ rot.transpose(0, 2, 1), np.broadcast_to(np.eye(3), rot.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)
    x, y, z, w = quats[0]  # rotate a vector by q v q*
    v = np.array([0.3, -0.2, 0.7])
    u = np.array([x, y, z])
    want = v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))
    np.testing.assert_allclose(rot[0] @ v, want, atol=1e-12)
    np.testing.assert_array_equal(rotations(np.array([[0.0, 0, 0, 1]]))[0], np.eye(3))


def _scene(rng, m=6):
    """m obstacles of every shape, posed at random, near the hand of a configuration near Q_READY."""
    hand = catch_point((Q_READY + rng.normal(scale=0.2, size=7))[None])[0]
    shapes = np.array([SPHERE, BOX, CYLINDER] * (m // 3))
    sizes = rng.uniform(0.02, 0.12, (m, 3))
    sizes[shapes == SPHERE, 1:] = sizes[shapes == SPHERE, :1]
    sizes[shapes == CYLINDER, 1] = sizes[shapes == CYLINDER, 0]
    return Obstacles.primitives(hand + rng.normal(scale=0.2, size=(m, 3)), shapes, sizes, _random_quats(rng, m))


def test_compiled_bound_equals_numpy_and_spheres_keep_their_values(rng):
    obs = _scene(rng)
    qs = Q_READY + rng.normal(scale=0.3, size=(40, 7))
    world = sphere_world(qs)
    compiled = sphere_bound(qs, obs.centres, obs.radii, solids=obs.solids)
    numpy = sphere_gaps(world, obs.centres, obs.radii, obs.solids)
    np.testing.assert_allclose(compiled, numpy, atol=1e-12)
    spheres = obs.shapes == SPHERE
    plain = sphere_bound(qs, obs.centres[spheres], obs.radii[spheres])
    assert compiled[:, spheres].tolist() == plain.tolist()  # the sphere path, bit for bit
    assert numpy[:, spheres].tolist() == sphere_gaps(world, obs.centres[spheres], obs.radii[spheres]).tolist()
    # a solid is no farther than its bounding sphere, and (N, M, 3) centres take the numpy path
    assert np.all(compiled >= sphere_bound(qs, obs.centres, obs.radii) - 1e-12)
    moving = np.repeat(obs.centres[None], len(qs), axis=0)
    np.testing.assert_allclose(sphere_bound(qs, moving, obs.radii, solids=obs.solids), compiled, atol=1e-12)


def _exact(world, obs, radii=None):
    """(M,) mesh distances (m) from the posed arm to each obstacle, grown by radii - obs.radii."""
    radii = obs.radii if radii is None else radii
    out = []
    for m in range(len(obs)):
        pad = radii[m] - obs.radii[m]
        if obs.shapes[m] == SPHERE:
            out.append(world.sphere_distance(obs.centres[m], radii[m]))
        else:
            d = world.solid_distance(int(obs.shapes[m]), obs.centres[m], obs.sizes[m], obs.quats[m], 10.0)
            out.append(d - pad)
    return np.array(out)


def _assert_bounds(bounds, exact):
    """The sphere model's bound is a lower bound of every positive mesh distance and negative wherever the
    meshes touch: what the checks rely on. (Deep in a box or cylinder the model's overlap need not exceed the
    hulls' penetration depth, so negative values are not compared.)"""
    clear = exact >= 0
    assert np.all(bounds[clear] <= exact[clear] + 1e-9)
    assert np.all(bounds[~clear] < 0)


def test_sphere_bound_is_a_lower_bound_of_the_mesh_distance_to_boxes_and_cylinders(world, rng):
    qs = sample_uniform(rng, 300)
    frames = link_frames(qs)
    bounds, exact = [], []
    for k, q in enumerate(qs):
        near = frames[k, rng.integers(0, 11), :3, 3]  # a pose near some link
        shapes = np.array([BOX, CYLINDER])
        sizes = rng.uniform(0.01, 0.15, (2, 3))
        sizes[1, 1] = sizes[1, 0]
        obs = Obstacles.primitives(near + rng.normal(scale=0.15, size=(2, 3)), shapes, sizes, _random_quats(rng, 2))
        bounds.append(sphere_bound(q[None], obs.centres, obs.radii, solids=obs.solids)[0])
        world.set_q(q)
        exact.append(_exact(world, obs))
    bounds, exact = np.array(bounds), np.array(exact)
    _assert_bounds(bounds, exact)
    assert ((exact > 0) & (exact < 0.03)).sum() > 20 and (exact < 0).sum() > 20  # near misses and contacts
    assert np.median(exact - bounds) < 0.05  # and the bound is not vacuous


def test_fcl_agrees_with_pybullet_on_boxes_and_cylinders(world, rng):
    robot = FclRobot()
    diffs = []
    for q in sample_uniform(rng, 100):
        shapes = np.array([BOX, CYLINDER])
        sizes = rng.uniform(0.02, 0.15, (2, 3))
        sizes[1, 1] = sizes[1, 0]
        centres = rng.uniform([-0.8, -0.8, 0], [0.8, 0.8, 1.2], (2, 3))
        obs = Obstacles.primitives(centres, shapes, sizes, _random_quats(rng, 2))
        world.set_q(q)
        want = _exact(world, obs)
        robot.set_q(q)
        diffs.extend(robot.solid_distances(obs.centres, obs.radii, obs.solids) - want)
        assert robot.distance(q, obs.centres, obs.radii, obs.solids) == pytest.approx(
            min(robot.solid_distances(obs.centres, obs.radii, obs.solids)), abs=1e-12
        )
    # pybullet keeps a ~1 mm collision margin on hulls; GJK on the same hulls has none
    assert np.abs(diffs).max() < 2e-3


@pytest.mark.parametrize("moving", [False, True])
def test_clearance_and_first_contact_with_solids_match_brute_force(world, moving):
    contacts = []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        obs = _scene(rng)
        if moving:
            obs = Obstacles.primitives(
                obs.centres, obs.shapes, obs.sizes, obs.quats, rng.normal(scale=0.3, size=(6, 3))
            )
        qs = Q_READY + np.cumsum(rng.normal(scale=0.03, size=(25, 7)), axis=0)
        times = np.linspace(0.0, 0.5, len(qs))
        centres = obs.centres_at(times) if moving else obs.centres  # (N, M, 3) or (M, 3)
        exact = np.empty((len(qs), len(obs)))
        for k, q in enumerate(qs):
            world.set_q(q)
            exact[k] = _exact(world, obs.at(times[k]) if moving else obs)
        _assert_bounds(sphere_bound(qs, centres, obs.radii, solids=obs.solids), exact)
        found = clearance(qs, centres, obs.radii, world=world, solids=obs.solids)
        assert found.distance == pytest.approx(exact.min(), abs=1e-9)
        hits = np.flatnonzero((exact < 0).any(axis=1))
        contacts.append(len(hits) > 0)
        assert (found.hit is None) == (len(hits) == 0)
        if len(hits):
            assert found.hit[0] == hits[0] and exact[found.hit] < 0
        for margin in (0.0, 0.03):  # radii + margin grows the solids by the margin too
            within = np.flatnonzero((exact < margin).any(axis=1))
            want = int(within[0]) if len(within) else None
            assert first_contact(qs, centres, obs.radii + margin, world, solids=obs.solids) == want
    assert any(contacts)


def test_checker_with_solids_matches_exact_checks(world, rng):
    hand = catch_point(Q_READY[None])[0]
    obs = Obstacles.primitives(
        [hand + [0.1, 0.0, 0.0], hand + [0.0, 0.25, 0.1]],
        [BOX, CYLINDER],
        [[0.05, 0.1, 0.02], [0.06, 0.06, 0.15]],
        [[0.0, 0.0, 0.3826834323650898, 0.9238795325112867], [0.7071067811865476, 0.0, 0.0, 0.7071067811865476]],
    )
    checker = CollisionChecker.from_obstacles(obs, self_collision=False, world=world)
    qs = Q_READY + rng.normal(scale=0.4, size=(200, 7))
    free = checker.configs_free(qs)
    from dvi.world.limits import within_limits

    for q, f in zip(qs, free):
        world.set_q(q)
        assert f == (bool(within_limits(q[None])[0]) and bool((_exact(world, obs) >= 0).all()))
    assert 0 < free.sum() < len(qs)
    world.set_q(qs[0])
    assert checker.clearance(qs[0]) == pytest.approx(_exact(world, obs).min(), abs=1e-12)
    inflated = CollisionChecker.from_obstacles(obs, margin=0.02, self_collision=False, world=world)
    assert inflated.clearance(qs[0]) == pytest.approx(checker.clearance(qs[0]), abs=1e-12)  # uninflated
    grown = inflated.configs_free(qs)
    assert np.all(grown <= free) and grown.sum() < free.sum()


def test_transforms_keep_the_shapes():
    quat = np.array([0.0, 0.0, np.sin(0.25), np.cos(0.25)])
    obs = Obstacles.primitives(
        [[0.0, 0, 1], [1.0, 0, 0], [0.0, 1, 0]],
        [SPHERE, BOX, CYLINDER],
        [[0.05] * 3, [0.1, 0.2, 0.2], [0.03, 0.03, 0.04]],
        [[0, 0, 0, 1.0], quat, [0, 0, 0, 1.0]],
        [[0.1, 0, 0], [0, 0, 0], [0, 0.2, 0]],
    )
    np.testing.assert_allclose(obs.radii, [0.05, 0.3, 0.05])
    assert not obs.all_spheres and Obstacles.from_rows(np.array([[0, 0, 0, 0.1]])).all_spheres
    assert Obstacles.none().all_spheres and Obstacles.none().solids is None
    for moved in (obs.at(2.0), obs.frozen(), obs.inflated(0.01)):
        assert moved.shapes.tolist() == [SPHERE, BOX, CYLINDER]
        np.testing.assert_array_equal(moved.quats, obs.quats)
    np.testing.assert_allclose(obs.at(2.0).centres, [[0.2, 0, 1], [1, 0, 0], [0, 1.4, 0]])
    np.testing.assert_array_equal(obs.at(2.0).sizes, obs.sizes)
    np.testing.assert_allclose(obs.inflated(0.01).sizes, obs.sizes + 0.01)
    np.testing.assert_allclose(obs.inflated(0.01).radii, obs.radii + 0.01)
    standing, moving = obs.split()
    assert standing.shapes.tolist() == [BOX] and moving.shapes.tolist() == [SPHERE, CYLINDER]
    np.testing.assert_array_equal(standing.sizes, [[0.1, 0.2, 0.2]])
    np.testing.assert_array_equal(standing.quats, obs.quats[1:2])
    part = obs.subset(np.array([2, 1]))
    assert part.shapes.tolist() == [CYLINDER, BOX] and part.solids.shapes.tolist() == [CYLINDER, BOX]
    np.testing.assert_array_equal(part.solids.radii, obs.radii[[2, 1]])
    np.testing.assert_allclose(part.solids.pads(part.radii + 0.02), [0.02, 0.02])
    # spheres by default: sizes [r, r, r], identity orientation
    plain = Obstacles([[0, 0, 0.0]], [0.07])
    np.testing.assert_array_equal(plain.sizes, [[0.07] * 3])
    np.testing.assert_array_equal(plain.quats, [[0, 0, 0, 1.0]])
    assert plain.shapes.tolist() == [SPHERE] and plain.solids is None


def test_quaternions_are_normalised():
    q = np.array([[0.0, 0.0, 0.6, 0.8 + 5e-7]])
    obs = Obstacles.primitives([[0, 0, 0.0]], [BOX], [[0.1, 0.1, 0.1]], q)
    assert np.linalg.norm(obs.quats[0]) == pytest.approx(1.0, abs=1e-15)


def test_bad_shapes_sizes_and_quaternions_are_refused():
    with pytest.raises(ValueError) as err:
        Obstacles.primitives([[0, 0, 0.0], [1, 0, 0]], [BOX, 3], [[0.1] * 3, [0.1] * 3])
    assert str(err.value) == "obstacle 1 has shape code 3; valid codes: 0 (sphere), 1 (box), 2 (cylinder)"
    with pytest.raises(ValueError) as err:
        Obstacles.primitives([[0, 0, 0.0]], [CYLINDER], [[0.1, 0.1, 0.0]])
    assert str(err.value) == "obstacle 0 (cylinder) has size [0.1, 0.1, 0.0]; sizes must be finite and positive"
    with pytest.raises(ValueError) as err:
        Obstacles.primitives([[0, 0, 0.0]], [BOX], [[0.1, -0.1, 0.1]])
    assert str(err.value) == "obstacle 0 (box) has size [0.1, -0.1, 0.1]; sizes must be finite and positive"
    with pytest.raises(ValueError) as err:
        Obstacles.primitives([[0, 0, 0.0]], [BOX], [[0.1, 0.1, 0.1]], [[0.0, 0.0, 0.0, 2.0]])
    assert str(err.value) == (
        "obstacle 0 has quaternion [0.0, 0.0, 0.0, 2.0] of norm 2; "
        "quaternions [x, y, z, w] must have unit norm (within 1e-06)"
    )
    with pytest.raises(ValueError) as err:
        Obstacles(np.zeros((1, 3)), [0.1], shapes=[BOX])
    assert str(err.value) == "obstacle sizes are needed for boxes and cylinders"
