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


# --------------------------------------------------------------------------- shared helpers, as fixtures
# Test modules take these instead of importing each other; each returns the helper itself (a function or a
# constant), session-wide, so module-scoped fixtures can use it too.


@pytest.fixture(scope="session")
def make_tiny_evaluation():
    """make_tiny_evaluation(folder, old=True) -> (evaluation path, scenarios path): tests/evaluation/helpers.py."""
    from tests.evaluation.helpers import make_tiny_evaluation  # slow to import: only where a test uses it

    return make_tiny_evaluation


@pytest.fixture(scope="session")
def tiny_scenarios():
    """tiny_scenarios() -> Scenarios: the two tasks of the tiny evaluation."""
    from tests.evaluation.helpers import tiny_scenarios  # slow to import: only where a test uses it

    return tiny_scenarios


@pytest.fixture(scope="session")
def straight_move():
    """straight(duration, hold_to=None, rate=240) -> (t, q): the tiny evaluation's straight move."""
    from tests.evaluation.helpers import straight  # slow to import: only where a test uses it

    return straight


@pytest.fixture(scope="session")
def reach_s() -> float:
    """The tiny evaluation's straight move takes this long (s)."""
    from tests.evaluation.helpers import REACH_S  # slow to import: only where a test uses it

    return REACH_S


@pytest.fixture(scope="session")
def collected_samples():
    """samples(n=4000, seed=3) -> Samples, collected once per (n, seed): tests/graph/fixtures.py."""
    from tests.graph.fixtures import samples  # slow to import: only where a test uses it

    return samples


@pytest.fixture(scope="session")
def embedding_q():
    """embedding_q(samples, path="") -> Embedding with z = the joint angles."""
    from tests.graph.fixtures import embedding_q  # slow to import: only where a test uses it

    return embedding_q


@pytest.fixture(scope="session")
def embedding_pca():
    """embedding_pca(samples, dim=2, path="") -> a principal-component Embedding."""
    from tests.graph.fixtures import embedding_pca  # slow to import: only where a test uses it

    return embedding_pca


@pytest.fixture(scope="session")
def graph_q():
    """graph_q(n=4000, k=12) -> the joint-space graph of samples(n), built once per (n, k)."""
    from tests.graph.fixtures import graph_q  # slow to import: only where a test uses it

    return graph_q


@pytest.fixture(scope="session")
def static_scenarios():
    """static_scenarios(count, seed, n_obstacles=2) -> Scenarios of random static tasks."""
    from tests.graph.fixtures import static_scenarios  # slow to import: only where a test uses it

    return static_scenarios


@pytest.fixture(scope="session")
def static_task():
    """static_task(obstacles=(), time_limit=3.0, target=None) -> one static task: tests/control/helpers.py."""
    from tests.control.helpers import static_task  # slow to import: only where a test uses it

    return static_task


@pytest.fixture(scope="session")
def few_static_tasks(static_task):
    """few_static_tasks(k) -> k obstacle-free static tasks with different targets (so episodes differ)."""
    from dvi.data.schema import TASK_FIELDS, Scenarios  # slow to import: only where a test uses it
    from dvi.world.kinematics import catch_point  # slow to import: only where a test uses it
    from tests.control.helpers import Q_GOAL  # slow to import: only where a test uses it

    def make(k: int) -> Scenarios:
        one = [
            static_task(target=catch_point((Q_GOAL + 0.04 * i * np.array([1, 0, 0, 0, 0, 0, 0.0]))[None])[0])
            for i in range(k)
        ]
        return Scenarios(
            **{
                name: np.concatenate([getattr(o, name) for o in one]) if name in TASK_FIELDS else getattr(one[0], name)
                for name in one[0].__dataclass_fields__
            }
        )

    return make


@pytest.fixture(scope="session")
def throw_scenarios():
    """throw_scenarios(n=4, seed=0, **overrides) -> n obstacle-free flying tasks (tests/tracking/helpers.py)."""
    from tests.tracking.helpers import throw_scenarios  # slow to import: only where a test uses it

    return throw_scenarios


@pytest.fixture(scope="session")
def throws(throw_scenarios):
    """The default four throws, made once per session."""
    return throw_scenarios()
