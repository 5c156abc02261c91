import json
import os
from dataclasses import dataclass

import h5py
import numpy as np
import pytest

from dvi.data.artifact import (
    atomic_dir,
    atomic_path,
    check_writable,
    open_h5,
    put,
    read_header,
    replacing,
    reset_written,
    sha256_file,
    together,
    write_h5,
    written,
)
from dvi.data.records import read_dataclass, write_dataclass
from dvi.data.schema import EMBEDDING, GRAPH, SAMPLES, Embedding, write_embedding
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
    with pytest.raises(RuntimeError), write_h5(out, SAMPLES) as f:
        put(f, "samples", np.zeros((2, 18)))
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_incomplete_layout_is_not_renamed(tmp_path):
    out = tmp_path / "a.h5"
    with pytest.raises(ArtifactError, match=r"lacks the attribute 'columns'"), write_h5(out, SAMPLES) as f:
        put(f, "samples", np.zeros((2, 18)))
    assert list(tmp_path.iterdir()) == []


def test_existing_output_needs_force(tmp_path):
    out = tmp_path / "a.h5"
    _write(out)
    with pytest.raises(OutputExistsError, match=r"exists; pass --force to overwrite it"):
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
        with pytest.raises(InputError, match=r"cannot write to"):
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
    with pytest.raises(ArtifactError, match=r"is not a dvi artifact"), open_h5(plain, SAMPLES):
        pass
    text = tmp_path / "t.h5"
    text.write_text("hello")
    with pytest.raises(ArtifactError, match=r"is not an HDF5 file"), open_h5(text, SAMPLES):
        pass


def test_stale_input_is_refused(tmp_path):
    src = tmp_path / "in.bin"
    src.write_bytes(b"abc")
    out = tmp_path / "a.h5"
    _write(out, inputs={"source": src})
    with open_h5(out, SAMPLES):
        pass
    src.write_bytes(b"changed")
    with pytest.raises(ArtifactError, match=r"is stale: its input source"), open_h5(out, SAMPLES):
        pass


# --------------------------------------------------------------------------- what --force may replace


def test_out_onto_a_fifo_a_device_or_a_folder_is_refused_even_with_force(tmp_path):
    fifo = tmp_path / "pipe.h5"
    os.mkfifo(fifo)
    with pytest.raises(InputError) as exc:
        _write(fifo, force=True)
    assert str(exc.value) == f"{fifo} is a FIFO, not a regular file; dvi writes only regular files"
    assert fifo.is_fifo()
    with pytest.raises(InputError) as exc:
        check_writable("/dev/null", force=True)
    assert str(exc.value) == "/dev/null is a device, not a regular file; dvi writes only regular files"
    with pytest.raises(InputError) as exc:
        check_writable(tmp_path, force=True)
    assert str(exc.value) == f"{tmp_path} is a directory, not a file path"


def test_out_equal_to_an_input_is_refused_through_links(tmp_path):
    src = tmp_path / "in.h5"
    _write(src)
    before = src.read_bytes()
    (tmp_path / "link.h5").symlink_to(src)
    os.link(src, tmp_path / "hard.h5")
    for out in (src, tmp_path / "link.h5", tmp_path / "hard.h5", tmp_path / "." / "in.h5"):
        with pytest.raises(InputError) as exc:
            _write(out, force=True, inputs={"samples": src})
        assert str(exc.value) == f"{out} is the input samples ({src}); write the output to another path"
    assert src.read_bytes() == before


def test_inputs_are_recorded_absolute_so_staleness_holds_from_any_folder(tmp_path, monkeypatch):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    monkeypatch.chdir(tmp_path / "a")
    src = tmp_path / "a" / "in.bin"
    src.write_bytes(b"one")
    _write("out.h5", inputs={"source": "in.bin"})
    with h5py.File("out.h5") as f:
        assert json.loads(f.attrs["inputs"])["source"]["path"] == str(src)
    src.write_bytes(b"two")
    monkeypatch.chdir(tmp_path / "b")
    with pytest.raises(ArtifactError, match=r"out.h5 is stale: its input source \(.*/a/in.bin\) changed"):
        with open_h5(tmp_path / "a" / "out.h5", SAMPLES):
            pass


def test_a_failed_write_removes_the_folders_it_made(tmp_path):
    out = tmp_path / "new" / "deeper" / "a.h5"
    check_writable(out, force=False)
    assert not (tmp_path / "new").exists()  # checking creates nothing
    with pytest.raises(RuntimeError), write_h5(out, SAMPLES):
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_a_file_where_a_folder_must_go_is_refused(tmp_path):
    (tmp_path / "figures").write_text("not a folder")
    with pytest.raises(InputError) as exc:
        check_writable(tmp_path / "figures" / "x.png", force=True)
    assert str(exc.value) == f"cannot create folder {tmp_path / 'figures'}: {tmp_path / 'figures'} is not a folder"


def test_outputs_written_together_appear_together_or_not_at_all(tmp_path):
    reset_written()
    with pytest.raises(RuntimeError), together():
        _write(tmp_path / "a.h5")
        assert not (tmp_path / "a.h5").exists()  # renamed only at the end
        with atomic_path(tmp_path / "fig" / "b.png") as tmp:
            tmp.write_bytes(b"png")
        raise RuntimeError("the figure failed")
    assert list(tmp_path.iterdir()) == [] and written() == []
    with pytest.raises(RuntimeError):  # both written, then a failure: the folders made for them go too
        with together():
            _write(tmp_path / "art" / "a.h5")
            with atomic_path(tmp_path / "art" / "figures" / "b.png") as tmp:
                tmp.write_bytes(b"png")
            raise RuntimeError("late")
    assert list(tmp_path.iterdir()) == [] and written() == []
    with together():
        _write(tmp_path / "a.h5")
        with atomic_path(tmp_path / "fig" / "b.png") as tmp:
            tmp.write_bytes(b"png")
    assert (tmp_path / "a.h5").is_file() and (tmp_path / "fig" / "b.png").read_bytes() == b"png"
    assert written() == [tmp_path / "a.h5", tmp_path / "fig" / "b.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.h5", "fig"]


def test_a_report_folder_is_replaced_whole_and_an_old_output_restored_on_failure(tmp_path):
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "old.png").write_bytes(b"old")
    with pytest.raises(OutputExistsError), atomic_dir(rep, force=False):
        pass
    with pytest.raises(RuntimeError), atomic_dir(rep, force=True) as tmp:
        (tmp / "report.md").write_text("new")
        raise RuntimeError("boom")
    assert sorted(p.name for p in rep.iterdir()) == ["old.png"]
    with atomic_dir(rep, force=True) as tmp:
        (tmp / "report.md").write_text("new")
    assert sorted(p.name for p in rep.iterdir()) == ["report.md"]
    out = tmp_path / "e.h5"
    _write(out)
    before = out.read_bytes()
    with pytest.raises(RuntimeError), replacing(out):
        _write(out)
        raise RuntimeError("the report failed")
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.h5", "rep"]


def test_a_directory_given_as_input_is_named_as_such(tmp_path):
    with pytest.raises(ArtifactError) as exc, open_h5(tmp_path, SAMPLES):
        pass
    assert str(exc.value) == f"{tmp_path} is a directory, not a dvi artifact"


def test_read_header_gives_what_was_written_and_checks_the_schema(tmp_path):
    src = tmp_path / "in.txt"
    src.write_text("x")
    emb = Embedding(z=np.zeros((3, 2), np.float32), collision=np.array([0.0, 1.0, 0.0]))
    write_embedding(tmp_path / "e.h5", emb, inputs={"model": src})
    attrs, inputs = read_header(tmp_path / "e.h5", EMBEDDING)
    assert attrs["schema"] == EMBEDDING and int(attrs["latent_dim"]) == 2
    assert inputs["model"]["path"] == str(src.resolve()) and len(inputs["model"]["sha256"]) == 64
    with pytest.raises(ArtifactError, match=r"expected dvi.graph/1"):
        read_header(tmp_path / "e.h5", GRAPH)


def test_dataclass_record_round_trip(tmp_path):
    @dataclass
    class Rec:
        task: int
        name: str
        q: np.ndarray
        reasons: list

    rec = Rec(3, "dvae", np.arange(6.0).reshape(2, 3), ["first estimate", "plan late"])
    write_dataclass(tmp_path / "r.h5", "test/1", rec, method="dvae+ols")
    back = read_dataclass(tmp_path / "r.h5", "test/1", Rec)
    assert back.task == 3 and back.name == "dvae" and back.reasons == rec.reasons
    np.testing.assert_array_equal(back.q, rec.q)
    with pytest.raises(ValueError, match=r"is not a other/1 file"):
        read_dataclass(tmp_path / "r.h5", "other/1", Rec)
