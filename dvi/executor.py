"""The one executor seam of `collect` and `evaluate`: independent units of work run in this process, in a
local process pool (`dvi.pool`), or as Ray tasks on a local instance or a cluster.

    with open_executor(ExecutorConfig("ray", workers=2)) as ex:
        scen = ex.share(path)                       # a file every worker can read (see `local_path`)
        for k, result in ex.run(fn, [(scen, 0), (scen, 1)]):   # (index of the item, fn(*item)), as they finish
            ...

- `local`, `workers == 1`: in this process, in order (what the tests and benchmarks use).
- `local`, `workers > 1`: `dvi.pool.process_pool` (workers ignore SIGINT and die with this process).
- `ray`: every item is one Ray task that asks for one CPU (planning time is wall time: a task must not share
  its core) and is retried (`RAY_RETRIES` times) when its worker dies. The address is `--ray-address`, else
  `RAY_ADDRESS`, else a local instance of `workers` CPUs is started (and shut down again at the end). Files
  given to `share` travel in Ray's object store, so worker nodes need no shared file system (only the same
  dvi environment); each worker writes a content-addressed copy under `<tmp>/dvi-ray-inputs/`.

Results never depend on the executor: units of work are seeded by what they are, not by who runs them.
On an error, Ctrl-C or SIGTERM every unit still running is stopped at once (pool workers killed, Ray tasks
cancelled with force, a local Ray instance shut down). A local Ray instance also dies with a SIGKILLed
driver: Ray fate-shares its raylet and workers with the driver, and a small watchdog (`_watchdog`) kills
Ray's two idle agent processes, which would otherwise linger for about a minute.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import os
import platform
import signal
import socket
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dvi.errors import DviError, InputError
from dvi.pool import process_pool, stop_pool

EXECUTORS = ("local", "ray")
#: Times a Ray task is re-run when its worker process (or node) dies.
RAY_RETRIES = 3


class ExecutorError(DviError):
    """A unit of work could not be run (a Ray task lost more often than it may be retried, no cluster)."""

    exit_code = 2


@dataclass(frozen=True)
class ExecutorConfig:
    """How units of work run: `kind` 'local' or 'ray'; `workers` processes (local) or the CPUs of a local Ray
    instance (ignored when connecting to a cluster, whose CPUs decide); `ray_address` of a running cluster
    (None: `RAY_ADDRESS`, else a new local instance)."""

    kind: str = "local"
    workers: int = 1
    ray_address: str | None = None

    def __post_init__(self) -> None:
        check_executor(self.kind)
        if self.workers < 1:
            raise InputError(f"--workers must be >= 1, got {self.workers}")


def check_executor(kind: str) -> None:
    """Refuse an unknown executor name (one line naming the choices)."""
    if kind not in EXECUTORS:
        raise InputError(f"--executor must be one of {', '.join(EXECUTORS)}, got {kind!r}")


# --------------------------------------------------------------------------- where a unit ran


@functools.cache
def cpu_model() -> str:
    """The CPU's model name (Linux /proc/cpuinfo; else what `platform` knows)."""
    with contextlib.suppress(OSError), open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
        for line in f:
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Hardware", "Processor", "cpu model") and value.strip():
                return " ".join(value.split())
    return platform.processor() or platform.machine() or "unknown"


def worker_cpus() -> int:
    """CPUs this process may run on (its affinity mask, which containers and batch systems narrow)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def host_info() -> dict[str, Any]:
    """Where this process runs: host name, CPU model, the CPUs it may use."""
    return {"host": socket.gethostname(), "cpu": cpu_model(), "cpus": worker_cpus()}


# --------------------------------------------------------------------------- files every worker can read


@dataclass(frozen=True)
class RayFile:
    """A file shipped through Ray's object store; `local_path` turns it into a path on the worker's node."""

    name: str
    sha256: str
    ref: Any  # ray.ObjectRef of the file's bytes


def local_path(handle: str | Path | RayFile) -> Path:
    """The path of a shared file in this process (a path is itself; a `RayFile` is copied once per node)."""
    if not isinstance(handle, RayFile):
        return Path(handle)
    folder = Path(tempfile.gettempdir()) / "dvi-ray-inputs" / handle.sha256
    path = folder / handle.name
    if not path.is_file():
        import ray  # ray: slow to import, only for a Ray-shared file

        data = ray.get(handle.ref)
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f".{handle.name}.tmp-{os.getpid()}-{threading.get_ident()}"
        try:
            tmp.write_bytes(data)
            os.replace(tmp, path)  # atomic: workers of one node may race, each writes whole files
        finally:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
    return path


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --------------------------------------------------------------------------- executors


class _Inline:
    kind = "local"

    def __init__(self, initializer: Callable[[], None] | None) -> None:
        self.initializer = initializer
        self.nodes = 1

    def share(self, path: str | Path) -> Path:
        return Path(path)

    def run(self, fn: Callable[..., Any], items: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        for k, args in enumerate(items):
            yield k, fn(*args)

    def stop(self, kill: bool) -> None:
        pass


class _Pool:
    kind = "local"

    def __init__(self, workers: int, start_method: str, initializer: Callable[[], None] | None) -> None:
        self.pool = process_pool(workers, start_method, initializer=initializer)
        self.nodes = 1

    def share(self, path: str | Path) -> Path:
        return Path(path)

    def run(self, fn: Callable[..., Any], items: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        futures = {self.pool.submit(fn, *args): k for k, args in enumerate(items)}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()

    def stop(self, kill: bool) -> None:
        stop_pool(self.pool, kill=kill)


_RAY_INITIALIZED: set[Any] = set()  # initializers already run in this (Ray worker) process


def _ray_call(fn: Callable[..., Any], initializer: Callable[[], None] | None, args: tuple) -> Any:
    """The body of every Ray task: the worker's one-time initializer, then fn(*args)."""
    if initializer is not None and initializer not in _RAY_INITIALIZED:
        initializer()
        _RAY_INITIALIZED.add(initializer)
    return fn(*args)


class _Ray:
    kind = "ray"

    def __init__(self, workers: int, address: str | None, initializer: Callable[[], None] | None) -> None:
        address = address or os.environ.get("RAY_ADDRESS") or None
        if address and "ray" not in sys.modules:  # Ray reads its authentication mode when imported
            _use_token_if_there()
        try:
            import ray  # ray: slow to import, and only after the token above is set
        except ImportError:  # pragma: no cover - ray is a dependency
            raise InputError("--executor ray needs the ray package: pip install 'ray==2.60.0'") from None
        self.ray = ray
        self.initializer = initializer
        self.started = False  # this process started (and so must shut down) the Ray instance
        self.watchdog: subprocess.Popen | None = None
        self.pending: list[Any] = []
        if not ray.is_initialized():
            if address:
                _probe(address)
            handlers = _signal_handlers()
            try:
                if address:
                    ray.init(address=address, logging_level=logging.ERROR, log_to_driver=False)
                else:
                    ray.init(
                        num_cpus=workers, include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False
                    )
            except (ConnectionError, RuntimeError, ValueError, TimeoutError) as exc:
                where = f"the Ray cluster at {address}" if address else "a local Ray instance"
                raise ExecutorError(f"cannot start or reach {where}: {' '.join(str(exc).split())[:200]}") from None
            finally:
                _restore_signal_handlers(handlers)  # ray.init installs its own SIGTERM handler
            self.started = True
            if not address:
                self.watchdog = _watchdog()
        self.nodes = sum(1 for n in ray.nodes() if n.get("Alive"))
        self.task = ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(_ray_call)

    def share(self, path: str | Path) -> RayFile:
        path = Path(path)
        return RayFile(path.name, _sha256(path), self.ray.put(path.read_bytes()))

    def run(self, fn: Callable[..., Any], items: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        ray = self.ray
        index = {}
        for k, args in enumerate(items):
            ref = self.task.remote(fn, self.initializer, tuple(args))
            index[ref] = k
        self.pending = list(index)
        while self.pending:
            # a short timeout keeps Ctrl-C and SIGTERM prompt while waiting
            ready, self.pending = ray.wait(self.pending, num_returns=1, timeout=0.5)
            if ready and self.pending:
                more, self.pending = ray.wait(self.pending, num_returns=len(self.pending), timeout=0)
                ready += more
            for ref in ready:
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:  # the unit itself raised: as it would locally
                    cause = getattr(exc, "cause", None)
                    raise (cause if isinstance(cause, BaseException) else ExecutorError(_ray_failure(exc, 0))) from None
                except ray.exceptions.RayError as exc:  # its worker or node died more often than retried
                    raise ExecutorError(_ray_failure(exc, RAY_RETRIES)) from None
                yield index[ref], result

    def stop(self, kill: bool) -> None:
        ray = self.ray
        if kill and not self.started:  # a cluster we only joined: stop our tasks there
            for ref in self.pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
        self.pending = []
        if self.started:
            handlers = _signal_handlers()
            try:
                with contextlib.suppress(Exception):
                    ray.shutdown()
            finally:
                _restore_signal_handlers(handlers)
        if self.watchdog is not None:
            with contextlib.suppress(OSError, ValueError):
                self.watchdog.stdin.write(b"done\n")
                self.watchdog.stdin.close()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.watchdog.wait(timeout=5)


def _use_token_if_there() -> None:
    """`ray start` enables token authentication by default since Ray 2.59, and a driver sends its token only in
    RAY_AUTH_MODE=token (which also works with a cluster that has authentication disabled): use the token when
    there is one (RAY_AUTH_TOKEN, RAY_AUTH_TOKEN_PATH or Ray's default ~/.ray/auth_token) and the mode is unset."""
    if os.environ.get("RAY_AUTH_MODE"):
        return
    if (
        os.environ.get("RAY_AUTH_TOKEN")
        or os.environ.get("RAY_AUTH_TOKEN_PATH")
        or (Path.home() / ".ray" / "auth_token").is_file()
    ):
        os.environ["RAY_AUTH_MODE"] = "token"


def _probe(address: str) -> None:
    """Refuse a host:port no Ray head listens on at once (ray.init would retry for minutes, printing warnings)."""
    host, sep, port = address.rpartition(":")
    if address.startswith("ray://") or not sep or not port.isdigit() or not host:
        return  # "auto", a Ray Client address: ray.init decides
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5).close()
    except OSError as exc:
        raise ExecutorError(
            f"cannot reach the Ray cluster at {address} ({exc.strerror or exc}); start it with "
            "`ray start --head` or fix --ray-address / RAY_ADDRESS"
        ) from None


def _ray_failure(exc: Exception, retries: int) -> str:
    text = " ".join(str(exc).split())
    after = f" after {retries} retries" if retries else ""
    return f"a Ray task failed{after} ({type(exc).__name__}: {text[:200]})"


def _signal_handlers() -> dict:
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}


def _restore_signal_handlers(handlers: dict) -> None:
    for s, h in handlers.items():
        with contextlib.suppress(ValueError, OSError, TypeError):
            signal.signal(s, h if h is not None else signal.SIG_DFL)


# The watchdog: a tiny process that reads its stdin; "done" means the driver shut Ray down itself. End of
# file without it means the driver died (SIGKILL): it then kills the processes it was told about, if they are
# still the same processes (same start time), which Ray's fate-sharing leaves running for about a minute.
_WATCHDOG = r"""
import os, signal, sys
signal.signal(signal.SIGINT, signal.SIG_IGN)
procs = [tuple(p.split(":")) for p in sys.argv[1:]]
line = sys.stdin.readline()
if line.strip() != "done":
    for pid, start in procs:
        try:
            with open(f"/proc/{pid}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[19] != start:
                    continue
            os.kill(int(pid), signal.SIGKILL)
        except (OSError, IndexError, ValueError):
            pass
"""


def _proc_start(pid: int) -> str | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _descendants(pid: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        kids = children.get(todo.pop(), [])
        out += kids
        todo += kids
    return out


def _watchdog() -> subprocess.Popen | None:
    """Start the watchdog over every process of the local Ray instance just started (Linux only)."""
    if not os.path.isdir("/proc"):  # pragma: no cover
        return None
    procs = [f"{p}:{s}" for p in _descendants(os.getpid()) if (s := _proc_start(p)) is not None]
    try:
        return subprocess.Popen(
            [sys.executable, "-c", _WATCHDOG, *procs],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    except OSError:  # pragma: no cover - Ray's own fate-sharing still ends the workers
        return None


@contextlib.contextmanager
def open_executor(
    config: ExecutorConfig, start_method: str = "fork", initializer: Callable[[], None] | None = None
) -> Iterator[Any]:
    """An executor for `config` (see the module doc); `initializer` runs once in every worker process
    (pool workers started by `start_method`, Ray workers before their first task). On leaving the block with
    an exception (an error, Ctrl-C, SIGTERM) every unit still running is stopped at once."""
    if config.kind == "ray":
        ex: Any = _Ray(config.workers, config.ray_address, initializer)
    elif config.workers > 1:
        ex = _Pool(config.workers, start_method, initializer)
    else:
        ex = _Inline(initializer)
    ok = False
    try:
        yield ex
        ok = True
    finally:
        ex.stop(kill=not ok)
