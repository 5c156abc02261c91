"""Ctrl-C and SIGTERM: no worker outlives the command (also after SIGKILL), no temp file, a true message."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from dvi.commands._common import stage
from tests.commands.processes import alive, all_gone, descendants

ENV = {**os.environ, "DVI_NO_PROGRESS": "1"}


def _start(args, need: int, tmp: Path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "dvi.cli", *map(str, args)],
        cwd=tmp,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 60
    kids: list[int] = []
    while time.monotonic() < deadline and proc.poll() is None:
        kids = [k for k in descendants(proc.pid) if alive(k)]
        if len(kids) >= need:
            break
        time.sleep(0.2)
    assert len(kids) >= need, (
        f"workers never started: {proc.poll()} {proc.stderr.read() if proc.poll() is not None else ''}"
    )
    time.sleep(1.0)  # the workers are busy now
    return proc, descendants(proc.pid)


def test_sigterm_of_collect_with_two_workers_leaves_no_process_and_no_file(tmp_path):
    proc, kids = _start(
        ["collect", "--samples", "400000", "--workers", "2", "--out", tmp_path / "d" / "s.h5"], 2, tmp_path
    )
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143, err
    assert b"interrupted: nothing was written" in err and b"Traceback" not in err
    assert all_gone(kids) == []
    assert list(tmp_path.iterdir()) == []


def test_workers_die_with_a_sigkilled_parent(tmp_path):
    proc, kids = _start(["collect", "--samples", "400000", "--workers", "2", "--out", tmp_path / "s.h5"], 2, tmp_path)
    proc.kill()
    proc.communicate(timeout=30)
    assert all_gone(kids) == []


def test_sigterm_of_evaluate_with_two_workers_leaves_no_process_and_no_file(tmp_path, static_task):
    import numpy as np

    from dvi.data.schema import TASK_FIELDS, Scenarios, write_scenarios

    one = static_task()
    many = Scenarios(
        **{
            k: (np.repeat(v, 40, axis=0) if k in TASK_FIELDS and isinstance(v, np.ndarray) else v)
            for k, v in one.__dict__.items()
        }
    )
    write_scenarios(tmp_path / "sc.h5", many)
    # Enough slow episodes (0.5 s OMPL calls) that the run cannot end before the signal.
    proc, kids = _start(
        [
            "evaluate",
            "--scenarios",
            "sc.h5",
            "--methods",
            "direct,rrtconnect",
            "--workers",
            "2",
            "--ompl-budget",
            "0.5",
            "--out",
            "out/e.h5",
            "--report",
            "rep",
        ],
        2,
        tmp_path,
    )
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143, err
    assert b"interrupted: nothing was written" in err and b"Traceback" not in err
    assert all_gone(kids) == []
    kept = tmp_path / "out" / "e.h5.partial"  # episodes finished before the signal are kept for --resume
    if kept.exists():
        assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "sc.h5"]
        assert [p.name for p in (tmp_path / "out").iterdir()] == ["e.h5.partial"]
        assert b"kept in out/e.h5.partial; the same command with --resume runs the rest" in err
    else:
        assert sorted(p.name for p in tmp_path.iterdir()) == ["sc.h5"]


# --------------------------------------------------------------------------- the message is true


def _app(body):
    app = typer.Typer()

    @app.command()
    @stage
    def main() -> None:
        body()

    return app


def _write(path) -> None:
    from dvi.data.schema import Samples, write_samples
    from tests.data.helpers import valid_samples

    write_samples(path, Samples(valid_samples(10), 0.05, 0))


def test_an_interrupt_after_the_rename_says_the_file_was_written(tmp_path):
    out = tmp_path / "s.h5"

    def body():
        _write(out)
        raise KeyboardInterrupt  # e.g. Ctrl-C during a figure drawn after the artifact

    res = CliRunner().invoke(_app(body), [])
    assert res.exit_code == 130
    assert res.output.strip() == f"interrupted: {out} was already written; the rest of the stage was not"
    res = CliRunner().invoke(_app(lambda: (_ for _ in ()).throw(KeyboardInterrupt())), [])
    assert res.exit_code == 130 and res.output.strip() == "interrupted: nothing was written"


def test_sigterm_is_handled_like_ctrl_c(tmp_path):
    out = tmp_path / "s.h5"

    def body():
        from dvi.data.artifact import write_h5
        from dvi.data.schema import SAMPLES

        with write_h5(out, SAMPLES):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        raise AssertionError("not reached")

    before = signal.getsignal(signal.SIGTERM)
    res = CliRunner().invoke(_app(body), [])
    assert res.exit_code == 143 and res.output.strip() == "interrupted: nothing was written"
    assert list(tmp_path.iterdir()) == []  # the temporary file is gone
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is the command's only


@pytest.mark.parametrize(
    "args",
    [
        ["collect", "--samples", "5"],
        ["train", "--samples", "s.h5"],
        ["embed", "--model", "m.h5", "--samples", "s.h5"],
        ["scenarios", "--count", "2"],
        ["evaluate", "--scenarios", "sc.h5", "--methods", "direct"],
    ],
)
def test_a_negative_seed_is_refused_by_every_command_with_the_same_line(tmp_path, args):
    from dvi.cli import app

    res = CliRunner().invoke(app, [*args, "--seed", "-1", "--out", str(tmp_path / "o.h5")])
    assert res.exit_code == 2, res.output
    assert res.output.strip() == "error: --seed must be a whole number from 0 to 4294967295 (2**32 - 1), got -1"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "args, text",
    [
        (
            ["collect", "--samples", str(10**12)],
            "error: --samples must be at most 10,000,000 (the most rows a dvi samples file may hold), got 1,000,000,000,000",
        ),
        (
            ["scenarios", "--count", str(10**12)],
            "error: --count must be at most 10,000 (each task is checked solvable, about 0.15 s a task on 2 cores), got "
            "1,000,000,000,000",
        ),
        (
            ["scenarios", "--count", "2", "--kind", "flying", "--throw-distance", "100,200"],
            "error: --throw-distance (m) must be at most 10 (a throw that can reach the arm), got max 200",
        ),
    ],
)
def test_absurd_sizes_are_refused_up_front_with_the_limit(tmp_path, args, text):
    from dvi.cli import app

    t0 = time.monotonic()
    res = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "o.h5")])
    assert res.exit_code == 2 and res.output.strip() == text
    assert time.monotonic() - t0 < 5 and list(tmp_path.iterdir()) == []
