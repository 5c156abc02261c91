"""What every stage command shares: the console, one-line errors, progress bars, parsing."""

from __future__ import annotations

import contextlib
import functools
import os
import signal
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from dvi.data.artifact import reset_written, written
from dvi.errors import DviError, InputError

console = Console(stderr=False, highlight=False, soft_wrap=True)
err_console = Console(stderr=True, highlight=False)

F = TypeVar("F", bound=Callable[..., Any])


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C so that every cleanup path runs."""


#: The signal that stopped the stage (a C extension such as Ray's may re-raise Terminated as a KeyboardInterrupt).
_STOPPED_BY: list[int] = []


def _on_signal(signum, frame):
    """First SIGINT / SIGTERM: stop the stage (KeyboardInterrupt); later ones are ignored so cleanup can finish."""
    _STOPPED_BY.append(signum)
    for s in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(ValueError, OSError):
            signal.signal(s, signal.SIG_IGN)
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


#: Callables that say what a stopped stage keeps on purpose (e.g. finished episodes for --resume); see keep_note.
_KEPT: list[Callable[[], str | None]] = []


def keep_note(note: Callable[[], str | None]) -> None:
    """Register `note()`: called if the stage stops (error, Ctrl-C, SIGTERM), its text (if any) ends the line."""
    _KEPT.append(note)


def _kept() -> str:
    notes = []
    for note in _KEPT:
        with contextlib.suppress(Exception):
            if text := note():
                notes.append(text)
    return "; ".join(notes)


def interrupted_message() -> str:
    """What an interrupted stage leaves behind, truthfully: nothing, or the outputs already renamed into place
    (and what it keeps on purpose)."""
    done = written()
    kept = _kept()
    if not done:
        return "nothing was written" + (f"; {kept}" if kept else "")
    names = ", ".join(str(p) for p in done)
    return f"{names} {'was' if len(done) == 1 else 'were'} already written; the rest of the stage was not" + (
        f"; {kept}" if kept else ""
    )


def stage(func: F) -> F:
    """Run a command body; show a `DviError` as one red line and exit with its code; Ctrl-C (exit 130) and
    SIGTERM (exit 143) stop it the same way: temporary files removed, worker processes ended, and a line
    that says what (if anything) was already written."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        reset_written()
        _KEPT.clear()
        _STOPPED_BY.clear()
        previous = {}
        for s in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(ValueError, OSError):  # not the main thread: leave the signals alone
                previous[s] = signal.signal(s, _on_signal)
        try:
            return func(*args, **kwargs)
        except DviError as exc:
            done = written()
            verb = "was" if len(done) == 1 else "were"
            note = f" ({', '.join(map(str, done))} {verb} already written)" if done else ""
            kept = _kept()
            note += f"; {kept}" if kept else ""
            err_console.print(f"[red]error:[/red] {exc}{note}", soft_wrap=True)
            raise typer.Exit(exc.exit_code) from None
        except KeyboardInterrupt as exc:
            err_console.print(f"[red]interrupted[/red]: {interrupted_message()}", soft_wrap=True)
            term = isinstance(exc, Terminated) or _STOPPED_BY[:1] == [signal.SIGTERM]
            raise typer.Exit(143 if term else 130) from None
        finally:
            for s, handler in previous.items():
                with contextlib.suppress(ValueError, OSError, TypeError):
                    signal.signal(s, handler if handler is not None else signal.SIG_DFL)

    return wrapper  # type: ignore[return-value]


def progress_bar(transient: bool = False) -> Progress:
    """A rich progress bar with count, elapsed and remaining time."""
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=transient,
        disable=os.environ.get("DVI_NO_PROGRESS") == "1",
    )


def parse_floats(text: str, n: int, what: str) -> np.ndarray:
    """'a,b,c' -> float array of length n, or an `InputError` naming `what`."""
    parts = [p for p in text.replace(" ", "").split(",") if p]
    try:
        values = np.array([float(p) for p in parts])
    except ValueError:
        raise InputError(f"{what} must be {n} comma-separated numbers, got {text!r}") from None
    if len(values) != n or not np.all(np.isfinite(values)):
        raise InputError(f"{what} must be {n} comma-separated finite numbers, got {text!r}")
    return values
