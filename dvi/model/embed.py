"""Embed every sample with a trained model, measure the embedding's quality, draw the embedding figure.

Quality figures (stored as `quality_<name>` attributes of the embedding):
  flag_knn10_accuracy       held-out 10-NN accuracy of the collision flag from z alone
                            (a seeded 80/20 split, at most 20,000 test rows)
  q_rmse_rad                RMS joint-angle error of decode(mu), over joints and rows (rad)
  q_mae_rad                 mean absolute joint-angle error of decode(mu) (rad)
  catch_point_error_m       mean Euclidean error of the decoded catch point (m)
  flag_decoder_accuracy     decoded flag thresholded at 0.5 vs the stored flag
  trustworthiness_q         sklearn.manifold.trustworthiness(q, z, n_neighbors=10) on a
                            seeded subsample of 3,000 rows: 1 = latent neighbours are
                            always joint-space neighbours; ~0.5 = unrelated
  latent_neighbour_q_dist_rad  median joint-space distance (rad, Euclidean over 7 joints) from a
                            row to its 10 latent neighbours, on the same subsample
  random_q_dist_rad         the same for random pairs (the scale to compare it with)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dvi.data.artifact import atomic_path
from dvi.data.schema import EE_COLS, FLAG_COL, Q_COLS, Embedding, Samples
from dvi.data.validate import check_seed
from dvi.errors import InputError
from dvi.model.train import TrainedModel, check_finite


@dataclass(frozen=True)
class EmbedConfig:
    seed: int = 0  # seeds the held-out split and the trustworthiness subsample
    knn_k: int = 10
    max_test: int = 20000
    trust_subsample: int = 3000
    trust_k: int = 10

    def __post_init__(self) -> None:
        check_seed(self.seed)


def flag_knn_accuracy(z: np.ndarray, flag: np.ndarray, k: int, rng: np.random.Generator, max_test: int) -> float:
    """Held-out k-NN accuracy of `flag` (N,) from codes z (N, D), 80/20 split."""
    from sklearn.neighbors import KNeighborsClassifier  # sklearn: slow to import

    n = len(z)
    perm = rng.permutation(n)
    n_test = min(max(1, n // 5), max_test)
    test, train = perm[:n_test], perm[n_test:]
    if len(train) < k:
        return float("nan")
    clf = KNeighborsClassifier(n_neighbors=k).fit(z[train], flag[train] > 0.5)
    return float(clf.score(z[test], flag[test] > 0.5))


def quality(model: TrainedModel, samples: Samples, z: np.ndarray, config: EmbedConfig) -> dict[str, float]:
    """The quality figures listed in the module docstring."""
    from sklearn.manifold import trustworthiness  # sklearn: slow to import

    rng = np.random.default_rng(config.seed)
    data = samples.data
    flag = data[:, FLAG_COL]
    out: dict[str, float] = {}
    out["flag_knn10_accuracy"] = flag_knn_accuracy(z, flag, config.knn_k, rng, config.max_test)
    x_hat = model.decode(z).astype(np.float64)
    dq = x_hat[:, Q_COLS] - data[:, Q_COLS]
    out["q_rmse_rad"] = float(np.sqrt(np.mean(dq**2)))
    out["q_mae_rad"] = float(np.mean(np.abs(dq)))
    out["catch_point_error_m"] = float(np.mean(np.linalg.norm(x_hat[:, EE_COLS] - data[:, EE_COLS], axis=1)))
    out["flag_decoder_accuracy"] = float(np.mean((x_hat[:, FLAG_COL] > 0.5) == (flag > 0.5)))
    m = min(len(z), config.trust_subsample)
    k = min(config.trust_k, max(1, m // 2 - 1))
    if m >= 4:
        sub = rng.choice(len(z), m, replace=False)
        q = data[sub][:, Q_COLS].astype(np.float64)
        zs = z[sub].astype(np.float64)
        out["trustworthiness_q"] = float(trustworthiness(q, zs, n_neighbors=k))
        from sklearn.neighbors import NearestNeighbors  # sklearn: slow to import

        _, idx = NearestNeighbors(n_neighbors=k + 1).fit(zs).kneighbors(zs)
        out["latent_neighbour_q_dist_rad"] = float(np.median(np.linalg.norm(q[idx[:, 1:]] - q[:, None], axis=-1)))
        pair = rng.permutation(m)
        out["random_q_dist_rad"] = float(np.median(np.linalg.norm(q - q[pair], axis=1)))
    return out


def embed(
    model: TrainedModel,
    samples: Samples,
    config: EmbedConfig = EmbedConfig(),
    model_path: str = "",
    samples_path: str = "",
) -> Embedding:
    """Latent means and log-variances of every sample row, in order, with the quality figures."""
    data = np.asarray(samples.data)
    check_finite(data, samples_path or "samples")
    if len(data) == 0:
        raise InputError(f"{samples_path or 'samples'} holds no samples")
    mu, logvar = model.encode(data)
    q = quality(model, samples, mu, config)
    return Embedding(
        z=mu,
        collision=data[:, FLAG_COL].astype(np.float32),
        z_logvar=logvar,
        model=model_path,
        samples=samples_path,
        quality=q,
    )


def embedding_figure(
    path: str | Path,
    z: np.ndarray,
    collision: np.ndarray,
    title: str = "",
    max_points: int = 60000,
    seed: int = 0,
    force: bool = True,
) -> Path:
    """Scatter of the 2-D codes (or the first two dimensions) coloured free/colliding; written atomically as PNG."""
    import matplotlib  # matplotlib: slow to import, only for figures

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    rng = np.random.default_rng(seed)
    idx = rng.permutation(len(z))[:max_points]
    zz = z[idx]
    if zz.shape[1] == 1:
        zz = np.column_stack([zz[:, 0], rng.uniform(-0.5, 0.5, len(zz))])  # 1-D codes: jitter the other axis
    col = collision[idx] > 0.5
    fig, ax = plt.subplots(figsize=(6, 5.5), dpi=120)
    ax.scatter(zz[~col, 0], zz[~col, 1], s=1.5, c="tab:blue", alpha=0.5, linewidths=0, label="free")
    ax.scatter(zz[col, 0], zz[col, 1], s=1.5, c="tab:red", alpha=0.5, linewidths=0, label="colliding")
    ax.set_xlabel("z1")
    ax.set_ylabel("z2" if z.shape[1] > 1 else "(jitter)")
    ax.set_title(title or f"latent codes ({z.shape[1]}-D{', first two dims' if z.shape[1] > 2 else ''})")
    ax.legend(markerscale=8, loc="best")
    ax.set_aspect("equal" if z.shape[1] > 1 else "auto")
    fig.tight_layout()
    try:
        with atomic_path(path, force=force) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)
    return path
