"""Finished episodes kept beside the output while `dvi evaluate` runs, so that an interrupted run resumes.

    <out>.partial/
        run.json              what the run is: its config less how it ran (executor, workers, Ray address)
                              and the input paths, the SHA-256 of the scenarios and of every graph (by
                              method key), the dvi commit, the task count
        <method>/<task>.h5    one finished `EpisodeRecord`, written to a temporary name, synced and renamed

The folder is made when the first episode finishes and removed when the output (and its report) is in
place. After an interruption (Ctrl-C, SIGTERM, SIGKILL, a lost node) the same command with `--resume`
runs only the episodes that have no record and writes the same output; without `--resume` a folder that
holds finished episodes is refused, and so is one made by another run (other settings, inputs or code).
A record that cannot be read (a SIGKILL during its write leaves only a temporary name, never a half
record; a damaged disk might) is run again. Records are internal to this folder, never an artifact.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from dvi.data.artifact import config_json, git_commit, make_parents, remove_folders, sha256_file
from dvi.data.records import read_dataclass, write_dataclass
from dvi.errors import InputError
from dvi.evaluation.records import EpisodeRecord, PlanCalls

SUFFIX = ".partial"
RUN_FILE = "run.json"
RECORD_SCHEMA = "dvi.episode-record/1"
#: Config fields that say how a run was executed, not what it computes: they may change on --resume.
HOW_IT_RUNS = ("executor", "ray_address", "workers")
#: Input paths as typed: the run is pinned by the SHA-256 of the files instead (any working folder may resume).
PATHS = ("scenarios", "graph", "graphs_dir", "extra_graphs")


def partial_dir(out: str | Path) -> Path:
    """Where the finished episodes of an evaluation written to `out` are kept: `<out>.partial`."""
    out = Path(out)
    return out.with_name(out.name + SUFFIX)


def fingerprint(config: Any, graphs: dict[str, Path], tasks: int) -> dict[str, Any]:
    """What the episodes of a run depend on (and so what a resumed run must share)."""

    cfg = json.loads(config_json(config))
    for key in HOW_IT_RUNS + PATHS:
        cfg.pop(key, None)
    return {
        "config": cfg,
        "scenarios_sha256": sha256_file(config.scenarios),
        "graphs_sha256": {k: sha256_file(p) for k, p in sorted(graphs.items())},
        "tasks": int(tasks),
        "dvi_commit": git_commit(),
    }


def _first_difference(old: Any, new: Any, where: str = "") -> str:
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new)):
            if old.get(key) != new.get(key):
                return _first_difference(old.get(key), new.get(key), f"{where}.{key}" if where else str(key))
    return f"{where}: {old!r} then, {new!r} now"


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "+-._" else "_" for c in name)


class EpisodeStore:
    """The finished episodes of one evaluation run in `folder` (see the module doc)."""

    def __init__(self, folder: str | Path, run: dict[str, Any], resume: bool) -> None:
        self.folder = Path(folder)
        self.run = run
        self.created: list[Path] = []  # parent folders this store made (removed again if it keeps nothing)
        if os.path.lexists(self.folder):
            if not self.folder.is_dir():
                raise InputError(
                    f"{self.folder} exists and is not a folder; dvi evaluate keeps finished episodes there: remove it"
                )
            found = self.count()
            if found == 0:  # nothing finished: nothing to resume or to lose
                shutil.rmtree(self.folder, ignore_errors=True)
            elif not resume:
                raise InputError(
                    f"{self.folder} holds {found} finished episodes of an interrupted run; pass "
                    "--resume to run only the rest, or remove the folder to start over"
                )
            else:
                try:
                    old = json.loads((self.folder / RUN_FILE).read_text())
                except (OSError, ValueError):
                    raise InputError(
                        f"--resume: {self.folder / RUN_FILE} is missing or damaged; remove {self.folder} to start over"
                    ) from None
                if old != json.loads(json.dumps(run)):
                    raise InputError(
                        f"--resume: {self.folder} was made by another run "
                        f"({_first_difference(old, run)}); run the command that made it, "
                        "or remove the folder to start over"
                    )

    # ------------------------------------------------------------------ reading

    def count(self) -> int:
        """Finished episode records in the folder (0 if there is none)."""
        if not self.folder.is_dir():
            return 0
        return sum(1 for d in self.folder.iterdir() if d.is_dir() for p in d.glob("[0-9]*.h5"))

    def load(self, method: str, tasks: int) -> dict:
        """{task: EpisodeRecord} of `method` kept so far, for tasks < `tasks`; unreadable records are dropped
        (their episodes run again), so are temporary files left by a SIGKILL."""
        folder = self.folder / _safe(method)
        out = {}
        if not folder.is_dir():
            return out
        for p in folder.iterdir():
            if p.name.startswith("."):  # a write cut short by SIGKILL
                with contextlib.suppress(OSError):
                    p.unlink()
                continue
            stem = p.name.removesuffix(".h5")
            if not (p.name.endswith(".h5") and stem.isdigit() and int(stem) < tasks):
                continue
            try:
                rec = read_record(p)
            except Exception:
                with contextlib.suppress(OSError):
                    p.unlink()
                continue
            if rec.task == int(stem):
                out[rec.task] = rec
        return out

    # ------------------------------------------------------------------ writing

    def add(self, method: str, record) -> None:
        """Keep one finished episode (atomically: a record is complete or absent)."""
        if not self.folder.is_dir():
            self.created = make_parents(self.folder)
            self.folder.mkdir()
            _write_atomic(self.folder / RUN_FILE, lambda p: p.write_text(json.dumps(self.run, sort_keys=True)))
        folder = self.folder / _safe(method)
        folder.mkdir(exist_ok=True)
        _write_atomic(folder / f"{int(record.task)}.h5", lambda p: write_record(p, method, record))

    def discard_if_empty(self) -> None:
        """Remove the folder (and parents it made) when it keeps no finished episode."""
        if os.path.lexists(self.folder) and self.count() == 0:
            shutil.rmtree(self.folder, ignore_errors=True)

            remove_folders(self.created)

    def remove(self) -> None:
        """The run is complete (its output is in place): the kept episodes go."""
        shutil.rmtree(self.folder, ignore_errors=True)


def _write_atomic(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def _flat(record) -> dict[str, Any]:
    """An `EpisodeRecord`'s fields, its calls' as `call_<field>` (string tuples as lists)."""
    out = {f.name: getattr(record, f.name) for f in dataclasses.fields(record) if f.name != "calls"}
    for f in dataclasses.fields(record.calls):
        value = getattr(record.calls, f.name)
        out[f"call_{f.name}"] = list(value) if isinstance(value, tuple) else value
    return out


def _stored_class():
    """The flat dataclass a record file holds (`dvi.data.records` writes one level of fields)."""

    names = [f.name for f in dataclasses.fields(EpisodeRecord) if f.name != "calls"]
    names += [f"call_{f.name}" for f in dataclasses.fields(PlanCalls)]
    return dataclasses.make_dataclass("StoredEpisodeRecord", [(n, Any) for n in names])


def write_record(path: str | Path, method: str, record) -> None:
    """One `EpisodeRecord` as a small HDF5 file (`dvi.data.records`; its calls flat as `call_<field>`)."""
    write_dataclass(path, RECORD_SCHEMA, _stored_class()(**_flat(record)), method=method)


def read_record(path: str | Path):
    """The `EpisodeRecord` of a file written by `write_record` (raises on anything else)."""

    flat = dataclasses.asdict(read_dataclass(path, RECORD_SCHEMA, _stored_class()))
    calls = {f.name: flat.pop(f"call_{f.name}") for f in dataclasses.fields(PlanCalls)}
    calls["reason"], calls["route"] = tuple(calls["reason"]), tuple(calls["route"])
    calls["goal"] = np.asarray(calls["goal"], float).reshape(-1, 3)
    return EpisodeRecord(**flat, calls=PlanCalls(**calls))
