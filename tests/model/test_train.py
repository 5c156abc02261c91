import numpy as np
import pytest
import torch

from dvi.data.schema import Samples
from dvi.errors import InputError
from dvi.model.affinity import knn_affinity
from dvi.model.train import TrainConfig, resolve_device, standardisation, train

SMALL = {"epochs": 2, "batch_size": 64, "hidden": (32, 32), "k": 5}


def state(model):
    return {k: v.clone() for k, v in model.network.state_dict().items()}


@pytest.mark.parametrize("kind", ["dvae", "vae"])
def test_training_is_deterministic_for_a_seed(samples, kind):
    a = train(samples, TrainConfig(model=kind, seed=4, **SMALL))
    b = train(samples, TrainConfig(model=kind, seed=4, **SMALL))
    c = train(samples, TrainConfig(model=kind, seed=5, **SMALL))
    sa, sb, sc = state(a), state(b), state(c)
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)
    for name in ("loss", "rec", "kl"):
        np.testing.assert_array_equal(a.history[name], b.history[name])
    assert np.isnan(a.history["dm"]).all() == (kind == "vae")


def test_training_lowers_the_loss_and_reports_each_epoch(samples):
    seen = []
    m = train(
        samples,
        TrainConfig(seed=0, **{**SMALL, "epochs": 6}),
        progress=lambda e, n, losses: seen.append((e, n, losses)),
    )
    assert [e for e, _, _ in seen] == list(range(1, 7)) and all(n == 6 for _, n, _ in seen)
    assert set(seen[0][2]) == {"loss", "dm", "rec", "kl"}
    assert m.history["loss"][-1] < m.history["loss"][0]
    mu, _logvar = m.encode(samples.data)
    # the calibrated orthonormalisation layer makes the training codes white
    np.testing.assert_allclose(mu.mean(0), 0, atol=1e-4)
    np.testing.assert_allclose(np.cov(mu.T), np.eye(2), atol=2e-3)
    assert m.decode(mu).shape == (len(mu), 18)


def test_knn_affinity_excludes_self_and_uses_the_median_bandwidth():
    x = np.array([[0.0], [1.0], [3.0], [3.0], [7.0]])
    aff = knn_affinity(x, 2, np.ones(1))
    assert aff.index.shape == (5, 2)
    assert not (aff.index == np.arange(5)[:, None]).any()
    assert set(aff.index[2]) == {3, 1} and set(aff.index[3]) == {2, 1}  # duplicates: the twin, then x=1
    assert aff.sigma == pytest.approx(np.median(aff.distance))
    np.testing.assert_allclose(aff.weight, np.exp(-(aff.distance**2) / (2 * aff.sigma**2)))


def test_the_flag_weight_keeps_neighbours_within_a_label(make_samples):
    s = make_samples(400, seed=1)
    mean, std = standardisation(s.data)
    x = ((s.data - mean) / std).astype(np.float32)
    aff = knn_affinity(x, 10, np.asarray(TrainConfig().kernel_weights))
    assert (s.data[aff.index, 17] == s.data[:, 17:18]).all()
    aff = knn_affinity(x, 10, np.ones(18))  # an unweighted flag mixes labels
    assert (s.data[aff.index, 17] != s.data[:, 17:18]).any()


@pytest.mark.parametrize("d", [0, 19, -1])
def test_latent_dim_out_of_range(d):
    with pytest.raises(InputError, match=rf"^--latent-dim must be between 1 and 18, got {d}$"):
        TrainConfig(latent_dim=d)


def test_bad_options():
    with pytest.raises(InputError, match="--model must be one of dvae, vae, got 'gan'"):
        TrainConfig(model="gan")
    with pytest.raises(InputError, match="--epochs must be >= 1, got 0"):
        TrainConfig(epochs=0)
    with pytest.raises(InputError, match="--device must be one of auto, cpu, cuda, got 'tpu'"):
        TrainConfig(device="tpu")


def test_nan_samples_are_refused(samples):
    data = samples.data.copy()
    data[7, 3] = np.nan
    data[9, 0] = np.inf
    with pytest.raises(InputError, match=r"^samples: 2 sample rows contain NaN or inf \(first: row 7\)"):
        train(Samples(data, 0.05, 0), TrainConfig(**SMALL))


def test_too_few_samples_are_refused(make_samples):
    with pytest.raises(InputError, match="need at least 16 samples to train, got 10"):
        train(make_samples(10), TrainConfig(**SMALL))


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the no-CUDA message")
def test_cuda_without_a_gpu_is_one_clear_error():
    assert resolve_device("auto") == "cpu"
    msg = "^--device cuda: torch sees no CUDA device here; use --device auto or --device cpu$"
    with pytest.raises(InputError, match=msg):
        resolve_device("cuda")


def test_any_latent_dim_trains(make_samples):
    s = make_samples(64)
    for d in (1, 18):
        m = train(s, TrainConfig(latent_dim=d, **{**SMALL, "epochs": 1}))
        mu, lv = m.encode(s.data)
        assert mu.shape == lv.shape == (64, d) and np.isfinite(mu).all()
