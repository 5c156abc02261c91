"""The D-VAE (and its plain-VAE ablation): torch modules and loss terms.

Every design choice the paper leaves open is fixed here (and listed in docs/model.md):

* Inputs are the 18 sample columns, standardised per column with the training
  set's mean and std (the flag column is kept as a feature).
* Encoder trunk: MLP 18 -> 256 -> 256 (SiLU), two linear heads of width D:
  psi_Gamma (the diffusion-map code) and log C_omega (a diagonal covariance, as
  log-variance, clamped to [-12, 4]).
* `dvae`: psi_Gamma is followed by an orthonormalisation layer (`Whiten`): the
  batch is centred and multiplied by L^-T, L the Cholesky factor of its covariance,
  so E[z] = 0 and E[z z^T] = I on every batch (SpectralNet's constraint; the
  gradient flows through the Cholesky). A collapsed code therefore cannot lower the
  diffusion-map loss: whitening blows its noise back up to unit variance.
  Running statistics are kept like batch norm and, after training, replaced by
  the exact mean and covariance over the whole training set (`calibrate`).
* `vae`: the same encoder and decoder without the whitening layer and without the
  diffusion-map loss (the DAMON-style ablation).
* Random-walk sampling (Li et al. 2020): z' = psi(x) + exp(logvar / 2) * eps.
* Decoder psi_phi: MLP D -> 256 -> 256 -> 18 (SiLU).
* Loss = lambda_dm * L_dm + L_rec + beta * KL, with
  L_dm = sum k_ij ||z_i - z_j||^2 / sum k_ij over kernel neighbours,
  L_rec = sum_c w_c (x_hat_c - x_c)^2 (standardised units; w_c per column,
  the flag weighted up), KL = KL(N(mu, diag exp(logvar)) || N(0, I)) summed over D.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import torch
from torch import nn

MODEL_KINDS = ("dvae", "vae")
INPUT_DIM = 18
LOGVAR_MIN, LOGVAR_MAX = -12.0, 4.0
WHITEN_EPS = 1e-5  # ridge added to the covariance before the Cholesky, relative to its mean variance


@dataclass(frozen=True)
class Architecture:
    """Everything needed to rebuild the network (stored in the model file)."""

    kind: str = "dvae"  # "dvae" | "vae"
    latent_dim: int = 2
    input_dim: int = INPUT_DIM
    hidden: tuple[int, ...] = (256, 256)
    whiten_momentum: float = 0.05


def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers with SiLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(itertools.pairwise(sizes)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.SiLU())
    return nn.Sequential(*layers)


def _ridge(cov: torch.Tensor, eps: float) -> torch.Tensor:
    """cov + eps * mean(diag cov) * I (+ a tiny floor): keeps the Cholesky defined without biasing a small code."""
    d = cov.shape[0]
    scale = torch.diagonal(cov).mean().detach().clamp_min(1e-12)
    return cov + (eps * scale) * torch.eye(d, dtype=cov.dtype, device=cov.device)


def whiten(y: torch.Tensor, eps: float = WHITEN_EPS) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(B, D) -> (z, mean, cov): z = (y - mean) L^-T with L L^T = cov + eps I, so z has identity covariance."""
    mean = y.mean(dim=0)
    yc = y - mean
    cov = yc.T @ yc / max(len(y) - 1, 1)
    chol = torch.linalg.cholesky(_ridge(cov, eps))
    # z^T = L^-1 yc^T, a triangular solve (stabler than forming the inverse)
    z = torch.linalg.solve_triangular(chol, yc.T, upper=False).T
    return z, mean, cov


class Whiten(nn.Module):
    """Orthonormalisation layer: batch whitening in training, fixed (running or calibrated) whitening in eval."""

    def __init__(self, dim: int, momentum: float = 0.05) -> None:
        super().__init__()
        self.momentum = momentum
        self.register_buffer("running_mean", torch.zeros(dim))
        self.register_buffer("running_cov", torch.eye(dim))

    def forward(self, y: torch.Tensor) -> torch.Tensor:
        if self.training:
            z, mean, cov = whiten(y)
            with torch.no_grad():
                m = self.momentum
                self.running_mean.mul_(1 - m).add_(m * mean.detach())
                self.running_cov.mul_(1 - m).add_(m * cov.detach())
            return z
        chol = torch.linalg.cholesky(_ridge(self.running_cov, WHITEN_EPS))
        return torch.linalg.solve_triangular(chol, (y - self.running_mean).T, upper=False).T


class DVAE(nn.Module):
    """Encoder (trunk + psi head + log-variance head [+ Whiten]) and decoder; `kind` is 'dvae' or 'vae'."""

    def __init__(self, arch: Architecture) -> None:
        super().__init__()
        if arch.kind not in MODEL_KINDS:
            raise ValueError(f"unknown model kind {arch.kind!r}; choose {' or '.join(MODEL_KINDS)}")
        self.arch = arch
        h = list(arch.hidden)
        self.trunk = nn.Sequential(mlp([arch.input_dim, *h]), nn.SiLU())
        self.psi = nn.Linear(h[-1], arch.latent_dim)
        self.logvar = nn.Linear(h[-1], arch.latent_dim)
        self.whiten = Whiten(arch.latent_dim, arch.whiten_momentum) if arch.kind == "dvae" else None
        self.decoder = mlp([arch.latent_dim, *reversed(h), arch.input_dim])

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Standardised x (B, 18) -> (mu (B, D), logvar (B, D))."""
        t = self.trunk(x)
        mu = self.psi(t)
        if self.whiten is not None:
            mu = self.whiten(mu)
        logvar = self.logvar(t).clamp(LOGVAR_MIN, LOGVAR_MAX)
        return mu, logvar

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """z (B, D) -> standardised x_hat (B, 18)."""
        return self.decoder(z)

    @torch.no_grad()
    def calibrate(self, x: torch.Tensor, batch: int = 65536) -> None:
        """Set the whitening statistics to the exact mean and covariance of psi over all of x (dvae only)."""
        if self.whiten is None:
            return
        ys = torch.cat([self.psi(self.trunk(x[i : i + batch])) for i in range(0, len(x), batch)])
        y64 = ys.double()
        mean = y64.mean(dim=0)
        yc = y64 - mean
        cov = yc.T @ yc / max(len(ys) - 1, 1)
        self.whiten.running_mean.copy_(mean.to(ys.dtype))
        self.whiten.running_cov.copy_(cov.to(ys.dtype))


def reparameterise(mu: torch.Tensor, logvar: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """z' ~ N(mu, diag exp(logvar)) by the reparameterisation trick (the random-walk step)."""
    eps = torch.randn(mu.shape, generator=generator, dtype=mu.dtype, device=mu.device)
    return mu + torch.exp(0.5 * logvar) * eps


def diffusion_map_loss(z_i: torch.Tensor, z_j: torch.Tensor, k_ij: torch.Tensor) -> torch.Tensor:
    """L_dm = sum k_ij ||z_i - z_j||^2 / sum k_ij for pairs (B, D), (B, D) with kernel weights (B,).

    Constrained when z_i, z_j are the codes of one `DVAE.encode` call in training mode (whitened together).
    """
    return (k_ij * (z_i - z_j).pow(2).sum(dim=1)).sum() / k_ij.sum().clamp_min(1e-12)


def reconstruction_loss(x_hat: torch.Tensor, x: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of sum_c w_c (x_hat_c - x_c)^2 (standardised units)."""
    return ((x_hat - x).pow(2) * weights).sum(dim=1).mean()


def kl_loss(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of KL(N(mu, diag exp(logvar)) || N(0, I)), summed over latent dimensions."""
    return 0.5 * (mu.pow(2) + logvar.exp() - 1.0 - logvar).sum(dim=1).mean()
