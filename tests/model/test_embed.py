import numpy as np
import pytest

from dvi.data.schema import Samples
from dvi.errors import InputError
from dvi.model.embed import EmbedConfig, embed, embedding_figure, flag_knn_accuracy
from dvi.model.train import TrainConfig, train

SMALL = {"epochs": 2, "batch_size": 64, "hidden": (32, 32), "k": 5}


def test_flag_knn_accuracy_on_hand_made_codes():
    rng = np.random.default_rng(0)
    flag = (np.arange(1000) % 2).astype(np.float32)
    separated = np.column_stack([flag * 10 + rng.normal(0, 1, 1000), rng.normal(0, 1, 1000)])
    mixed = rng.normal(0, 1, (1000, 2))
    assert flag_knn_accuracy(separated, flag, 10, np.random.default_rng(1), 20000) == 1.0
    assert abs(flag_knn_accuracy(mixed, flag, 10, np.random.default_rng(1), 20000) - 0.5) < 0.1


def test_embed_returns_every_row_in_order_with_quality(samples):
    m = train(samples, TrainConfig(seed=0, **SMALL))
    emb = embed(m, samples, EmbedConfig(trust_subsample=100))
    mu, lv = m.encode(samples.data)
    np.testing.assert_array_equal(emb.z, mu)
    np.testing.assert_array_equal(emb.z_logvar, lv)
    np.testing.assert_array_equal(emb.collision, samples.data[:, 17])
    assert emb.z.dtype == np.float32 and emb.latent_dim == 2
    q = emb.quality
    assert set(q) >= {"flag_knn10_accuracy", "q_rmse_rad", "catch_point_error_m", "trustworthiness_q"}
    assert 0 <= q["flag_knn10_accuracy"] <= 1 and 0 <= q["trustworthiness_q"] <= 1
    dq = m.decode(mu)[:, :7] - samples.data[:, :7]
    assert q["q_rmse_rad"] == pytest.approx(np.sqrt(np.mean(dq.astype(np.float64) ** 2)))


def test_embed_refuses_nan_rows(samples):
    m = train(samples, TrainConfig(seed=0, **SMALL))
    data = samples.data.copy()
    data[3, 10] = np.nan
    with pytest.raises(InputError, match=r"^s.h5: 1 sample rows contain NaN or inf \(first: row 3\)"):
        embed(m, Samples(data, 0.05, 0), samples_path="s.h5")


@pytest.mark.parametrize("d", [1, 2, 3])
def test_embedding_figure_is_a_png(tmp_path, d):
    rng = np.random.default_rng(0)
    p = embedding_figure(tmp_path / "figures" / "e.png", rng.normal(size=(300, d)), rng.random(300) < 0.5)
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
