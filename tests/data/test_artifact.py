import json
import os

import h5py
import numpy as np
import pytest

from dvi.data.artifact import check_writable, open_h5, put, sha256_file, write_h5
from dvi.data.schema import SAMPLES
from dvi.errors import ArtifactError, InputError, OutputExistsError


def _write(path, **kw):
    with write_h5(path, SAMPLES, config={"n": 1}, **kw) as f:
        put(f, "samples", np.zeros((2, 18), np.float32))
        f.attrs["columns"] = "x"
        f.attrs["obstacle_radius"] = 0.05
        f.attrs["seed"] = 0


def test_provenance_is_recorded(tmp_path):
    src = tmp_path / "in.bin"
    src.write_bytes(b"abc")
    out = tmp_path / "a.h5"
    _write(out, inputs={"source": src})
    with h5py.File(out) as f:
        for key in ("schema", "dvi_version", "git_commit", "command_line", "config", "created", "inputs"):
            assert key in f.attrs
        assert json.loads(f.attrs["config"]) == {"n": 1}
        assert json.loads(f.attrs["inputs"])["source"]["sha256"] == sha256_file(src)


def test_failed_write_leaves_nothing(tmp_path):
    out = tmp_path / "a.h5"
    with pytest.raises(RuntimeError):
        with write_h5(out, SAMPLES) as f:
            put(f, "samples", np.zeros((2, 18)))
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_incomplete_layout_is_not_renamed(tmp_path):
    out = tmp_path / "a.h5"
    with pytest.raises(ArtifactError, match="lacks the attribute 'columns'"):
        with write_h5(out, SAMPLES) as f:
            put(f, "samples", np.zeros((2, 18)))
    assert list(tmp_path.iterdir()) == []


def test_existing_output_needs_force(tmp_path):
    out = tmp_path / "a.h5"
    _write(out)
    with pytest.raises(OutputExistsError, match="exists; pass --force to overwrite it"):
        _write(out)
    _write(out, force=True)


def test_unwritable_folder_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o500)
    try:
        if os.access(ro, os.W_OK) and os.geteuid() == 0:
            target = "/proc/dvi-test.h5"  # root ignores modes; /proc refuses files
        else:
            target = ro / "a.h5"
        with pytest.raises(InputError, match="cannot write to"):
            check_writable(target, force=False)
    finally:
        os.chmod(ro, 0o700)


def test_open_rejects_wrong_schema_and_non_dvi_files(tmp_path):
    out = tmp_path / "a.h5"
    _write(out)
    with pytest.raises(ArtifactError, match=r"has schema 'dvi.samples/1'; expected dvi.graph/1"):
        with open_h5(out, "dvi.graph/1"):
            pass
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as f:
        f["x"] = 1
    with pytest.raises(ArtifactError, match="is not a dvi artifact"):
        with open_h5(plain, SAMPLES):
            pass
    text = tmp_path / "t.h5"
    text.write_text("hello")
    with pytest.raises(ArtifactError, match="is not an HDF5 file"):
        with open_h5(text, SAMPLES):
            pass


def test_stale_input_is_refused(tmp_path):
    src = tmp_path / "in.bin"
    src.write_bytes(b"abc")
    out = tmp_path / "a.h5"
    _write(out, inputs={"source": src})
    with open_h5(out, SAMPLES):
        pass
    src.write_bytes(b"changed")
    with pytest.raises(ArtifactError, match="is stale: its input source"):
        with open_h5(out, SAMPLES):
            pass
