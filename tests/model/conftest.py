"""Shared fixtures of the model tests: synthetic samples shaped like dvi samples, one torch thread."""

import numpy as np
import pytest
import torch

from dvi.data.schema import Samples
from dvi.world.limits import Q_MAX, Q_MIN


def synthetic_samples(n: int = 240, seed: int = 0) -> Samples:
    """(n, 18) rows shaped like dvi samples: q inside the joint limits, a few derived columns, a balanced flag."""
    rng = np.random.default_rng(seed)
    data = rng.uniform(-1.0, 1.0, (n, 18)).astype(np.float32)
    data[:, :7] = Q_MIN + (Q_MAX - Q_MIN) * (0.5 + 0.45 * data[:, :7])  # inside the joint limits
    data[:, 17] = (rng.random(n) < 0.5).astype(np.float32)
    return Samples(data, 0.05, seed)


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def make_samples():
    """`synthetic_samples(n, seed)`, for tests that need another size or seed (or a wider scope)."""
    return synthetic_samples


@pytest.fixture
def samples() -> Samples:
    return synthetic_samples()
