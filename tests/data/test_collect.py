import numpy as np
import pytest

from dvi.data.collect import CollectConfig, collect
from dvi.errors import InputError
from dvi.world.kinematics import catch_point, hand_quaternion
from dvi.world.limits import Q_MAX, Q_MIN, SAMPLING_MARGIN


@pytest.fixture(scope="module")
def samples():
    return collect(CollectConfig(samples=1200, seed=5, workers=1, chunk=400))


def test_same_output_whatever_the_worker_count(samples):
    two = collect(CollectConfig(samples=1200, seed=5, workers=2, chunk=400))
    assert np.array_equal(samples.data, two.data)
    other = collect(CollectConfig(samples=1200, seed=6, workers=1, chunk=400))
    assert not np.array_equal(samples.data, other.data)


def test_columns_are_consistent(samples):
    q = samples.q.astype(float)
    assert np.all(q >= Q_MIN + SAMPLING_MARGIN - 1e-6) and np.all(q <= Q_MAX - SAMPLING_MARGIN + 1e-6)
    assert np.abs(catch_point(q) - samples.ee).max() < 1e-5
    assert np.abs(hand_quaternion(q) - samples.quat).max() < 1e-5
    assert set(np.unique(samples.collision)) == {0.0, 1.0}


def test_labels_match_an_exact_mesh_check(samples, world):
    r = samples.obstacle_radius
    rows = samples.data[::4].astype(float)
    agree = 0
    for row in rows:
        world.set_q(row[:7])
        agree += (world.sphere_distance(row[14:17], r) < 0) == bool(row[17])
    assert agree / len(rows) >= 0.99


def test_colliding_fraction_is_balanced(samples):
    assert 0.4 <= samples.collision.mean() <= 0.6


def test_no_self_collision(samples, world):
    for q in samples.q[::10]:
        world.set_q(q)
        assert not world.self_collides()


@pytest.mark.parametrize(
    "kw, text",
    [
        ({"samples": 0}, "--samples must be a positive whole number, got 0"),
        ({"samples": 5, "obstacle_radius": -1.0}, "--obstacle-radius must be > 0 m and <= 1 m, got -1.0"),
        ({"samples": 5, "workers": -2}, "--workers must be from 0 (all cores) to 256, got -2"),
        (
            {"samples": 10**12},
            "--samples must be at most 10,000,000 (the most rows a dvi samples file may hold), got 1,000,000,000,000",
        ),
        ({"samples": 5, "seed": -1}, "--seed must be a whole number from 0 to 4294967295 (2**32 - 1), got -1"),
    ],
)
def test_bad_config_is_refused(kw, text):
    with pytest.raises(InputError) as exc:
        CollectConfig(**kw)
    assert str(exc.value) == text
