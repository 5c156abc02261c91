"""Mini-batch training of the D-VAE (or the plain VAE ablation) on a samples set.

Per step (batch B of anchors i, shuffled each epoch): for `dvae`, one kernel
neighbour j of each anchor is drawn with probability k_ij / sum_j k_ij and the
pair term is weighted by the anchor's degree sum_j k_ij, an unbiased estimate of
sum k_ij ||z_i - z_j||^2 / sum k_ij over the whole k-NN graph at the cost of 2B
encoder rows (instead of (k+1)B). Anchors and neighbours are whitened together.
Adam, cosine learning-rate decay to a tenth. After the last epoch the whitening
statistics are set to the exact ones over all training samples.

Deterministic on CPU for a given seed (and thread count): weights are initialised
after `torch.manual_seed(seed)`, and shuffling, neighbour draws and the
reparameterisation noise come from one seeded `torch.Generator`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from dvi.data.schema import FLAG_COL, Samples
from dvi.data.validate import check_seed
from dvi.errors import InputError
from dvi.model.affinity import knn_affinity
from dvi.model.dvae import (
    DVAE,
    INPUT_DIM,
    MODEL_KINDS,
    Architecture,
    diffusion_map_loss,
    kl_loss,
    reconstruction_loss,
    reparameterise,
)

#: per-column weights of the k-NN kernel distance (see dvi/model/affinity.py): q, ee, quat, obs, flag
DEFAULT_KERNEL_WEIGHTS = (1.0,) * 7 + (1.0,) * 3 + (0.5,) * 4 + (0.5,) * 3 + (10.0,)
#: per-column weights of the L2 reconstruction (standardised units): the flag counts like 4 columns
DEFAULT_RECON_WEIGHTS = (1.0,) * 17 + (4.0,)
DEVICES = ("auto", "cpu", "cuda")


@dataclass(frozen=True)
class TrainConfig:
    """Training options; every field is stored in the model file."""

    model: str = "dvae"  # "dvae" | "vae"
    latent_dim: int = 2
    epochs: int = 40
    batch_size: int = 512
    lr: float = 2e-3
    lr_final_fraction: float = 0.1  # cosine decay to lr * this
    weight_decay: float = 0.0
    seed: int = 0
    device: str = "auto"  # "auto" | "cpu" | "cuda"
    # torch CPU threads; 0 = torch's default (all cores). 1 by default: these small matmuls gain
    # little from 2 threads, and on a shared machine 2 spinning OpenMP threads can be 16x slower
    threads: int = 1
    hidden: tuple[int, ...] = (256, 256)
    k: int = 10  # neighbours of the diffusion kernel
    lambda_dm: float = 8.0  # weight of the diffusion-map loss (dvae only); at 4, 1 seed in 7 settles in a worse basin
    beta: float = 0.5  # weight of the KL term
    kernel_weights: tuple[float, ...] = DEFAULT_KERNEL_WEIGHTS
    recon_weights: tuple[float, ...] = DEFAULT_RECON_WEIGHTS

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "kernel_weights", tuple(float(w) for w in self.kernel_weights))
        object.__setattr__(self, "recon_weights", tuple(float(w) for w in self.recon_weights))
        check_seed(self.seed)
        if self.model not in MODEL_KINDS:
            raise InputError(f"--model must be one of {', '.join(MODEL_KINDS)}, got {self.model!r}")
        if not 1 <= self.latent_dim <= INPUT_DIM:
            raise InputError(f"--latent-dim must be between 1 and {INPUT_DIM}, got {self.latent_dim}")
        if self.epochs < 1:
            raise InputError(f"--epochs must be >= 1, got {self.epochs}")
        if self.batch_size < 8:
            raise InputError(f"batch size must be >= 8, got {self.batch_size}")
        if self.device not in DEVICES:
            raise InputError(f"--device must be one of {', '.join(DEVICES)}, got {self.device!r}")
        if self.k < 1:
            raise InputError(f"k must be >= 1, got {self.k}")
        if len(self.kernel_weights) != INPUT_DIM or len(self.recon_weights) != INPUT_DIM:
            raise InputError(f"kernel and reconstruction weights need {INPUT_DIM} values each")
        if not self.lr > 0 or self.threads < 0 or not self.hidden or min(self.hidden) < 1:
            raise InputError("lr must be > 0, threads >= 0 and hidden widths >= 1")

    @property
    def architecture(self) -> Architecture:
        return Architecture(kind=self.model, latent_dim=self.latent_dim, hidden=self.hidden)


@dataclass
class TrainedModel:
    """A trained network on CPU (eval mode) with its standardisation, config and per-epoch loss curves."""

    arch: Architecture
    network: DVAE
    mean: np.ndarray  # (18,) float64, column means of the training samples
    std: np.ndarray  # (18,) float64, column stds (1 where a column is constant)
    config: TrainConfig
    history: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (E,)
    info: dict[str, float] = field(default_factory=dict)  # sigma, seconds, samples, ...

    @property
    def latent_dim(self) -> int:
        return self.arch.latent_dim

    def standardise(self, x: np.ndarray) -> np.ndarray:
        """(N, 18) sample rows -> standardised float32."""
        return ((np.asarray(x, dtype=np.float64) - self.mean) / self.std).astype(np.float32)

    def encode(self, x: np.ndarray, batch: int = 65536) -> tuple[np.ndarray, np.ndarray]:
        """Sample rows x (N, 18) -> latent means mu (N, D) and log-variances logvar (N, D), float32."""
        x = np.asarray(x)
        if x.ndim != 2 or x.shape[1] != self.arch.input_dim:
            raise InputError(f"encode needs (N, {self.arch.input_dim}) rows, got {x.shape}")
        xs = torch.from_numpy(self.standardise(x))
        mus, lvs = [], []
        net = self.network
        net.eval()
        with torch.no_grad():
            for i in range(0, len(xs), batch):
                mu, lv = net.encode(xs[i : i + batch])
                mus.append(mu.numpy())
                lvs.append(lv.numpy())
        d = self.latent_dim
        if not mus:
            return np.zeros((0, d), np.float32), np.zeros((0, d), np.float32)
        return np.concatenate(mus).astype(np.float32), np.concatenate(lvs).astype(np.float32)

    def decode(self, z: np.ndarray, batch: int = 65536) -> np.ndarray:
        """Latent codes z (N, D) -> sample rows x (N, 18) in the samples' units (rad, m, flag)."""
        z = np.asarray(z, dtype=np.float32)
        if z.ndim != 2 or z.shape[1] != self.latent_dim:
            raise InputError(f"decode needs (N, {self.latent_dim}) codes, got {z.shape}")
        net = self.network
        net.eval()
        out = []
        with torch.no_grad():
            for i in range(0, len(z), batch):
                out.append(net.decode(torch.from_numpy(z[i : i + batch])).numpy())
        xs = np.concatenate(out) if out else np.zeros((0, self.arch.input_dim), np.float32)
        return (xs.astype(np.float64) * self.std + self.mean).astype(np.float32)


def check_finite(data: np.ndarray, where: str) -> None:
    """Raise `InputError` if any value is NaN or infinite, naming how many rows and the first."""
    bad = ~np.isfinite(data).all(axis=1)
    if bad.any():
        raise InputError(
            f"{where}: {int(bad.sum())} sample rows contain NaN or inf (first: row {int(np.flatnonzero(bad)[0])}); "
            "re-collect the samples"
        )


def resolve_device(name: str) -> str:
    """'auto' -> 'cuda' when torch sees a GPU, else 'cpu'; 'cuda' without one is an `InputError`."""
    if name not in DEVICES:
        raise InputError(f"--device must be one of {', '.join(DEVICES)}, got {name!r}")
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        raise InputError("--device cuda: torch sees no CUDA device here; use --device auto or --device cpu")
    return name


def standardisation(data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column mean and std (float64) of (N, 18) rows; a constant column gets std 1."""
    d = np.asarray(data, dtype=np.float64)
    mean = d.mean(axis=0)
    std = d.std(axis=0)
    std[~(std > 1e-8)] = 1.0
    return mean, std


EpochCallback = Callable[[int, int, dict[str, float]], None]


def train(
    samples: Samples,
    config: TrainConfig,
    progress: EpochCallback | None = None,
    on_phase: Callable[[str], None] | None = None,
) -> TrainedModel:
    """Train on `samples`; `progress(epoch_done, epochs, mean losses of that epoch)` after each epoch."""
    data = np.asarray(samples.data)
    if data.ndim != 2 or data.shape[1] != INPUT_DIM:
        raise InputError(f"samples must be (N, {INPUT_DIM}), got {data.shape}")
    check_finite(data, "samples")
    n = len(data)
    if n < max(2 * config.k, 16, 2 * config.latent_dim + 2):
        raise InputError(f"need at least {max(2 * config.k, 16, 2 * config.latent_dim + 2)} samples to train, got {n}")
    device = resolve_device(config.device)
    if config.threads:
        torch.set_num_threads(config.threads)
    t0 = time.perf_counter()

    mean, std = standardisation(data)
    xs_np = ((data.astype(np.float64) - mean) / std).astype(np.float32)
    info: dict[str, float] = {"samples": float(n), "collision_fraction": float(data[:, FLAG_COL].mean())}

    if config.model == "dvae":
        if on_phase:
            on_phase(f"k-NN affinities (k={config.k}, {n} samples)")
        aff = knn_affinity(xs_np, config.k, np.asarray(config.kernel_weights))
        info["kernel_sigma"] = aff.sigma
        info["knn_seconds"] = time.perf_counter() - t0
        same = data[aff.index, FLAG_COL] == data[:, FLAG_COL][:, None]
        info["knn_same_flag_fraction"] = float(same.mean())
        w = aff.weight.astype(np.float64)
        degree = w.sum(axis=1)
        prob = np.where(degree[:, None] > 0, w / np.maximum(degree, 1e-300)[:, None], 1.0 / config.k)
        nbr_index = torch.from_numpy(aff.index).to(device)
        nbr_prob = torch.from_numpy(prob.astype(np.float32)).to(device)
        nbr_degree = torch.from_numpy(degree.astype(np.float32)).to(device)

    torch.manual_seed(config.seed)
    net = DVAE(config.architecture).to(device)
    gen = torch.Generator(device=device)
    gen.manual_seed(config.seed)
    x = torch.from_numpy(xs_np).to(device)
    recon_w = torch.tensor(config.recon_weights, dtype=torch.float32, device=device)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    bs = min(config.batch_size, n)
    steps_per_epoch = max(1, n // bs)  # drop the ragged last batch: whitening wants full batches
    total = steps_per_epoch * config.epochs
    floor = config.lr_final_fraction

    def lr_at(step: int) -> float:
        return config.lr * (floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * step / max(total - 1, 1))))

    names = ("loss", "dm", "rec", "kl")
    history = {k: np.full(config.epochs, np.nan) for k in names}
    history["seconds"] = np.zeros(config.epochs)
    if on_phase:
        on_phase("training")
    step = 0
    net.train()
    for epoch in range(config.epochs):
        te = time.perf_counter()
        perm = torch.randperm(n, generator=gen, device=device)
        sums = torch.zeros(len(names), dtype=torch.float64, device=device)  # on device: no per-step sync
        for s in range(steps_per_epoch):
            for g in opt.param_groups:
                g["lr"] = lr_at(step)
            b = perm[s * bs : (s + 1) * bs]
            xi = x[b]
            if config.model == "dvae":
                pick = torch.multinomial(nbr_prob[b], 1, generator=gen).squeeze(1)
                # one encode of anchors and neighbours: the orthonormalisation constraint holds over the pairs
                mu, logvar = net.encode(torch.cat([xi, x[nbr_index[b, pick]]]))
                dm = diffusion_map_loss(mu[:bs], mu[bs:], nbr_degree[b])
                mu, logvar = mu[:bs], logvar[:bs]
            else:
                mu, logvar = net.encode(xi)
                dm = torch.zeros((), device=device)
            zp = reparameterise(mu, logvar, gen)
            rec = reconstruction_loss(net.decode(zp), xi, recon_w)
            kl = kl_loss(mu, logvar)
            loss = rec + config.beta * kl + (config.lambda_dm * dm if config.model == "dvae" else 0.0)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            sums += torch.stack([loss.detach(), dm.detach(), rec.detach(), kl.detach()]).double()
        for k_, v in zip(names, sums.cpu().numpy()):
            history[k_][epoch] = v / steps_per_epoch
        if config.model != "dvae":
            history["dm"][epoch] = np.nan
        history["seconds"][epoch] = time.perf_counter() - te
        if progress:
            progress(epoch + 1, config.epochs, {k_: float(history[k_][epoch]) for k_ in names})

    net.eval()
    net.calibrate(x)
    net = net.to("cpu").eval()
    info["train_seconds"] = time.perf_counter() - t0
    info["device"] = device  # type: ignore[assignment]
    return TrainedModel(config.architecture, net, mean, std, config, history, info)
