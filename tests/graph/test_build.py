"""Graph construction: kNN in the latent / ambient space, symmetric CSR, stored lengths, file round trip."""

import numpy as np
import pytest

from dvi.data.schema import read_graph, write_graph
from dvi.errors import ArtifactError, InputError
from dvi.graph.build import GraphConfig, build_graph, connected_components, knn_csr


def test_knn_csr_is_symmetric_and_contains_the_k_nearest():
    rng = np.random.default_rng(0)
    x = rng.random((300, 2))
    indptr, indices = knn_csr(x, 5)
    n = len(x)
    rows = np.repeat(np.arange(n), np.diff(indptr))
    pairs = set(zip(rows.tolist(), indices.tolist()))
    assert all((b, a) in pairs for a, b in pairs)
    assert not any(a == b for a, b in pairs)
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    for i in range(0, n, 37):  # every node keeps its 5 true nearest neighbours
        assert set(np.argsort(d[i])[:5]) <= set(indices[indptr[i] : indptr[i + 1]])
    assert np.all(np.diff(indices[indptr[0] : indptr[1]]) > 0)  # sorted columns


def test_build_graph_weights_lengths_and_round_trip(tmp_path, embedding_pca, collected_samples):
    s = collected_samples(1000)
    emb = embedding_pca(s)
    g = build_graph(emb, s, GraphConfig(k=8), embedding_path="e.h5", samples_path="s.h5")
    rows = np.repeat(np.arange(g.n_nodes), np.diff(g.indptr))
    np.testing.assert_allclose(g.weights, np.linalg.norm(emb.z[g.indices] - emb.z[rows], axis=1), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(g.joint_length, np.linalg.norm(s.q[g.indices] - s.q[rows], axis=1), rtol=1e-5)
    np.testing.assert_array_equal(g.q, s.q)
    assert connected_components(g).max() == 0
    write_graph(tmp_path / "g.h5", g)
    h = read_graph(tmp_path / "g.h5")
    np.testing.assert_array_equal(h.indices, g.indices)
    np.testing.assert_array_equal(h.ee, g.ee)
    assert (h.space, h.k, h.embedding, h.samples) == ("latent", 8, "e.h5", "s.h5")


def test_ambient_space_uses_standardised_18d_and_max_edge_prunes(embedding_pca, collected_samples):
    s = collected_samples(1000)
    g = build_graph(embedding_pca(s), s, GraphConfig(k=6, space="ambient"))
    assert g.x.shape == (1000, 18) and g.space == "ambient"
    np.testing.assert_allclose(g.x.mean(0), 0, atol=1e-4)
    pruned = build_graph(embedding_pca(s), s, GraphConfig(k=6, max_edge_rad=3.0))
    assert 0 < pruned.n_edges < g.n_edges and pruned.joint_length.max() <= 3.0


def test_bad_config_and_mismatched_embedding(embedding_pca, collected_samples):
    with pytest.raises(InputError, match="--space must be one of latent, ambient"):
        GraphConfig(space="r18")
    with pytest.raises(InputError, match="--k must be >= 1"):
        GraphConfig(k=0)
    s = collected_samples(1000)
    emb = embedding_pca(collected_samples(4000))
    with pytest.raises(ArtifactError, match="the embedding has 4000 rows but its samples file has 1000"):
        build_graph(emb, s, GraphConfig())
