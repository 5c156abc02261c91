import json
import shutil

import h5py
import numpy as np
import pytest
import torch

from dvi.data.schema import write_samples
from dvi.errors import ArtifactError
from dvi.model.io import load_model, save_model
from dvi.model.train import TrainConfig, train

SMALL = {"epochs": 2, "batch_size": 64, "hidden": (32, 32), "k": 5}


@pytest.fixture(scope="module")
def saved(tmp_path_factory, make_samples):
    torch.set_num_threads(1)
    d = tmp_path_factory.mktemp("io")
    s = make_samples()
    write_samples(d / "s.h5", s)
    m = train(s, TrainConfig(latent_dim=3, seed=2, **SMALL))
    save_model(d / "m.h5", m, inputs={"samples": d / "s.h5"})
    return d, s, m


@pytest.mark.parametrize("kind", ["dvae", "vae"])
def test_round_trip_is_bit_exact(tmp_path, samples, kind):
    m = train(samples, TrainConfig(model=kind, latent_dim=2, seed=1, **SMALL))
    save_model(tmp_path / "m.h5", m)
    back = load_model(tmp_path / "m.h5")
    a, b = m.network.state_dict(), back.network.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert back.config == m.config and back.arch == m.arch
    np.testing.assert_array_equal(back.mean, m.mean)
    np.testing.assert_array_equal(back.std, m.std)
    for k, v in m.history.items():
        np.testing.assert_array_equal(back.history[k], v)
    mu_a, lv_a = m.encode(samples.data)
    mu_b, lv_b = back.encode(samples.data)
    np.testing.assert_array_equal(mu_a, mu_b)
    np.testing.assert_array_equal(lv_a, lv_b)
    np.testing.assert_array_equal(m.decode(mu_a), back.decode(mu_b))


def test_file_holds_weights_as_datasets_and_no_pickle(saved):
    d, _, _m = saved
    with h5py.File(d / "m.h5") as f:
        assert f.attrs["schema"] == "dvi.model/1" and f.attrs["latent_dim"] == 3 and f.attrs["model"] == "dvae"
        cfg = json.loads(f.attrs["model_config"])
        assert cfg["architecture"]["latent_dim"] == 3 and cfg["train"]["hidden"] == [32, 32]
        assert f["weights/psi.weight"].shape == (3, 32)
        assert "weights/whiten.running_cov" in f and f["history/loss"].shape == (2,)
        kinds = set()
        f.visititems(lambda n, o: kinds.add(o.dtype.kind) if isinstance(o, h5py.Dataset) else None)
        assert kinds <= {"f"}  # only float arrays: no opaque/pickled blobs


def _tamper(src, dst, fn):
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        fn(f)


def test_a_model_of_another_latent_dim_is_refused(saved, tmp_path):
    d, _, _ = saved

    def to_two(f):
        cfg = json.loads(f.attrs["model_config"])
        cfg["architecture"]["latent_dim"] = 2
        cfg["train"]["latent_dim"] = 2
        f.attrs["model_config"] = json.dumps(cfg)
        f.attrs["latent_dim"] = 2

    _tamper(d / "m.h5", tmp_path / "m2.h5", to_two)
    msg = r"weights 'psi.weight' have shape \(3, 32\), expected \(2, 32\) for latent_dim 2"
    with pytest.raises(ArtifactError, match=msg):
        load_model(tmp_path / "m2.h5")


def test_wrong_schemas_are_refused(saved, tmp_path):
    d, _, _ = saved
    with pytest.raises(ArtifactError, match=r"s.h5 has schema 'dvi.samples/1'; expected dvi.model/1$"):
        load_model(d / "s.h5")
    _tamper(d / "m.h5", tmp_path / "m9.h5", lambda f: f.attrs.__setitem__("schema", "dvi.model/9"))
    with pytest.raises(ArtifactError, match=r"has schema 'dvi.model/9'; expected dvi.model/1$"):
        load_model(tmp_path / "m9.h5")
    _tamper(d / "m.h5", tmp_path / "bad.h5", lambda f: f.attrs.__setitem__("model_config", "{not json"))
    with pytest.raises(ArtifactError, match=r"attribute 'model_config' is not a valid dvi.model/1 config"):
        load_model(tmp_path / "bad.h5")
    _tamper(d / "m.h5", tmp_path / "nan.h5", lambda f: f["weights/psi.bias"].__setitem__(0, np.nan))
    with pytest.raises(ArtifactError, match=r"weights 'psi.bias' contain NaN or inf"):
        load_model(tmp_path / "nan.h5")


def test_damaged_weights_are_one_line_not_garbage(saved, tmp_path):
    """Weights carry HDF5 Fletcher-32 checksums: 4000 overwritten bytes are an error, never a model."""
    d, _, _ = saved
    bad = tmp_path / "damaged.h5"
    shutil.copy(d / "m.h5", bad)
    with h5py.File(bad) as f:
        ds = f["weights/trunk.0.2.weight"]
        assert ds.fletcher32
        info = ds.id.get_chunk_info(0)
    raw = bytearray(bad.read_bytes())
    raw[info.byte_offset + 100 : info.byte_offset + 4100] = bytes(4000)
    bad.write_bytes(bytes(raw))
    with pytest.raises(ArtifactError) as exc:
        load_model(bad)
    assert str(exc.value) == (
        f"{bad}: dataset 'weights/trunk.0.2.weight' cannot be read (Can't synchronously read "
        "data (filter returned failure during read)); the file is damaged"
    )


def test_models_written_before_checksums_still_load_and_absurd_weights_are_refused(saved, tmp_path):
    d, _, m = saved

    def strip_checksums(f):
        for name in list(f["weights"]):
            data = f[f"weights/{name}"][()]
            del f[f"weights/{name}"]
            f.create_dataset(f"weights/{name}", data=data)

    _tamper(d / "m.h5", tmp_path / "old.h5", strip_checksums)
    back = load_model(tmp_path / "old.h5")
    assert all(torch.equal(back.network.state_dict()[k], v) for k, v in m.network.state_dict().items())
    _tamper(tmp_path / "old.h5", tmp_path / "huge.h5", lambda f: f["weights/psi.bias"].__setitem__(0, 4.5e33))
    with pytest.raises(ArtifactError, match=r"weights 'psi.bias' hold values up to 4.5e\+33; the file is damaged"):
        load_model(tmp_path / "huge.h5")
