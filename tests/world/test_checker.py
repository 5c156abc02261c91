import numpy as np

from dvi.world.checker import CollisionChecker
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_READY, sample_uniform
from dvi.world.paths import interpolate


def test_configs_free_matches_exact_checks(world, rng):
    centres = np.array([[0.4, 0.0, 0.5], [0.0, 0.4, 0.6]])
    radii = np.array([0.1, 0.08])
    checker = CollisionChecker(centres, radii, self_collision=False, world=world)
    qs = sample_uniform(rng, 300)
    free = checker.configs_free(qs)
    for q, f in zip(qs, free):
        world.set_q(q)
        exact = all(world.sphere_distance(c, r) >= 0 for c, r in zip(centres, radii))
        assert f == exact
    assert 0 < free.sum() < len(qs)


def test_obstacle_on_catch_point_blocks_ready_pose(world):
    p = catch_point(Q_READY[None])[0]
    assert not CollisionChecker(p[None], np.array([0.05]), world=world).config_free(Q_READY)
    assert CollisionChecker(np.array([[2.0, 2.0, 2.0]]), np.array([0.05]), world=world).config_free(Q_READY)


def test_limits_are_enforced(world):
    q = Q_READY.copy()
    q[3] = 0.0
    assert not CollisionChecker(np.zeros((0, 3)), np.zeros(0), world=world).config_free(q)


def test_interpolate_steps_are_small():
    path = interpolate(np.zeros(7), np.full(7, 0.5), 0.01)
    assert np.abs(np.diff(path, axis=0)).max() <= 0.01 + 1e-12
    assert np.allclose(path[0], 0) and np.allclose(path[-1], 0.5)


def test_segment_through_obstacle_is_blocked(world):
    a, b = Q_READY.copy(), Q_READY.copy()
    a[0], b[0] = -1.0, 1.0
    mid = catch_point(Q_READY[None])[0]
    checker = CollisionChecker(mid[None], np.array([0.05]), world=world)
    assert checker.config_free(a) and checker.config_free(b)
    assert not checker.segment_free(a, b)
    assert checker.first_blocked_segment(np.stack([a, a, b])) == 1


def test_wrist_table_clears_only_free_wrists(world, rng):
    from dvi.world.limits import Q_MAX, Q_MIN
    from dvi.world.wrist import WRIST_BASE, WRIST_LINKS, wrist_clear

    qs = sample_uniform(rng, 1500, margin=0.0)
    qs[:500, 5] = rng.uniform(Q_MIN[5], Q_MIN[5] + 0.4, 500)  # crowd the folded-wrist corner
    qs[500:1000, 5] = rng.uniform(Q_MAX[5] - 0.4, Q_MAX[5], 500)
    clear = wrist_clear(qs)
    assert 0.2 < clear.mean() < 1.0
    for q in qs[clear]:
        world.set_q(q)
        assert not world.self_collision_pairs([(WRIST_BASE, link) for link in WRIST_LINKS])


def test_compiled_spheres_match_numpy(rng):
    from dvi.world.fast import sphere_world
    from dvi.world.kinematics import link_frames
    from dvi.world.spheres import panda_spheres

    qs = sample_uniform(rng, 50)
    model = panda_spheres()
    frames = link_frames(qs)
    full = np.concatenate([np.broadcast_to(np.eye(4), (len(qs), 1, 4, 4)), frames], axis=1)
    t = full[:, model.link + 1]  # index 0 of `full` is the base (link -1)
    numpy = np.einsum("nsij,sj->nsi", t[:, :, :3, :3], model.centre) + t[:, :, :3, 3]
    assert np.abs(sphere_world(qs) - numpy).max() < 1e-12
    assert np.array_equal(model.world_centres(qs), sphere_world(qs))  # one definition


def test_self_collision_verdicts_match_exact(world, rng):
    checker = CollisionChecker(np.zeros((0, 3)), np.zeros(0), world=world)
    qs = sample_uniform(rng, 600, margin=0.0)
    free = checker.configs_free(qs)
    for q, f in zip(qs, free):
        world.set_q(q)
        assert f == (not world.self_collides())
    assert 0 < free.sum() < len(qs)


def test_segment_free_checked_coarse_to_fine_agrees_with_every_configuration(world, rng):
    """The early exit of `segment_free` changes its cost, never its answer."""
    c = catch_point(Q_READY[None])[0]
    checker = CollisionChecker(
        np.array([c + [0.05, 0.1, 0.0], c + [-0.2, 0.0, 0.1]]), np.array([0.08, 0.1]), world=world
    )
    answers = []
    for _ in range(30):
        q0 = Q_READY + rng.normal(0, 0.3, 7)
        q1 = sample_uniform(rng, 1)[0]
        every = bool(checker.configs_free(interpolate(q0, q1, 0.01)).all())
        assert checker.segment_free(q0, q1, 0.01) == every
        answers.append(every)
    assert 0 < sum(answers) < len(answers)  # both kinds of segment were asked
