"""Small graphs and static tasks for the graph, planner and command tests (fixed seeds)."""

from __future__ import annotations

import functools

import numpy as np

from dvi.data.collect import CollectConfig, collect
from dvi.data.schema import Embedding, Samples, Scenarios
from dvi.graph.build import GraphConfig, build_graph
from dvi.planners.queries import random_static_tasks
from dvi.world.limits import Q_READY


@functools.cache
def samples(n: int = 4000, seed: int = 3) -> Samples:
    return collect(CollectConfig(samples=n, seed=seed, workers=1))


def embedding_q(s: Samples, path: str = "") -> Embedding:
    """A stand-in embedding (the D-VAE is not needed here): z = the joint angles."""
    return Embedding(z=np.asarray(s.q, np.float32), collision=s.collision, samples=path)


def embedding_pca(s: Samples, dim: int = 2, path: str = "") -> Embedding:
    """A 2-D stand-in embedding: principal components of the standardised samples."""
    x = s.data.astype(float)
    x = (x - x.mean(0)) / np.where(x.std(0) > 0, x.std(0), 1)
    _, _, vt = np.linalg.svd(x, full_matrices=False)
    return Embedding(z=(x @ vt[:dim].T).astype(np.float32), collision=s.collision, samples=path)


@functools.cache
def graph_q(n: int = 4000, k: int = 12):
    s = samples(n)
    return build_graph(embedding_q(s), s, GraphConfig(k=k))


def static_scenarios(count: int, seed: int, n_obstacles: int = 2) -> Scenarios:
    return random_static_tasks(count, seed, n_obstacles)


READY = Q_READY
