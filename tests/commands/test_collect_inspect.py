import os
import signal
import subprocess
import sys
import time

import h5py
import pytest
from typer.testing import CliRunner

from dvi.cli import app

runner = CliRunner()


def test_collect_then_inspect(tmp_path):
    out = tmp_path / "s.h5"
    res = runner.invoke(app, ["collect", "--samples", "200", "--seed", "3", "--workers", "1", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "200 samples" in res.output
    res = runner.invoke(app, ["inspect", str(out)])
    assert res.exit_code == 0 and "dvi.samples/1" in res.output and "(200, 18)" in res.output


def test_collect_refuses_to_overwrite(tmp_path):
    out = tmp_path / "s.h5"
    out.write_bytes(b"keep me")
    res = runner.invoke(app, ["collect", "--samples", "10", "--out", str(out)])
    assert res.exit_code == 2 and "exists; pass --force to overwrite it" in res.output
    assert out.read_bytes() == b"keep me"


@pytest.mark.parametrize("n", ["0", "-5"])
def test_collect_refuses_non_positive_counts(tmp_path, n):
    out = tmp_path / "s.h5"
    res = runner.invoke(app, ["collect", "--samples", n, "--out", str(out)])
    assert res.exit_code == 2 and "--samples must be a positive whole number" in res.output
    assert not out.exists()


def test_collect_refuses_unwritable_path(tmp_path):
    res = runner.invoke(app, ["collect", "--samples", "10", "--out", "/proc/dvi/s.h5"])
    assert res.exit_code == 2 and "cannot" in res.output and "Traceback" not in res.output


def test_inspect_refuses_non_dvi_files(tmp_path):
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as f:
        f["x"] = 1
    res = runner.invoke(app, ["inspect", str(plain)])
    assert res.exit_code == 2 and "is not a dvi artifact (no 'schema' attribute)" in res.output
    res = runner.invoke(app, ["inspect", str(tmp_path / "missing.h5")])
    assert res.exit_code == 2 and "no such file" in res.output


def test_ctrl_c_leaves_no_partial_output(tmp_path):
    out = tmp_path / "s.h5"
    proc = subprocess.Popen(
        [sys.executable, "-m", "dvi.cli", "collect", "--samples", "400000", "--workers", "1", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "DVI_NO_PROGRESS": "1"},
    )
    time.sleep(4)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert list(tmp_path.iterdir()) == []


def test_every_stage_has_help_with_units():
    for stage in (
        "collect",
        "train",
        "embed",
        "build-graph",
        "scenarios",
        "track",
        "plan",
        "evaluate",
        "report",
        "inspect",
    ):
        res = runner.invoke(app, [stage, "--help"])
        assert res.exit_code == 0, stage
    assert "(m)" in runner.invoke(app, ["collect", "--help"]).output


def test_inspect_survives_a_malformed_inputs_attribute(tmp_path):
    out = tmp_path / "s.h5"
    res = runner.invoke(app, ["collect", "--samples", "20", "--workers", "1", "--out", str(out)])
    assert res.exit_code == 0, res.output
    for raw in ("{not json", "[1, 2]", '{"a": 3}'):
        with h5py.File(out, "r+") as f:
            f.attrs["inputs"] = raw
        res = runner.invoke(app, ["inspect", str(out)])
        assert res.exit_code == 0 and "Traceback" not in res.output, res.output
        assert "malformed" in res.output


def test_a_directory_as_input_is_named_a_directory(tmp_path):
    res = runner.invoke(app, ["inspect", str(tmp_path)])
    assert res.exit_code == 2 and res.output.strip() == f"error: {tmp_path} is a directory, not a dvi artifact"


def test_collect_onto_a_fifo_or_device_is_refused_with_force(tmp_path):
    fifo = tmp_path / "s.h5"
    os.mkfifo(fifo)
    res = runner.invoke(app, ["collect", "--samples", "5", "--out", str(fifo), "--force"])
    assert res.exit_code == 2
    assert res.output.strip() == f"error: {fifo} is a FIFO, not a regular file; dvi writes only regular files"
    assert fifo.is_fifo()
    res = runner.invoke(app, ["collect", "--samples", "5", "--out", "/dev/null", "--force"])
    assert res.exit_code == 2
    assert res.output.strip() == "error: /dev/null is a device, not a regular file; dvi writes only regular files"
