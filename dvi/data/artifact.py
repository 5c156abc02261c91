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
import shutil
import signal
import stat
import subprocess
import sys
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from dvi import __version__
from dvi.data.layouts import validate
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
            capture_output=True,
            text=True,
            timeout=5,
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


#: Outputs this process renamed into place (for a true "interrupted" message); see `written`.
_WRITTEN: list[Path] = []
_SIGNALS = {getattr(signal, n) for n in ("SIGINT", "SIGTERM") if hasattr(signal, n)}


def written() -> list[Path]:
    """The outputs renamed into place since the last `reset_written` (the CLI resets it per command)."""
    return list(_WRITTEN)


def reset_written() -> None:
    _WRITTEN.clear()


@contextlib.contextmanager
def signals_blocked() -> Iterator[None]:
    """Hold SIGINT / SIGTERM for a few instructions (a rename and its record happen together or not at all)."""
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    except (AttributeError, ValueError, OSError):  # pragma: no cover - not on this platform / thread
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _existing_ancestor(path: Path) -> Path:
    p = path.parent if str(path.parent) else Path(".")
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    return p


def _input_paths(inputs: Mapping[str, str | Path] | Iterable[str | Path] | None) -> list[tuple[str, Path]]:
    if not inputs:
        return []
    if isinstance(inputs, Mapping):
        return [(str(k), Path(v)) for k, v in inputs.items() if v is not None]
    return [(str(v), Path(v)) for v in inputs if v is not None]


def same_file(a: str | Path, b: str | Path) -> bool:
    """True when a and b name the same file (symlinks followed, same inode), or the same resolved path."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return Path(a).resolve() == Path(b).resolve()


def check_writable(
    path: str | Path,
    force: bool,
    inputs: Mapping[str, str | Path] | Iterable[str | Path] | None = None,
    what: str = "",
) -> Path:
    """Refuse an output that exists without `force`, that is not a regular file (a folder, FIFO, device,
    socket), that is one of `inputs` (after following symlinks), or whose folder cannot be written.
    Nothing is created; return the path."""
    path = Path(path)
    label = f"{what} {path}" if what else str(path)
    for name, inp in _input_paths(inputs):
        if (os.path.lexists(inp) and os.path.lexists(path) and same_file(path, inp)) or (
            Path(os.path.abspath(path)) == Path(os.path.abspath(inp))
        ):
            who = f"the input {name}" if name != str(inp) else "an input"
            raise InputError(f"{label} is {who} ({inp}); write the output to another path")
    if os.path.lexists(path):
        try:
            mode = os.stat(path).st_mode
        except OSError:  # a dangling symlink: replacing the link is fine
            mode = stat.S_IFREG
        if stat.S_ISDIR(mode):
            raise InputError(f"{label} is a directory, not a file path")
        if not stat.S_ISREG(mode):
            kind = (
                "FIFO"
                if stat.S_ISFIFO(mode)
                else "device"
                if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
                else "socket"
                if stat.S_ISSOCK(mode)
                else "special file"
            )
            raise InputError(f"{label} is a {kind}, not a regular file; dvi writes only regular files")
        if not force:
            raise OutputExistsError(f"{label} exists; pass --force to overwrite it")
    _check_folder(path)
    return path


def _check_folder(path: Path) -> None:
    """The nearest existing ancestor of `path` must be a folder this process can create files in."""
    base = _existing_ancestor(path)
    if not base.is_dir():
        raise InputError(f"cannot create folder {path.parent}: {base} is not a folder")
    probe = base / f".{path.name}.probe-{os.getpid()}"
    try:
        probe.touch()
        probe.unlink()
    except OSError as exc:
        raise InputError(f"cannot write to {base}: {exc.strerror or exc}") from None


def make_parents(path: str | Path) -> list[Path]:
    """Create the missing folders above `path`; return those created (deepest last)."""
    path = Path(path)
    missing = []
    p = path.parent if str(path.parent) else Path(".")
    while not os.path.lexists(p) and p != p.parent:
        missing.append(p)
        p = p.parent
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        remove_folders(missing[::-1])
        raise InputError(f"cannot create folder {path.parent}: {exc.strerror or exc}") from None
    return missing[::-1]


def remove_folders(created: list[Path]) -> None:
    """Remove folders made by `make_parents` again, deepest first, where they are still empty."""
    for p in reversed(created):
        with contextlib.suppress(OSError):
            p.rmdir()


def temp_name(path: str | Path, suffix: str = "") -> Path:
    """A hidden temporary name beside `path` (same folder, so the rename is atomic)."""
    path = Path(path)
    return path.with_name(f".{path.name}.tmp-{os.getpid()}{suffix}")


#: Open `together()` blocks, innermost last: outputs whose rename waits for the block's end.
_DEFERRED: list[list[tuple[Path, Path, list[Path]]]] = []


def _rename(tmp: Path, path: Path) -> None:
    with signals_blocked():
        os.replace(tmp, path)
        _WRITTEN.append(path)


@contextlib.contextmanager
def atomic_path(
    path: str | Path,
    force: bool = False,
    inputs: Mapping[str, str | Path] | Iterable[str | Path] | None = None,
    suffix: str = "",
) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds
    (inside `together()`, only when that whole block succeeds).

    Folders created for it are removed again when the block fails; no temporary file is left
    behind on an exception, Ctrl-C or SIGTERM (which the CLI turns into KeyboardInterrupt).
    """
    path = check_writable(path, force, inputs)
    created = make_parents(path)
    tmp = temp_name(path, suffix)
    try:
        yield tmp
        if not tmp.exists():
            raise InputError(f"{path} was not written")
        check_writable(path, force, inputs)  # nothing special appeared there meanwhile
        if _DEFERRED:
            _DEFERRED[-1].append((tmp, path, created))
            return
        _rename(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        remove_folders(created)
        raise


@contextlib.contextmanager
def together() -> Iterator[None]:
    """Every output of the block (`write_h5`, `atomic_path`) is written to its temporary name and all are
    renamed into place only when the whole block has succeeded: a stage's artifact and its figures
    appear together or not at all."""
    batch: list[tuple[Path, Path, list[Path]]] = []
    _DEFERRED.append(batch)
    try:
        yield
    except BaseException:
        _discard(batch)
        raise
    finally:
        _DEFERRED.remove(batch)
    try:
        for i, (tmp, path, _) in enumerate(batch):  # noqa: B007 (i names the first not renamed)
            _rename(tmp, path)
    except BaseException as exc:
        _discard(batch[i:])
        if isinstance(exc, OSError):
            raise InputError(f"cannot rename into {path}: {exc.strerror or exc}") from None
        raise


def _discard(batch: list[tuple[Path, Path, list[Path]]]) -> None:
    for tmp, _, created in reversed(batch):  # deepest folders were made last
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        remove_folders(created)


def check_folder_output(path: str | Path, force: bool, what: str = "") -> Path:
    """Refuse an output folder that exists as something else, that exists without `force`, or whose parent
    cannot be written; nothing is created."""
    path = Path(path)
    label = f"{what} {path}" if what else str(path)
    if os.path.lexists(path):
        if not path.is_dir():
            raise InputError(f"{label} exists and is not a folder")
        if any(path.iterdir()) and not force:
            raise OutputExistsError(f"{label} exists; pass --force to overwrite it")
    _check_folder(path)
    return path


@contextlib.contextmanager
def atomic_dir(path: str | Path, force: bool = False, what: str = "") -> Iterator[Path]:
    """Yield a temporary folder beside `path`; on success it replaces `path` (an old folder is removed only
    after the new one is in place); on failure it is removed and `path` is left as it was."""
    path = check_folder_output(path, force, what)
    created = make_parents(path)
    tmp = temp_name(path)
    old = path.with_name(f".{path.name}.old-{os.getpid()}")
    try:
        tmp.mkdir()
        yield tmp
        check_folder_output(path, force, what)
        with signals_blocked():
            if os.path.lexists(path):
                os.replace(path, old)
            os.replace(tmp, path)
            _WRITTEN.append(path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if os.path.lexists(old) and not os.path.lexists(path):
            os.replace(old, path)
        remove_folders(created)
        raise
    with signals_blocked():  # a few files; an interrupt waits for it
        shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def replacing(path: str | Path) -> Iterator[None]:
    """For an output that must be in place before its stage ends (a report reads its .h5): an existing
    `path` is moved aside during the block; if the block fails, what it wrote at `path` is removed and
    the old file put back; if it succeeds, the old file is deleted."""
    path = Path(path)
    old = path.with_name(f".{path.name}.old-{os.getpid()}")
    had = os.path.lexists(path) and os.path.isfile(path)
    try:
        if had:
            with signals_blocked():
                os.replace(path, old)
        yield
    except BaseException:
        with signals_blocked():
            if path in _WRITTEN:
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
                _WRITTEN.remove(path)
            if had and os.path.lexists(old):
                os.replace(old, path)
        raise
    if had:
        with signals_blocked(), contextlib.suppress(FileNotFoundError):
            old.unlink()


@contextlib.contextmanager
def write_h5(
    path: str | Path,
    schema: str,
    config: Any = None,
    inputs: Mapping[str, str | Path] | None = None,
    force: bool = False,
) -> Iterator[h5py.File]:
    """Open a new artifact for writing, stamped with provenance; atomic on success.

    Input paths are recorded absolute, with their SHA-256, so staleness is checked from any
    folder. The schema's required datasets and attributes are checked before the rename.
    """
    inputs = dict(inputs or {})
    check_writable(path, force, inputs)
    records = {}
    for name, p in inputs.items():
        p = Path(p)
        records[name] = {"path": os.path.abspath(p), "sha256": sha256_file(p)}
    with atomic_path(path, force, inputs) as tmp:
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
            f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            f.attrs["inputs"] = json.dumps(records, sort_keys=True)
            yield f
            validate(f, schema, str(path))


def put(f: h5py.Group, name: str, data: Any, compress: bool | None = None) -> h5py.Dataset:
    """Create dataset `name`; arrays over 64 KiB get gzip + shuffle; every numeric array gets HDF5's
    Fletcher-32 checksum, so a damaged chunk is an error when read, never silent garbage."""
    arr = np.asarray(data)
    if compress is None:
        compress = arr.nbytes > 65536 and arr.dtype.kind in "fiub"
    kwargs: dict[str, Any] = {"compression": "gzip", "compression_opts": 4, "shuffle": True} if compress else {}
    if arr.ndim > 0 and arr.dtype.kind in "fiub":
        kwargs["fletcher32"] = True
    return f.create_dataset(name, data=arr, **kwargs)


def read_inputs(f: h5py.File) -> dict[str, dict[str, str]]:
    """The input records {name: {path, sha256}} of an open artifact."""
    try:
        raw = f.attrs.get("inputs", "{}")
        records = json.loads(raw)
    except (TypeError, ValueError, OSError, RuntimeError):
        return {}
    if not isinstance(records, dict):
        return {}
    return {
        str(k): {"path": str(r.get("path", "")), "sha256": str(r.get("sha256", ""))}
        for k, r in records.items()
        if isinstance(r, dict)
    }


def read_config(f: h5py.File) -> dict[str, Any]:
    """The resolved config stored in an open artifact."""
    try:
        config = json.loads(f.attrs.get("config", "{}"))
    except (TypeError, ValueError, OSError, RuntimeError):
        return {}
    return config if isinstance(config, dict) else {}


@contextlib.contextmanager
def open_any(path: str | Path) -> Iterator[h5py.File]:
    """Open any HDF5 file read-only, with one-line errors for a missing, non-HDF5 or damaged file.

    An HDF5 read error inside the block (a bad checksum, a damaged gzip chunk, a truncated
    file) becomes one `ArtifactError` line naming the file.
    """
    path = Path(path)
    if os.path.isdir(path):
        raise ArtifactError(f"{path} is a directory, not a dvi artifact")
    if not path.exists():
        raise ArtifactError(f"{path}: no such file")
    if not path.is_file():
        raise ArtifactError(f"{path} is not a regular file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        text = str(exc)
        if "signature not found" in text:
            raise ArtifactError(f"{path} is not an HDF5 file") from None
        if "truncated" in text:
            raise ArtifactError(f"{path} is a truncated HDF5 file") from None
        raise ArtifactError(f"{path} is not a readable HDF5 file ({' '.join(text.split())[:120]})") from None
    try:
        with f:
            yield f
    except (OSError, RuntimeError) as exc:
        detail = " ".join(str(exc).split())[:160]
        raise ArtifactError(f"{path} cannot be read ({detail}); the file is damaged") from None


@contextlib.contextmanager
def open_h5(path: str | Path, schema: str | tuple[str, ...], check_stale: bool = True) -> Iterator[h5py.File]:
    """Open an artifact read-only after checking its schema, required layout and freshness.

    `schema` may list several accepted schemas. Stale means an input recorded in the
    artifact still exists at its path but no longer has the recorded SHA-256 (paths are
    recorded absolute; a relative one, from older files, is taken from the working folder).
    """
    path = Path(path)
    accepted = (schema,) if isinstance(schema, str) else tuple(schema)
    with open_any(path) as f:
        found = f.attrs.get("schema")
        if isinstance(found, bytes):
            found = found.decode(errors="replace")
        if found is None:
            raise ArtifactError(
                f"{path} is not a dvi artifact (no 'schema' attribute); expected {' or '.join(accepted)}"
            )
        if not isinstance(found, str) or found not in accepted:
            raise ArtifactError(f"{path} has schema {found!r}; expected {' or '.join(accepted)}")
        validate(f, str(found), str(path))
        if check_stale:
            for name, record in read_inputs(f).items():
                p = Path(record["path"])
                if record["path"] and p.is_file() and sha256_file(p) != record["sha256"]:
                    raise ArtifactError(
                        f"{path} is stale: its input {name} ({p}) changed since it was made; rebuild it"
                    )
        yield f


def read_header(
    path: str | Path, schema: str | tuple[str, ...], check_stale: bool = False
) -> tuple[dict[str, Any], dict[str, dict[str, str]]]:
    """(root attributes, input records) of an artifact, through `open_h5` (schema and layout checked; no
    dataset is read). Staleness is not checked unless asked: the readers of the datasets check it."""
    with open_h5(path, schema, check_stale=check_stale) as f:
        attrs = {k: (v.decode(errors="replace") if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        return attrs, read_inputs(f)
