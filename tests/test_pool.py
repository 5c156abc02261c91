"""The worker pool: a kill leaves no worker and no pool thread behind."""

from __future__ import annotations

import time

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
