"""Closed-loop evaluation. `run_task` (`dvi.evaluation.episode_runner`) runs one episode of one task."""

from __future__ import annotations

__all__ = ["run_task"]


def __getattr__(name: str):
    if name == "run_task":
        # the control loop and the planners: slow to import, so only when asked for
        from dvi.evaluation.episode_runner import run_task

        return run_task
    raise AttributeError(f"module 'dvi.evaluation' has no attribute {name!r}")
