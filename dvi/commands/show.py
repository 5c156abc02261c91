"""`dvi show`: look at one recorded episode (an animation or one frame, and its timeline), or play it in a GUI."""

from __future__ import annotations

from pathlib import Path

import typer

from dvi.commands._common import console, err_console, progress_bar, stage
from dvi.errors import InputError


def _size(text: str) -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    try:
        if not sep:
            raise ValueError
        return int(w), int(h)
    except ValueError:
        raise InputError(f"--size must be WIDTHxHEIGHT in pixels, e.g. 640x480, got {text!r}") from None


@stage
def main(
    evaluation: Path = typer.Option(..., "--evaluation", "-e", help="Input dvi.evaluation/1 file."),
    method: str = typer.Option(
        ..., "--method", "-m", help="Method name in that file (dvae, rrtconnect, dvae+ols, ...)."
    ),
    task: int = typer.Option(..., "--task", "-t", help="Task index in the scenarios file (as in episodes/<i>)."),
    out: Path = typer.Option(
        None,
        "--out",
        "-o",
        help="Output .gif, .mp4 (needs ffmpeg) or .png (one frame); default <evaluation>-<method>-task<i>.gif "
        "beside the evaluation file. The timeline goes beside it as <name>-timeline.png.",
    ),
    gui: bool = typer.Option(
        False, "--gui", help="Play the episode in pybullet's GUI instead of writing files (needs a display)."
    ),
    scenarios: Path = typer.Option(
        None,
        "--scenarios",
        "-s",
        help="The scenarios file, when it is not at the path the evaluation names (same SHA-256).",
    ),
    size: str = typer.Option("640x480", "--size", help="Frame size WIDTHxHEIGHT, pixels."),
    fps: float = typer.Option(25.0, "--fps", help="Frames per second of the animation."),
    speed: float = typer.Option(
        0.5, "--speed", help="Playback speed: 1 = real time, 0.5 = half speed (the throws last < 1 s)."
    ),
    at: float = typer.Option(
        None, "--at", help="Time of the frame of a .png, s (default: the catch, else the closest approach)."
    ),
    no_timeline: bool = typer.Option(False, "--no-timeline", help="Do not write the timeline figure."),
    force: bool = typer.Option(False, "--force", help="Overwrite existing outputs."),
) -> None:
    """Render one episode of an evaluation from its stored t, q and its scenario (no re-simulation): the arm, the ball's path, the obstacles and their motion, the catch point, every planning call; plus a timeline figure (distance to the ball, clearance, joint speeds, planning calls)."""
    # the stage's library: imported when the command runs, so `dvi --help` stays fast
    from dvi.evaluation.render import RenderOptions
    from dvi.evaluation.show import ShowConfig, show

    w, h = _size(size)
    config = ShowConfig(
        evaluation=evaluation,
        method=method,
        task=task,
        out=out,
        scenarios=scenarios,
        gui=gui,
        render=RenderOptions(width=w, height=h, fps=fps, speed=speed),
        at=at,
        timeline=not no_timeline,
        force=force,
    )
    with progress_bar(transient=True) as bar:
        ids = {}

        def progress(done: int, total: int) -> None:
            if "frames" not in ids:
                ids["frames"] = bar.add_task("rendering", total=total, info="")
            bar.update(ids["frames"], completed=done)

        result = show(config, progress)
    console.print(result.summary)
    for note in result.notes:
        err_console.print(f"[yellow]note:[/yellow] {note}", soft_wrap=True)
    if result.animation is not None:
        console.print(
            f"wrote {result.animation} ({result.frames} frame{'s' * (result.frames != 1)}, "
            f"{result.width}x{result.height})"
        )
    if result.timeline is not None:
        console.print(f"wrote {result.timeline}")
    if gui:
        console.print(f"played {result.plays} time{'s' * (result.plays != 1)}")
