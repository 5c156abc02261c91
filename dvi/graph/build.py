"""Build the dense graph over the learned manifold: k nearest neighbours in the latent space.

Nodes are the samples (their joint angles, catch point and training flag are kept);
each node is joined to its k nearest neighbours in the latent space (or, for the
paper's R^18 ablation, in the standardised 18-D sample space), made symmetric, and
weighted by the distance in that space. The joint-space length of each edge is stored
too. Obstacle checks are done at run time by the planner's compiled kernels, so the
graph stores no per-obstacle data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from dvi.data.schema import Embedding, Graph, Samples
from dvi.errors import ArtifactError, InputError

SPACES = ("latent", "ambient")


@dataclass(frozen=True)
class GraphConfig:
    """k neighbours per node (before symmetrising); `space` latent | ambient; edges longer than
    `max_edge_rad` (joint-space L2, rad) are dropped (inf keeps every edge, as in the paper)."""

    k: int = 12
    space: str = "latent"
    max_edge_rad: float = float("inf")

    def __post_init__(self) -> None:
        if self.k < 1:
            raise InputError(f"--k must be >= 1, got {self.k}")
        if self.space not in SPACES:
            raise InputError(f"--space must be one of {', '.join(SPACES)}, got {self.space!r}")
        if not self.max_edge_rad > 0:
            raise InputError(f"--max-edge-rad must be > 0 rad, got {self.max_edge_rad}")


def graph_coordinates(embedding: Embedding, samples: Samples, space: str) -> np.ndarray:
    """(N, D) node coordinates: the latent codes, or the standardised 18-D samples."""
    if space == "latent":
        return np.asarray(embedding.z, dtype=np.float64)
    data = np.asarray(samples.data, dtype=np.float64)
    std = data.std(axis=0)
    return (data - data.mean(axis=0)) / np.where(std > 0, std, 1.0)


def knn_csr(x: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric k-nearest-neighbour adjacency of points x (N, D): CSR (indptr (N+1,), indices (E,)), sorted."""
    n = len(x)
    k = min(k, n - 1)
    if k < 1:
        return np.zeros(n + 1, dtype=np.int64), np.zeros(0, dtype=np.int32)
    if x.shape[1] <= 8:
        _, nn = cKDTree(x).query(x, k + 1, workers=-1)
    else:  # a k-d tree degenerates in high dimensions: blocked brute force on BLAS is faster
        from sklearn.neighbors import NearestNeighbors  # sklearn: slow to import

        nn = NearestNeighbors(n_neighbors=k + 1, algorithm="brute").fit(x).kneighbors(x, return_distance=False)
    rows = np.repeat(np.arange(n), k + 1)
    cols = nn.ravel()
    keep = cols != rows  # drop self (it may not come first when points coincide)
    rows, cols = rows[keep], cols[keep]
    # Union of both directions, each undirected pair once per direction.
    r = np.concatenate([rows, cols])
    c = np.concatenate([cols, rows])
    key = np.unique(r.astype(np.int64) * n + c)
    r, c = key // n, key % n
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, r + 1, 1)
    return np.cumsum(indptr), c.astype(np.int32)


def build_graph(
    embedding: Embedding, samples: Samples, config: GraphConfig, embedding_path: str = "", samples_path: str = ""
) -> Graph:
    """The latent graph of `embedding` over `samples` (same N rows, same order)."""
    n = len(samples.data)
    if len(embedding.z) != n:
        raise ArtifactError(f"the embedding has {len(embedding.z)} rows but its samples file has {n}")
    if n < 2:
        raise InputError(f"a graph needs at least 2 samples, got {n}")
    differ = int(((np.asarray(embedding.collision) > 0.5) != (np.asarray(samples.collision) > 0.5)).sum())
    if differ:
        raise ArtifactError(
            f"the embedding's collision flags differ from its samples file's in {differ} rows: "
            "it was made from other samples"
        )
    x = graph_coordinates(embedding, samples, config.space)
    if not np.all(np.isfinite(x)):
        raise ArtifactError("the embedding holds non-finite latent codes")
    indptr, indices = knn_csr(x, config.k)
    rows = np.repeat(np.arange(n), np.diff(indptr))
    q = np.asarray(samples.q, dtype=np.float64)
    joint = np.linalg.norm(q[indices] - q[rows], axis=1)
    if np.isfinite(config.max_edge_rad):
        keep = joint <= config.max_edge_rad
        rows, indices, joint = rows[keep], indices[keep], joint[keep]
        indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))]).astype(np.int64)
    weights = np.linalg.norm(x[indices] - x[rows], axis=1)
    return Graph(
        indptr=indptr,
        indices=indices.astype(np.int32),
        weights=weights.astype(np.float32),
        joint_length=joint.astype(np.float32),
        x=x.astype(np.float32),
        q=np.asarray(samples.q, dtype=np.float32),
        ee=np.asarray(samples.ee, dtype=np.float32),
        collision=np.asarray(samples.collision, dtype=np.float32),
        space=config.space,
        k=config.k,
        embedding=str(embedding_path),
        samples=str(samples_path),
        model=str(embedding.model),
    )


def connected_components(graph: Graph) -> np.ndarray:
    """(N,) component label of every node (edges ignoring obstacles)."""
    from scipy.sparse.csgraph import connected_components as cc  # csgraph: slow to import (~0.13 s), only here

    n = graph.n_nodes
    adj = sp.csr_matrix((np.ones(graph.n_edges), graph.indices, graph.indptr), shape=(n, n))
    return cc(adj, directed=False)[1]
