import h5py
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from dvi.cli import app
from dvi.data.schema import Samples, read_embedding, write_samples
from dvi.world.limits import Q_MAX, Q_MIN

runner = CliRunner(env={"DVI_NO_PROGRESS": "1"})


def make_samples(path, n=300, seed=0, nan=False):
    rng = np.random.default_rng(seed)
    data = rng.uniform(-1, 1, (n, 18)).astype(np.float32)
    data[:, :7] = Q_MIN + (Q_MAX - Q_MIN) * (0.5 + 0.45 * data[:, :7])  # inside the joint limits
    data[:, 17] = (rng.random(n) < 0.5).astype(np.float32)
    if nan:
        data[5, 2] = np.nan
    write_samples(path, Samples(data, 0.05, seed))
    return data


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


def one_line_error(res, text):
    assert res.exit_code == 2, res.output
    assert text in res.output and "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1, res.output


def test_train_d3_two_epochs_then_embed(tmp_path):
    data = make_samples(tmp_path / "s.h5")
    res = runner.invoke(
        app,
        [
            "train",
            "--samples",
            str(tmp_path / "s.h5"),
            "--out",
            str(tmp_path / "m.h5"),
            "--latent-dim",
            "3",
            "--epochs",
            "2",
            "--seed",
            "1",
            "--device",
            "cpu",
        ],
    )
    assert res.exit_code == 0, res.output
    assert "D=3" in res.output and "2 epochs" in res.output
    other = tmp_path / "other.h5"  # embed works on any samples file, not only the training one
    other_data = make_samples(other, n=120, seed=9)
    out = tmp_path / "art" / "embedding.h5"
    res = runner.invoke(app, ["embed", "--model", str(tmp_path / "m.h5"), "--samples", str(other), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "flag_knn10_accuracy" in res.output and "trustworthiness_q" in res.output
    emb = read_embedding(out)
    assert emb.z.shape == (120, 3) and emb.z.dtype == np.float32
    np.testing.assert_array_equal(emb.collision, other_data[:, 17])
    with h5py.File(out) as f:
        assert f.attrs["schema"] == "dvi.embedding/1" and f.attrs["latent_dim"] == 3 and f.attrs["model"] == "dvae"
        assert f["z_logvar"].shape == (120, 3) and "quality_flag_knn10_accuracy" in f.attrs
        assert "model" in f.attrs["inputs"] and "samples" in f.attrs["inputs"]
    assert (tmp_path / "art" / "figures" / "embedding.png").read_bytes()[:4] == b"\x89PNG"
    res = runner.invoke(
        app,
        [
            "embed",
            "--model",
            str(tmp_path / "m.h5"),
            "--samples",
            str(other),
            "--out",
            str(tmp_path / "art" / "embedding-vae.h5"),
        ],
    )
    assert res.exit_code == 0 and (tmp_path / "art" / "figures" / "embedding-vae.png").is_file()
    assert data.shape == (300, 18)


def test_vae_ablation_trains(tmp_path):
    make_samples(tmp_path / "s.h5")
    res = runner.invoke(
        app,
        [
            "train",
            "--samples",
            str(tmp_path / "s.h5"),
            "--out",
            str(tmp_path / "m.h5"),
            "--model",
            "vae",
            "--epochs",
            "1",
        ],
    )
    assert res.exit_code == 0, res.output
    with h5py.File(tmp_path / "m.h5") as f:
        assert f.attrs["model"] == "vae" and "weights/whiten.running_cov" not in f


@pytest.mark.parametrize("d", ["0", "19"])
def test_train_refuses_latent_dim_out_of_range(tmp_path, d):
    make_samples(tmp_path / "s.h5")
    res = runner.invoke(
        app, ["train", "--samples", str(tmp_path / "s.h5"), "--out", str(tmp_path / "m.h5"), "--latent-dim", d]
    )
    one_line_error(res, f"--latent-dim must be between 1 and 18, got {d}")
    assert not (tmp_path / "m.h5").exists()


def _train_one_epoch(tmp_path) -> None:
    """samples s.h5 and a one-epoch model m.h5 in tmp_path."""
    make_samples(tmp_path / "s.h5")
    res = runner.invoke(
        app, ["train", "--samples", str(tmp_path / "s.h5"), "--out", str(tmp_path / "m.h5"), "--epochs", "1"]
    )
    assert res.exit_code == 0


def test_train_refuses_wrong_schema_and_nans(tmp_path):
    _train_one_epoch(tmp_path)
    res = runner.invoke(app, ["train", "--samples", str(tmp_path / "m.h5"), "--out", str(tmp_path / "m2.h5")])
    one_line_error(res, "has schema 'dvi.model/1'; expected dvi.samples/1")
    make_samples(tmp_path / "nan.h5", nan=True)
    res = runner.invoke(app, ["train", "--samples", str(tmp_path / "nan.h5"), "--out", str(tmp_path / "m2.h5")])
    one_line_error(res, "nan.h5: 1 sample rows contain NaN or inf (first: row 5); re-collect the samples")
    assert not (tmp_path / "m2.h5").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.h5", "nan.h5", "s.h5"]  # no temp files left


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the no-CUDA message")
def test_train_cuda_without_gpu(tmp_path):
    make_samples(tmp_path / "s.h5")
    res = runner.invoke(
        app, ["train", "--samples", str(tmp_path / "s.h5"), "--out", str(tmp_path / "m.h5"), "--device", "cuda"]
    )
    one_line_error(res, "--device cuda: torch sees no CUDA device here")
    assert not (tmp_path / "m.h5").exists()


def test_embed_refuses_bad_inputs(tmp_path):
    _train_one_epoch(tmp_path)
    out = tmp_path / "e" / "embedding.h5"
    base = ["embed", "--model", str(tmp_path / "m.h5"), "--out", str(out)]
    one_line_error(
        runner.invoke(
            app, ["embed", "--model", str(tmp_path / "s.h5"), "--samples", str(tmp_path / "s.h5"), "--out", str(out)]
        ),
        "has schema 'dvi.samples/1'; expected dvi.model/1",
    )
    one_line_error(
        runner.invoke(app, [*base, "--samples", str(tmp_path / "m.h5")]),
        "has schema 'dvi.model/1'; expected dvi.samples/1",
    )
    one_line_error(
        runner.invoke(app, [*base, "--samples", str(tmp_path / "s.h5"), "--latent-dim", "3"]),
        "has latent_dim 2, but --latent-dim 3 was asked for",
    )
    make_samples(tmp_path / "nan.h5", nan=True)
    one_line_error(
        runner.invoke(app, [*base, "--samples", str(tmp_path / "nan.h5")]),
        "1 sample rows contain NaN or inf (first: row 5)",
    )
    assert not out.exists() and not (tmp_path / "e" / "figures").exists()


def test_embed_figure_obeys_force_and_train_refuses_its_own_input(tmp_path):
    _train_one_epoch(tmp_path)
    out = tmp_path / "art" / "embedding.h5"
    (tmp_path / "art" / "figures").mkdir(parents=True)
    (tmp_path / "art" / "figures" / "embedding.png").write_bytes(b"keep me")
    res = runner.invoke(
        app, ["embed", "--model", str(tmp_path / "m.h5"), "--samples", str(tmp_path / "s.h5"), "--out", str(out)]
    )
    one_line_error(res, f"figure {tmp_path / 'art' / 'figures' / 'embedding.png'} exists; pass --force to overwrite it")
    assert not out.exists() and (tmp_path / "art" / "figures" / "embedding.png").read_bytes() == b"keep me"
    before = (tmp_path / "s.h5").read_bytes()
    res = runner.invoke(app, ["train", "--samples", str(tmp_path / "s.h5"), "--out", str(tmp_path / "s.h5"), "--force"])
    one_line_error(
        res, f"{tmp_path / 's.h5'} is the input samples ({tmp_path / 's.h5'}); write the output to another path"
    )
    assert (tmp_path / "s.h5").read_bytes() == before


def test_samples_outside_the_joint_limits_or_with_bad_flags_do_not_train(tmp_path):
    data = make_samples(tmp_path / "s.h5")
    for col, value, text in (
        (0, 25.0, "dataset 'samples' row 3: q1 = 25 rad is outside its limits [-2.8973, 2.8973]"),
        (17, 7.0, "dataset 'samples' row 3 is 7; collision flags must be 0 or 1"),
    ):
        bad = data.copy()
        bad[3, col] = value
        with h5py.File(tmp_path / "s.h5", "r+") as f:
            f["samples"][...] = bad
        res = runner.invoke(app, ["train", "--samples", str(tmp_path / "s.h5"), "--out", str(tmp_path / "m.h5")])
        one_line_error(res, f"{tmp_path / 's.h5'}: {text}")
        assert not (tmp_path / "m.h5").exists()
