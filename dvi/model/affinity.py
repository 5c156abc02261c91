"""k-nearest-neighbour Gaussian affinities for the diffusion-map loss, computed once per training run.

Distances are Euclidean in the standardised 18-D space after a per-column weight
(`kernel_weights`): joint angles and catch point 1.0, hand quaternion and
obstacle point 0.5 (the quaternion has a sign ambiguity and the obstacle point is
drawn independently of q, so both are trusted less as "nearness"), and the flag
10.0. A flag of unit weight differs by 1/std ~ 2 between classes, so with weight
10 a free/colliding pair sits ~20 apart, far beyond any k-NN distance (~1-2): the
graph links only samples of the same label (whenever a label has more than k
members), which is what lets a 2-D code separate free from colliding samples.

Kernel: k_ij = exp(-d_ij^2 / (2 sigma^2)), sigma = the median of all k-NN
distances (one global bandwidth).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Affinity:
    """Neighbour indices `index` (N, k), their distances `distance` (N, k) and kernel weights `weight` (N, k)."""

    index: np.ndarray
    distance: np.ndarray
    weight: np.ndarray
    sigma: float


def knn_affinity(x: np.ndarray, k: int, feature_weights: np.ndarray, n_jobs: int | None = -1) -> Affinity:
    """Gaussian k-NN affinities of standardised samples x (N, F), self excluded.

    sklearn's NearestNeighbors (algorithm chosen by sklearn) on x * feature_weights, queries spread over
    `n_jobs` threads (-1 = every core; a one-off cost: ~8 s at 50k rows, ~100-170 s at 200k on 2 busy cores).
    """
    from sklearn.neighbors import NearestNeighbors  # sklearn: slow to import

    xw = np.ascontiguousarray(x * np.asarray(feature_weights, dtype=x.dtype)[None, :], dtype=np.float64)
    n = len(xw)
    nn = NearestNeighbors(n_neighbors=k + 1, n_jobs=n_jobs).fit(xw)
    dist, idx = nn.kneighbors(xw)
    # drop each point itself; with exact duplicates it need not come first, so drop by identity
    rows = np.arange(n)[:, None]
    is_self = idx == rows
    no_self = ~is_self.any(axis=1)
    is_self[no_self, -1] = True  # a duplicate took its place: drop the farthest instead
    keep = ~is_self
    idx = idx[keep].reshape(n, k)
    dist = dist[keep].reshape(n, k)
    sigma = float(np.median(dist))
    if not sigma > 0:
        sigma = float(dist.mean()) if dist.mean() > 0 else 1.0
    weight = np.exp(-(dist**2) / (2.0 * sigma**2))
    return Affinity(idx.astype(np.int64), dist, weight, sigma)
