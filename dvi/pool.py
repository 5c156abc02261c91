"""Worker processes that die with their parent: the one executor seam of `collect` and `evaluate`.

`process_pool` is a `ProcessPoolExecutor` whose workers
- ignore SIGINT (Ctrl-C reaches the whole process group; the parent decides) and take
  SIGTERM's default action (a forked worker would otherwise inherit the CLI's handler),
- ask Linux to SIGKILL them when the parent dies (`PR_SET_PDEATHSIG`), so even a
  SIGKILL of the parent leaves no orphan computing for minutes.
`stop_pool(pool, kill=True)` ends every worker at once (on an error, Ctrl-C or SIGTERM);
`kill=False` is the ordinary shutdown.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import multiprocessing as mp
import os
import signal
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent_pid: int) -> None:
    with contextlib.suppress(Exception):
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)


def _init_worker(parent_pid: int, initializer: Callable[..., Any] | None, initargs: tuple) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent(parent_pid)
    if initializer is not None:
        initializer(*initargs)


def process_pool(
    workers: int, start_method: str, initializer: Callable[..., Any] | None = None, initargs: tuple = ()
) -> ProcessPoolExecutor:
    """A pool of `workers` processes started by `start_method` ('fork' | 'spawn') that die with this process."""
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context(start_method),
        initializer=_init_worker,
        initargs=(os.getpid(), initializer, initargs),
    )


def stop_pool(pool: ProcessPoolExecutor, kill: bool) -> None:
    """Shut the pool down; with `kill`, SIGKILL every worker first and wait for each (no orphan, no zombie)."""
    if not kill:
        pool.shutdown(wait=True)
        return
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(Exception):
            p.kill()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(timeout=10)
    # A worker killed while it sent a result (a collect chunk is 288 kB, several pipe buffers) leaves half a
    # message in the result pipe, and the manager thread would wait in recv() for the rest forever (and the
    # interpreter, which joins that thread at exit, with it). This process holds the pipe's last open write
    # end; closing it turns the wait into an end-of-file, which the thread reads as a broken pool.
    result_queue = getattr(pool, "_result_queue", None)
    with contextlib.suppress(Exception):
        result_queue._writer.close()
    # With its workers dead the pool's manager thread sees a broken pool and ends; waiting for it here
    # keeps it from writing to its closed wake-up pipe at interpreter exit (a stray traceback on stderr).
    # The wait is bounded: on a signal the process must end even if the thread never notices.
    # The thread is read before shutdown(), which drops the pool's reference to it.
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    if manager is not None:
        manager.join(timeout=10)
