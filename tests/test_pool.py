"""The worker pool: a kill leaves no worker and no pool thread behind."""

from __future__ import annotations

import time

import numpy as np

from dvi.pool import process_pool, stop_pool


def _sleep(s: float) -> float:
    time.sleep(s)
    return s


def test_a_killed_pool_leaves_no_worker_and_no_manager_thread():
    pool = process_pool(2, "fork")
    futures = [pool.submit(_sleep, 30.0) for _ in range(4)]
    time.sleep(0.5)  # the workers are busy now
    workers = list(pool._processes.values())
    manager = pool._executor_manager_thread
    stop_pool(pool, kill=True)
    # A manager thread still running at interpreter exit races concurrent.futures' exit hook, which then
    # writes to the thread's closed wake-up pipe (a stray traceback after the CLI's last line).
    assert not manager.is_alive()
    assert not any(w.is_alive() for w in workers)
    assert all(f.done() for f in futures)


def _big(k: int) -> np.ndarray:
    return np.full(720_000, float(k))  # 5.8 MB: many pipe buffers, so a send is under way most of the time


def test_a_worker_killed_while_it_sends_a_result_leaves_no_manager_thread():
    pool = process_pool(2, "fork")
    futures = [pool.submit(_big, k) for k in range(400)]
    futures[0].result(timeout=30)  # results are streaming through the pipe now
    manager = pool._executor_manager_thread
    stop_pool(pool, kill=True)
    # Half a message in the result pipe used to keep the manager in recv() for good; the interpreter joins
    # that thread at exit, so the command hung after its last line.
    assert not manager.is_alive()
    assert all(f.done() for f in futures)
