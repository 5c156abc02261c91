"""The compiled kernels of `dvi.world.fast`: the shortcuts they take change no answer."""

import numpy as np
import pytest

import dvi.world.fast as fast
from dvi.planners.timed import SpaceTimeOptions, time_straights
from dvi.world.kinematics import catch_point
from dvi.world.obstacles import Obstacles

Q = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8])


def _case(rng):
    """A start, 12 goals up to 1.5 rad away per joint, 1-3 spheres crossing the first move, holds and a bound."""
    q0 = Q + rng.uniform(-0.5, 0.5, 7)
    goals = q0 + rng.uniform(-1.5, 1.5, (12, 7))
    hand = catch_point(q0 + 0.5 * (goals[:1] - q0))[0]
    m = int(rng.integers(1, 4))
    direction = rng.normal(size=(m, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    obstacles = Obstacles(
        hand + rng.uniform(0.05, 0.6, (m, 1)) * direction,
        rng.uniform(0.03, 0.1, m),
        -rng.uniform(0.0, 1.0, (m, 1)) * direction,
    )
    return q0, goals, obstacles, rng.uniform(0.0, 1.5, 12), float(rng.choice([np.inf, 1.0]))


def _answers(case):
    out = time_straights(case[0], case[1], case[2], SpaceTimeOptions(), case[3], case[4])
    return [None if t is None else (float(t.depart[0]), t.arrival) for t in out]


def test_straight_departures_checking_every_stride_th_sample_first_give_the_same_answers(monkeypatch):
    """The samples checked first (every `STRIDE`-th) are among all the samples, so a departure that fails
    on them fails on all, and checking them first (all of them only for a departure that passes) gives
    each goal the same departure and arrival as checking every sample at once."""
    rng = np.random.default_rng(7)
    cases = [_case(rng) for _ in range(40)]
    coarse = [_answers(c) for c in cases]
    inner = fast.straight_departures
    monkeypatch.setattr(fast, "straight_departures", lambda *a: inner(*a, 1))  # every sample at once
    every = [_answers(c) for c in cases]
    assert coarse == every
    flat = [a for answers in every for a in answers]
    assert sum(a is None for a in flat) > 50 and sum(a is not None and a[0] > 0 for a in flat) > 5  # blocked, waits


@pytest.mark.parametrize("stride", [3, 1000])
def test_straight_departures_agree_for_any_stride(stride, monkeypatch):
    rng = np.random.default_rng(11)
    cases = [_case(rng) for _ in range(10)]
    want = [_answers(c) for c in cases]
    inner = fast.straight_departures
    monkeypatch.setattr(fast, "straight_departures", lambda *a: inner(*a, stride))
    assert [_answers(c) for c in cases] == want
