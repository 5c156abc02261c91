import numpy as np

from dvi.world import kinematics as K
from dvi.world.limits import Q_MAX, Q_MIN, Q_READY, sample_uniform, within_limits


def test_fk_matches_pybullet_every_link(world, rng):
    qs = sample_uniform(rng, 100)
    frames = K.link_frames(qs)
    quats = K.hand_quaternion(qs)
    for n, q in enumerate(qs):
        world.set_q(q)
        for link in range(K.N_LINKS):
            pos, _quat = world.link_pose(link)
            assert np.abs(pos - frames[n, link, :3, 3]).max() < 1e-6
        _, hq = world.link_pose(K.HAND_LINK)
        hq = hq if hq[3] >= 0 else -hq
        assert np.abs(hq - quats[n]).max() < 1e-6


def test_catch_point_is_link_11(world):
    world.set_q(Q_READY)
    pos, _ = world.link_pose(11)
    assert np.allclose(K.catch_point(Q_READY[None])[0], pos, atol=1e-6)


def test_jacobian_matches_finite_differences(rng):
    qs = sample_uniform(rng, 10)
    jac = K.catch_jacobian(qs)
    eps = 1e-6
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = eps
        fd = (K.catch_point(qs + dq) - K.catch_point(qs - dq)) / (2 * eps)
        assert np.abs(jac[:, :, j] - fd).max() < 1e-7


def test_quaternions_are_unit_and_canonical(rng):
    quats = K.hand_quaternion(sample_uniform(rng, 500))
    assert np.allclose(np.linalg.norm(quats, axis=1), 1.0)
    assert np.all(quats[:, 3] >= 0)


def test_limits_are_the_datasheet_ones():
    assert Q_MIN[3] == -3.0718 and Q_MAX[3] == -0.0698 and Q_MAX[5] == 3.7525
    assert within_limits(Q_READY)
    assert not within_limits(np.zeros(7))  # joint 4 must be negative
