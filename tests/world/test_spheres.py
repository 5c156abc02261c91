import numpy as np

from dvi.world.clearance import sphere_gaps
from dvi.world.limits import sample_uniform
from dvi.world.spheres import panda_spheres


def test_sphere_bound_never_exceeds_mesh_distance(world, rng):
    """Every sphere-model distance is a lower bound of the exact mesh distance (3000 random cases)."""
    model = panda_spheres()
    n = 3000
    qs = sample_uniform(rng, n)
    # half the points near the arm (where a loose bound would be caught), half anywhere
    centres = model.world_centres(qs)
    near = centres[np.arange(n), rng.integers(len(model.radius), size=n)]
    far = rng.uniform([-1, -1, -0.2], [1, 1, 1.4], (n, 3))
    pts = np.where((np.arange(n) % 2 == 0)[:, None], near + rng.normal(scale=0.08, size=(n, 3)), far)
    radii = rng.uniform(0.0, 0.1, n)
    bound = np.array([sphere_gaps(c, p[None], np.array([r]))[0] for c, p, r in zip(centres, pts, radii)])
    exact = np.empty(n)
    for i in range(n):
        world.set_q(qs[i])
        exact[i] = world.sphere_distance(pts[i], radii[i])
    assert np.all(bound <= exact + 1e-9)
    free_by_spheres = bound >= 0
    assert free_by_spheres.sum() > n / 4  # the bound is useful, not trivially negative
    assert np.all(exact[free_by_spheres] >= 0)


def test_every_collision_link_has_spheres():
    model = panda_spheres()
    assert set(np.unique(model.link)) == {-1, 0, 1, 2, 3, 4, 5, 6, 8, 9, 10}
    assert np.all(model.radius > 0)
