import numpy as np

from dvi.world.collision import FclRobot
from dvi.world.limits import Q_READY, sample_uniform
from dvi.world.panda import SELF_COLLISION_PAIRS


def test_ready_pose_is_free_and_folded_pose_is_not(world):
    world.set_q(Q_READY)
    assert not world.self_collides()
    folded = Q_READY.copy()
    folded[1], folded[3], folded[5] = 1.7, -3.0, 3.7  # hand folded back onto the base
    world.set_q(folded)
    assert world.self_collides()


def test_self_collision_pairs_skip_adjacent_links():
    assert (0, 1) not in SELF_COLLISION_PAIRS and (8, 9) not in SELF_COLLISION_PAIRS
    assert (2, 4) not in SELF_COLLISION_PAIRS  # never in collision (measured)
    assert (-1, 8) in SELF_COLLISION_PAIRS and (4, 6) in SELF_COLLISION_PAIRS


def test_sphere_collides_agrees_with_distance(world, rng):
    for q in sample_uniform(rng, 50):
        world.set_q(q)
        p = rng.uniform([-0.8, -0.8, 0], [0.8, 0.8, 1.2])
        d = world.sphere_distance(p, 0.05)
        assert world.sphere_collides(p, 0.05) == (d < 0)


def test_fcl_gjk_agrees_with_pybullet(world, rng):
    robot = FclRobot()
    diffs = []
    for q in sample_uniform(rng, 100):
        c = rng.uniform([-0.8, -0.8, 0], [0.8, 0.8, 1.2])
        world.set_q(q)
        diffs.append(robot.distance(q, c[None], np.array([0.05])) - world.sphere_distance(c, 0.05))
    # pybullet keeps a ~1 mm collision margin on hulls; GJK on the same hulls has none
    assert np.abs(diffs).max() < 2e-3


def test_fcl_without_obstacles_is_infinite():
    assert FclRobot().distance(Q_READY, np.zeros((0, 3)), np.zeros(0)) == float("inf")


def test_pairs_left_out_never_collide(world):
    """Re-measure the 'never in collision' rule on configurations it was not derived from."""
    from dvi.world.panda import NEVER_COLLIDING_PAIRS

    assert len(SELF_COLLISION_PAIRS) == 22
    rng = np.random.default_rng(99)
    for q in sample_uniform(rng, 1500, margin=0.0):
        world.set_q(q)
        assert not world.self_collision_pairs(NEVER_COLLIDING_PAIRS)
