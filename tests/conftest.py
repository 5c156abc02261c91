"""Shared fixtures: one pybullet world per test session, fixed seeds, one torch thread."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("DVI_NO_PROGRESS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

try:  # keep tests on one thread: the suite must run in minutes on 2 cores
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover
    pass


@pytest.fixture(scope="session")
def world():
    from dvi.world.panda import shared_world

    return shared_world()  # the process's one world, as the library uses it


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
