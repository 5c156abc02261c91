"""`show(config)`: one recorded episode as an animation (or one frame) and its timeline, or played in a GUI.

Nothing is re-simulated: the frames come from the stored t, q and the scenario file the
evaluation names (`dvi.evaluation.render`), the timeline from the same (`dvi.evaluation.timeline`).
Every file is written to a temporary name and renamed when complete.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from dvi.data.artifact import atomic_path, check_writable
from dvi.errors import InputError
from dvi.evaluation.episode import load_episode
from dvi.evaluation.render import (
    EncoderError,
    NoDisplayError,
    RenderOptions,
    default_still_time,
    display_problem,
    find_ffmpeg,
    frame_times,
    play_gui,
    render_frames,
    write_frames,
)
from dvi.evaluation.timeline import timeline_figure

FORMATS = (".gif", ".mp4", ".png")


@dataclass(frozen=True)
class ShowConfig:
    """What to show and how (sizes in px, times in s)."""

    evaluation: Path
    method: str
    task: int
    out: Path | None = None  # .gif, .mp4 or .png; None = beside the evaluation file
    scenarios: Path | None = None  # override the scenarios path the evaluation names
    gui: bool = False
    render: RenderOptions = RenderOptions()
    at: float | None = None  # time of a .png frame; None = the catch / closest approach
    timeline: bool = True
    force: bool = False

    def __post_init__(self) -> None:
        if self.task < 0:
            raise InputError(f"--task must be >= 0, got {self.task}")
        if self.out is not None and Path(self.out).suffix.lower() not in FORMATS:
            raise InputError(f"--out must end in {', '.join(FORMATS)}, got {str(self.out)!r}")
        if self.at is not None and not self.at >= 0:
            raise InputError(f"--at must be >= 0 s, got {self.at}")


@dataclass(frozen=True)
class ShowResult:
    """What `show` did: the files written (none for --gui), frame count and the episode's summary."""

    animation: Path | None
    timeline: Path | None
    frames: int
    width: int
    height: int
    summary: str
    plays: int = 0
    notes: tuple[str, ...] = field(default_factory=tuple)


def default_out(evaluation: Path, method: str, task: int) -> Path:
    """<folder of the evaluation>/<its stem>-<method>-task<i>.gif."""
    safe = "".join(ch if ch.isalnum() or ch in "+-_." else "_" for ch in method)
    return evaluation.with_name(f"{evaluation.stem}-{safe}-task{task}.gif")


def timeline_path(out: Path) -> Path:
    """episode.gif -> episode-timeline.png."""
    return out.with_name(f"{out.stem}-timeline.png")


def show(config: ShowConfig, progress: Callable[[int, int], None] | None = None) -> ShowResult:
    """Render (or play, with `gui`) episode `task` of `method`; `progress(done, total)` after each frame."""
    if config.gui and display_problem():  # before any file is read: say it at once
        raise NoDisplayError(display_problem())
    ep = load_episode(config.evaluation, config.method, config.task, config.scenarios)
    opts = config.render
    kind = "flying" if ep.flying else "static"
    summary = (
        f"{ep.method}, task {ep.task} ({kind}): {ep.outcome()}; {len(ep.calls)} planning calls, "
        f"{ep.duration:.2f} s recorded"
    )
    if config.gui:
        plays = play_gui(ep, opts)
        return ShowResult(None, None, 0, opts.width, opts.height, summary, plays=plays)

    out = Path(config.out) if config.out is not None else default_out(Path(config.evaluation), ep.method, ep.task)
    suffix = out.suffix.lower()
    if suffix == ".mp4" and find_ffmpeg() is None:
        raise EncoderError("writing .mp4 needs ffmpeg (on PATH, or pip install imageio-ffmpeg); use a .gif")
    tl = timeline_path(out) if config.timeline else None
    check_writable(out, config.force)  # refuse before the (seconds of) rendering
    if tl is not None:
        check_writable(tl, config.force)
    notes = []
    if suffix == ".png":
        at = default_still_time(ep) if config.at is None else min(config.at, ep.duration)
        if config.at is not None and config.at > ep.duration:
            notes.append(
                f"--at {config.at:g} s is after the episode's end; showing its last instant {ep.duration:.2f} s"
            )
        frames = render_frames(ep, opts, times=[at], progress=progress)
    else:
        if config.at is not None:
            notes.append("--at applies to a .png only; ignored")
        frames = render_frames(ep, opts, times=frame_times(ep, opts), progress=progress)
    with atomic_path(out, config.force) as tmp:
        write_frames(frames, tmp, suffix, opts.fps, opts.hold_s)
    if tl is not None:
        with atomic_path(tl, config.force) as tmp:
            timeline_figure(ep, tmp, fmt="png")
    if not any(len(c) for c in ep.calls.reason) and len(ep.calls):
        notes.append("this evaluation file stores no plan_reason / plan_route: calls are drawn without labels")
    return ShowResult(out, tl, len(frames), opts.width, opts.height, summary, notes=tuple(notes))
