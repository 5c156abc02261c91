import numpy as np
import pytest
import torch

from dvi.model.dvae import (
    DVAE,
    WHITEN_EPS,
    Architecture,
    Whiten,
    diffusion_map_loss,
    kl_loss,
    reconstruction_loss,
    reparameterise,
    whiten,
)


def test_diffusion_map_loss_by_hand():
    zi = torch.tensor([[0.0, 0.0], [1.0, 1.0]])
    zj = torch.tensor([[3.0, 4.0], [1.0, 1.0]])
    # squared distances 25 and 0, kernel weights 1 and 3: (25*1 + 0*3) / 4
    assert diffusion_map_loss(zi, zj, torch.tensor([1.0, 3.0])).item() == pytest.approx(6.25)
    assert diffusion_map_loss(zi, zj, torch.tensor([0.0, 1.0])).item() == 0.0


def test_kl_and_reconstruction_by_hand():
    mu = torch.tensor([[0.0, 0.0], [1.0, 0.0]])
    logvar = torch.zeros(2, 2)
    # KL(N(0,1)||N(0,1)) = 0, KL(N(1,1)||N(0,1)) = 1/2: batch mean 1/4
    assert kl_loss(mu, logvar).item() == pytest.approx(0.25)
    # KL(N(0, e^-2) || N(0,1)) = 0.5 (e^-2 - 1 + 2) per dimension
    assert kl_loss(torch.zeros(1, 1), torch.full((1, 1), -2.0)).item() == pytest.approx(0.5 * (np.exp(-2) + 1))
    x = torch.zeros(2, 3)
    x_hat = torch.tensor([[1.0, 0.0, 2.0], [0.0, 0.0, 0.0]])
    w = torch.tensor([1.0, 1.0, 4.0])
    assert reconstruction_loss(x_hat, x, w).item() == pytest.approx((1 + 16) / 2)


def test_whiten_gives_zero_mean_identity_covariance():
    g = torch.Generator().manual_seed(0)
    y = torch.randn(500, 3, generator=g) @ torch.tensor([[2.0, 0.5, 0.0], [0.0, 0.3, 0.1], [0.0, 0.0, 5.0]]) + 7.0
    z, _, _ = whiten(y.double())
    assert torch.allclose(z.mean(0), torch.zeros(3, dtype=torch.double), atol=1e-10)
    # exact up to the deliberate ridge (1e-5 of the mean variance, here ~1e-3 of the smallest one)
    assert torch.allclose(z.T @ z / (len(z) - 1), torch.eye(3, dtype=torch.double), atol=2e-3)


def constrained_loss(y_i, y_j, k):
    """L_dm as training computes it: both pair ends through the orthonormalisation layer at once."""
    z = Whiten(y_i.shape[1]).to(y_i.dtype).train()(torch.cat([y_i, y_j]))
    return diffusion_map_loss(z[: len(y_i)], z[len(y_i) :], k)


def test_constrained_loss_by_hand():
    # 1-D codes 0, 2 (anchors) and 1, 5 (neighbours): mean 2, unbiased variance 14/3; squared pair
    # distances 1 and 9 with kernel weights 1 and 3 give (1 + 27) / 4 = 7 raw, 7 / (14/3) = 1.5 whitened
    y_i, y_j = torch.tensor([[0.0], [2.0]], dtype=torch.double), torch.tensor([[1.0], [5.0]], dtype=torch.double)
    k = torch.tensor([1.0, 3.0], dtype=torch.double)
    assert diffusion_map_loss(y_i, y_j, k).item() == pytest.approx(7.0, rel=1e-12)
    assert constrained_loss(y_i, y_j, k).item() == pytest.approx(1.5 / (1 + WHITEN_EPS), rel=1e-12)
    # scaling or shifting every code changes nothing: the constraint fixes the scale
    assert constrained_loss(10 * y_i + 3, 10 * y_j + 3, k).item() == pytest.approx(1.5 / (1 + WHITEN_EPS), rel=1e-12)


def test_training_encode_whitens_anchors_and_neighbours_together():
    torch.manual_seed(0)
    net = DVAE(Architecture(kind="dvae", latent_dim=2, hidden=(16, 16))).double().train()
    x_i, x_j = torch.randn(40, 18, dtype=torch.double), torch.randn(40, 18, dtype=torch.double)
    mu, _ = net.encode(torch.cat([x_i, x_j]))
    y = net.psi(net.trunk(torch.cat([x_i, x_j]))).detach().numpy()
    yc = y - y.mean(0)
    cov = yc.T @ yc / (len(y) - 1)
    z = yc @ np.linalg.inv(np.linalg.cholesky(cov + WHITEN_EPS * np.trace(cov) / 2 * np.eye(2))).T
    np.testing.assert_allclose(mu.detach().numpy(), z, rtol=1e-9, atol=1e-12)


def test_constrained_loss_gradient_matches_finite_differences():
    g = torch.Generator().manual_seed(1)
    yi = torch.randn(12, 2, generator=g, dtype=torch.double, requires_grad=True)
    yj = torch.randn(12, 2, generator=g, dtype=torch.double)
    k = torch.rand(12, generator=g, dtype=torch.double)
    assert torch.autograd.gradcheck(lambda a: constrained_loss(a, yj, k), (yi,))


def two_cluster_pairs():
    """Anchors and kernel neighbours in two clusters; neighbours always share a cluster."""
    g = torch.Generator().manual_seed(2)
    label = torch.arange(200) % 2
    k = torch.ones(200)
    return label, k, g


def test_collapsed_code_scores_worse_than_spread_under_the_constraint():
    label, k, g = two_cluster_pairs()
    # spread: the code tells the clusters apart; a neighbour differs only by small noise
    spread_i = torch.stack([label * 4.0, torch.randn(200, generator=g)], 1)
    spread_j = spread_i + 0.05 * torch.randn(200, 2, generator=g)
    # collapsed: every sample maps to (almost) the same point
    coll_i = 1e-3 * torch.randn(200, 2, generator=g)
    coll_j = 1e-3 * torch.randn(200, 2, generator=g)
    # without the constraint collapse wins: this is why the constraint exists
    assert diffusion_map_loss(coll_i, coll_j, k) < diffusion_map_loss(spread_i, spread_j, k)
    collapsed = constrained_loss(coll_i, coll_j, k).item()
    spread = constrained_loss(spread_i, spread_j, k).item()
    assert spread < 0.05 < 1.0 < collapsed  # whitened noise: E||zi - zj||^2 ~ 2 D = 4 for unrelated codes
    assert collapsed == pytest.approx(4.0, rel=0.25)


def test_whiten_layer_eval_uses_running_statistics():
    layer = Whiten(2, momentum=1.0)
    y = torch.randn(64, 2) * 3 + 1
    z_train = layer(y)
    layer.eval()
    assert torch.allclose(layer(y), z_train, atol=1e-4)  # momentum 1: running stats = this batch


def test_calibrate_makes_codes_exactly_white():
    torch.manual_seed(0)
    net = DVAE(Architecture(kind="dvae", latent_dim=3, hidden=(16, 16)))
    x = torch.randn(300, 18)
    net.eval()
    net.calibrate(x)
    mu, logvar = net.encode(x)
    assert mu.shape == logvar.shape == (300, 3)
    assert torch.allclose(mu.mean(0), torch.zeros(3), atol=1e-4)
    assert torch.allclose(torch.cov(mu.T), torch.eye(3), atol=1e-3)


@pytest.mark.parametrize("d", [1, 2, 18])
@pytest.mark.parametrize("kind", ["dvae", "vae"])
def test_shapes_for_any_latent_dim(kind, d):
    net = DVAE(Architecture(kind=kind, latent_dim=d, hidden=(8,)))
    mu, logvar = net.encode(torch.randn(20, 18))
    assert mu.shape == (20, d) and logvar.shape == (20, d)
    assert net.decode(reparameterise(mu, logvar, None)).shape == (20, 18)
    assert (net.whiten is None) == (kind == "vae")


def test_reparameterise_has_the_requested_moments():
    g = torch.Generator().manual_seed(3)
    mu = torch.full((20000, 1), 2.0)
    z = reparameterise(mu, torch.full((20000, 1), np.log(0.25)), g)
    assert z.mean().item() == pytest.approx(2.0, abs=0.02)
    assert z.std().item() == pytest.approx(0.5, abs=0.02)
