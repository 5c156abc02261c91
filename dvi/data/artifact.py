"""Atomic, provenance-stamped HDF5 artifacts.

Every artifact is written to a temporary name beside its target and renamed only
when complete, so an interrupted stage never leaves a half-written file. Root
attributes record the schema, dvi version, git commit, command line, resolved
config (JSON), creation time and the SHA-256 of every input artifact.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import functools
import hashlib
import json
import os
import subprocess
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from dvi import __version__
from dvi.errors import ArtifactError, InputError, OutputExistsError

PROVENANCE_ATTRS = ("schema", "dvi_version", "git_commit", "command_line", "config", "created", "inputs")


def sha256_file(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@functools.cache
def git_commit() -> str:
    """The commit of the dvi checkout, with '+dirty' if it has local changes; 'unknown' outside git."""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=5,
        ).stdout.strip()
        return commit + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {k: _jsonable(v) for k, v in dataclasses.asdict(value).items()}
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def config_json(config: Any) -> str:
    """A config (dataclass or mapping) as sorted JSON."""
    return json.dumps(_jsonable(config), sort_keys=True)


def check_writable(path: str | Path, force: bool) -> Path:
    """Refuse an existing output without `force`, or a folder that cannot be written; return the path."""
    path = Path(path)
    if path.exists() and not force:
        raise OutputExistsError(f"{path} exists; pass --force to overwrite it")
    if path.is_dir():
        raise InputError(f"{path} is a directory, not a file path")
    parent = path.parent if str(path.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create folder {parent}: {exc.strerror}") from None
    probe = parent / f".{path.name}.probe-{os.getpid()}"
    try:
        probe.touch()
        probe.unlink()
    except OSError as exc:
        raise InputError(f"cannot write to {parent}: {exc.strerror or exc}") from None
    return path


@contextlib.contextmanager
def atomic_path(path: str | Path, force: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds."""
    path = check_writable(path, force)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


@contextlib.contextmanager
def write_h5(
    path: str | Path,
    schema: str,
    config: Any = None,
    inputs: Mapping[str, str | Path] | None = None,
    force: bool = False,
) -> Iterator[h5py.File]:
    """Open a new artifact for writing, stamped with provenance; atomic on success.

    The schema's required datasets and attributes are checked before the rename.
    """
    from dvi.data.schema import validate  # schema imports this module

    inputs = dict(inputs or {})
    records = {}
    for name, p in inputs.items():
        p = Path(p)
        records[name] = {"path": str(p), "sha256": sha256_file(p)}
    with atomic_path(path, force) as tmp:
        try:
            handle = h5py.File(tmp, "w")
        except OSError as exc:
            raise InputError(f"cannot write {path}: {exc}") from None
        with handle as f:
            f.attrs["schema"] = schema
            f.attrs["dvi_version"] = __version__
            f.attrs["git_commit"] = git_commit()
            f.attrs["command_line"] = " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])
            f.attrs["config"] = config_json(config if config is not None else {})
            f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
            f.attrs["inputs"] = json.dumps(records, sort_keys=True)
            yield f
            validate(f, schema, str(path))


def put(f: h5py.Group, name: str, data: Any, compress: bool | None = None) -> h5py.Dataset:
    """Create dataset `name`; arrays over 64 KiB get gzip + shuffle."""
    arr = np.asarray(data)
    if compress is None:
        compress = arr.nbytes > 65536 and arr.dtype.kind in "fiub"
    kwargs = {"compression": "gzip", "compression_opts": 4, "shuffle": True} if compress else {}
    return f.create_dataset(name, data=arr, **kwargs)


def read_inputs(f: h5py.File) -> dict[str, dict[str, str]]:
    """The input records {name: {path, sha256}} of an open artifact."""
    raw = f.attrs.get("inputs", "{}")
    try:
        return json.loads(raw)
    except (TypeError, json.JSONDecodeError):
        return {}


def read_config(f: h5py.File) -> dict[str, Any]:
    """The resolved config stored in an open artifact."""
    try:
        return json.loads(f.attrs.get("config", "{}"))
    except (TypeError, json.JSONDecodeError):
        return {}


@contextlib.contextmanager
def open_any(path: str | Path) -> Iterator[h5py.File]:
    """Open any HDF5 file read-only, with one-line errors for a missing or non-HDF5 file."""
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path}: no such file")
    try:
        f = h5py.File(path, "r")
    except OSError:
        raise ArtifactError(f"{path} is not an HDF5 file") from None
    with f:
        yield f


@contextlib.contextmanager
def open_h5(path: str | Path, schema: str | tuple[str, ...], check_stale: bool = True) -> Iterator[h5py.File]:
    """Open an artifact read-only after checking its schema, required layout and freshness.

    `schema` may list several accepted schemas. Stale means an input recorded in the
    artifact still exists at its path but no longer has the recorded SHA-256.
    """
    from dvi.data.schema import validate

    path = Path(path)
    accepted = (schema,) if isinstance(schema, str) else tuple(schema)
    with open_any(path) as f:
        found = f.attrs.get("schema")
        if found is None:
            raise ArtifactError(f"{path} is not a dvi artifact (no 'schema' attribute); expected {' or '.join(accepted)}")
        if found not in accepted:
            raise ArtifactError(f"{path} has schema {found!r}; expected {' or '.join(accepted)}")
        validate(f, str(found), str(path))
        if check_stale:
            for name, record in read_inputs(f).items():
                p = Path(record.get("path", ""))
                if p.is_file() and sha256_file(p) != record.get("sha256"):
                    raise ArtifactError(
                        f"{path} is stale: its input {name} ({p}) changed since it was made; rebuild it"
                    )
        yield f
