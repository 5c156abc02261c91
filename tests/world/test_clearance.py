"""Bound-then-mesh clearance: the sphere bound never exceeds the mesh distance, and the pruned searches give
what a brute-force mesh query of every pair gives."""

import numpy as np
import pytest

from dvi.world.clearance import clearance, first_contact, sphere_bound, touches
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_READY
from dvi.world.obstacles import Obstacles


def _case(seed: int, n: int = 30, m: int = 3):
    """A short path near Q_READY and m spheres moving through the space around the hand."""
    rng = np.random.default_rng(seed)
    qs = Q_READY + np.cumsum(rng.normal(scale=0.03, size=(n, 7)), axis=0)
    hand = catch_point(qs[n // 2][None])[0]
    obstacles = Obstacles(
        hand + rng.normal(scale=0.15, size=(m, 3)), rng.uniform(0.03, 0.08, m), rng.normal(scale=0.3, size=(m, 3))
    )
    times = np.linspace(0.0, 0.5, n)
    return qs, obstacles.centres_at(times), obstacles.radii


def _brute(world, qs, centres, radii):
    d = np.empty((len(qs), len(radii)))
    for k, q in enumerate(qs):
        world.set_q(q)
        for m in range(len(radii)):
            d[k, m] = world.sphere_distance(centres[k, m], radii[m])
    return d


@pytest.mark.parametrize("seed", range(4))
def test_pruned_searches_match_brute_force(world, seed):
    qs, centres, radii = _case(seed)
    exact = _brute(world, qs, centres, radii)
    assert np.all(sphere_bound(qs, centres, radii) <= exact + 1e-9)
    found = clearance(qs, centres, radii, world=world)
    assert found.distance == pytest.approx(exact.min(), abs=1e-9)
    hits = np.flatnonzero((exact < 0).any(axis=1))
    assert (found.hit is None) == (len(hits) == 0)
    if len(hits):
        assert found.hit[0] == hits[0] and exact[found.hit] < 0
    for margin in (0.0, 0.03):
        within = np.flatnonzero((exact < margin).any(axis=1))
        assert first_contact(qs, centres, radii + margin, world) == (int(within[0]) if len(within) else None)


def test_a_case_with_contact_and_one_without(world):
    hand = catch_point(Q_READY[None])[0]
    qs = np.repeat(Q_READY[None], 3, axis=0)
    on_hand = np.repeat(hand[None, None], 3, axis=0)  # the catch point lies between the open fingers
    big = np.array([0.06])  # a sphere there this big touches the fingers; a 2 cm one does not
    assert first_contact(qs, on_hand, big, world) == 0
    assert clearance(qs, on_hand, big, world=world).hit == (0, 0)
    assert touches(world, Q_READY, hand[None], big) and not touches(world, Q_READY, hand[None], np.array([0.02]))
    far = on_hand + np.array([0.0, 0.0, 2.0])
    assert first_contact(qs, far, big, world) is None
    assert clearance(qs, far, big, world=world).hit is None


def test_need_stops_early_with_an_exact_value_below_it(world):
    qs, centres, radii = _case(1)
    exact = _brute(world, qs, centres, radii)
    need = float(np.quantile(exact, 0.5))
    quick = clearance(qs, centres, radii, need=need, world=world, stop_below_need=True).distance
    assert quick < need and np.any(np.isclose(exact, quick, atol=1e-9))
    far_need = float(exact.min()) - 0.01  # nothing is below it: a lower bound >= need comes back
    assert clearance(qs, centres, radii, need=far_need, world=world).distance >= far_need


def test_static_centres_broadcast_like_repeated_ones():
    qs, centres, radii = _case(2)
    same = np.repeat(centres[:1], len(qs), axis=0)
    np.testing.assert_allclose(sphere_bound(qs, centres[0], radii), sphere_bound(qs, same, radii), atol=1e-12)
    assert sphere_bound(qs, np.zeros((0, 3)), np.zeros(0)).shape == (len(qs), 0)
    assert clearance(qs, np.zeros((0, 3)), np.zeros(0)).distance == np.inf


def test_sphere_gaps_are_the_sphere_models_gaps(rng):
    from dvi.world.clearance import sphere_gaps
    from dvi.world.fast import sphere_world
    from dvi.world.limits import sample_uniform
    from dvi.world.spheres import panda_spheres

    qs = sample_uniform(rng, 4)
    world = sphere_world(qs)  # (4, S, 3)
    centres, radii = rng.uniform(-0.8, 0.8, (3, 3)), np.array([0.05, 0.1, 0.0])
    gaps = sphere_gaps(world, centres, radii)
    assert gaps.shape == (4, 3)
    s = panda_spheres().radius
    for n, m in [(0, 0), (3, 2), (2, 1)]:
        want = min(np.linalg.norm(world[n, k] - centres[m]) - s[k] for k in range(len(s))) - radii[m]
        assert gaps[n, m] == pytest.approx(want, abs=1e-12)
    assert sphere_gaps(world[1], centres, radii).tolist() == gaps[1].tolist()  # one configuration: (M,)
    moving = np.stack([centres + 0.1 * k for k in range(4)])  # (N, M, 3): one set per configuration
    assert sphere_gaps(world, moving, radii)[2].tolist() == sphere_gaps(world[2], moving[2], radii).tolist()
