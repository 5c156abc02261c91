from __future__ import annotations

import h5py
import pytest

from dvi.errors import ArtifactError, InputError
from dvi.evaluation.methods import check_graph_model, parse_method, parse_methods, resolve_graphs


def test_parse_names():
    s = parse_method("dvae")
    assert (s.base, s.latent_dim, s.estimator, s.kind, s.graph_key) == ("dvae", None, "ekf", "graph", "dvae")
    s = parse_method("dvae-3+oracle")
    assert (s.base, s.latent_dim, s.estimator, s.graph_key) == ("dvae", 3, "oracle", "dvae-3")
    assert parse_method("rrtconnect+bspline").kind == "ompl"
    assert parse_method("ambient").graph_key == "ambient"
    assert [m.name for m in parse_methods("dvae, vae,rrt")] == ["dvae", "vae", "rrt"]


@pytest.mark.parametrize("bad", ["foo", "rrt-3", "dvae+kalman", "dvae-x", ""])
def test_unknown_names_list_the_valid_ones(bad):
    with pytest.raises(InputError) as e:
        parse_methods(bad)
    msg = str(e.value)
    assert "valid" in msg and ("dvae-<D>" in msg or "ekf" in msg)


def test_missing_graphs_and_models(tmp_path):
    specs = parse_methods("vae")
    with pytest.raises(InputError, match=r"--graphs DIR"):
        resolve_graphs(specs, None, None, {})
    with pytest.raises(ArtifactError, match=r"not found"):
        resolve_graphs(specs, None, tmp_path, {})
    g = tmp_path / "graph-vae.h5"
    with h5py.File(g, "w") as f:
        f.attrs["schema"] = "dvi.graph/1"
        f.attrs["space"] = "latent"
        f.attrs["model"] = str(tmp_path / "vae.h5")
        for name in ("indptr", "indices", "weights"):  # the layout every graph reader checks
            f[name] = [0]
    with pytest.raises(ArtifactError, match=r"the model of graph .* is missing"):
        resolve_graphs(specs, None, tmp_path, {})
    (tmp_path / "vae.h5").write_bytes(b"x")
    assert resolve_graphs(specs, None, tmp_path, {}) == {"vae": g}
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f.attrs["schema"] = "dvi.samples/1"
    with pytest.raises(ArtifactError, match=r"has schema 'dvi.samples/1'; expected dvi.graph/1"):
        check_graph_model(tmp_path / "other.h5")


def test_every_registry_name_parses_to_its_entry_and_is_in_the_help():
    from dvi.evaluation.methods import METHODS, methods_help

    for base, m in METHODS.items():
        name = f"{base}-4+ols" if m.takes_dim else f"{base}+ols"
        s = parse_method(name)
        assert (s.base, s.kind, s.estimator) == (base, m.kind, "ols") and base in methods_help()
        assert s.dim == (4 if m.takes_dim else m.dim)
    assert parse_method("dvae-3+oracle").stem == "dvae-3" and parse_method("ambient").dim == 18
