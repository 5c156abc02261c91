"""`dvi scenarios`: benchmark tasks (static targets, thrown balls, sphere obstacles), each checked solvable."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from dvi.commands._common import console, parse_floats, progress_bar, stage
from dvi.data.artifact import check_writable
from dvi.data.schema import write_scenarios
from dvi.errors import InputError
from dvi.tasks.config import KINDS, ScenarioConfig

D = ScenarioConfig()  # the defaults, defined once


def _range(text: str, what: str) -> tuple[float, float]:
    a, b = parse_floats(text, 2, what)
    return float(a), float(b)


def _text(values) -> str:
    """A default tuple as the CLI writes it: '0.05,0.3'."""
    return ",".join(f"{v:g}" for v in values)


@stage
def main(
    count: int = typer.Option(..., "--count", "-n", help="Number of tasks (> 0)."),
    out: Path = typer.Option(Path("data/scenarios.h5"), "--out", "-o", help="Output dvi.scenarios/1 file."),
    kind: str = typer.Option(D.kind, "--kind", help=f"Task kind: {' | '.join(KINDS)} (mixed: half each)."),
    seed: int = typer.Option(D.seed, "--seed", help="Random seed; task i depends only on (seed, i)."),
    obstacles: str = typer.Option(_text(D.obstacles), "--obstacles", help="Obstacle count range per task, 'min,max'."),
    moving_fraction: float = typer.Option(
        D.moving_fraction, "--moving-fraction", help="Chance (0-1) that an obstacle moves."
    ),
    obstacle_speed: str = typer.Option(
        _text(D.obstacle_speed), "--obstacle-speed", help="Moving obstacle speed range, m/s."
    ),
    obstacle_radius: str = typer.Option(
        _text(D.obstacle_radius), "--obstacle-radius", help="Obstacle radius range, m."
    ),
    obstacle_offset: float = typer.Option(
        D.obstacle_offset,
        "--obstacle-offset",
        help="Largest distance (m) of an obstacle centre from the direct start-goal line.",
    ),
    ball_speed: str = typer.Option(_text(D.ball_speed), "--ball-speed", help="Throw speed range at release, m/s."),
    throw_distance: str = typer.Option(
        _text(D.throw_distance), "--throw-distance", help="Release distance range from the base, m."
    ),
    throw_azimuth: float = typer.Option(
        D.throw_azimuth_deg, "--throw-azimuth", help="Release direction within +- this angle of the +x axis, degrees."
    ),
    release_height: str = typer.Option(_text(D.release_height), "--release-height", help="Release height range, m."),
    flight_time: str = typer.Option(
        _text(D.flight_time), "--flight-time", help="Time range from release to the aimed catch point, s."
    ),
    reaction_time: float = typer.Option(
        D.reaction_time,
        "--reaction-time",
        help="Time (s) the solvability witness waits before moving (the camera sees first).",
    ),
    static_time_limit: float = typer.Option(
        D.static_time_limit, "--static-time-limit", help="Time limit of static tasks, s."
    ),
    catch_radius: float = typer.Option(D.catch_radius, "--catch-radius", help="Catch / reach tolerance, m."),
    clearance: float = typer.Option(D.clearance, "--clearance", help="Robot-obstacle margin of the witness motion, m."),
    camera_position: str = typer.Option(_text(D.camera_eye), "--camera-position", help="Camera centre 'x,y,z', m."),
    camera_look_at: str = typer.Option(
        _text(D.camera_look_at), "--camera-look-at", help="Point the camera faces 'x,y,z', m."
    ),
    camera_rate: float = typer.Option(D.camera_rate, "--camera-rate", help="Camera frame rate, Hz."),
    camera_latency: float = typer.Option(
        D.camera_latency, "--camera-latency", help="Delay from capture to availability, s."
    ),
    pixel_noise: float = typer.Option(D.pixel_noise, "--pixel-noise", help="Pixel noise std of the ball centre, px."),
    depth_noise: str = typer.Option(_text(D.depth_noise), "--depth-noise", help="Depth std a + b*Z^2: 'a,b' (m, 1/m)."),
    blocking: bool = typer.Option(
        D.blocking,
        "--blocking",
        help="Blocking tasks: the first obstacle crosses the straight joint-space motion to the goal when the arm "
        f"would pass there (a fraction {D.blocked_fraction[0]:g}-{D.blocked_fraction[1]:g} of the way, aimed at "
        "link 4..hand); tasks stay feasible and every throw catchable by that motion with no obstacles.",
    ),
    side_throws: float = typer.Option(
        D.side_fraction,
        "--side-throws",
        help=f"Chance (0-1) that a throw comes from the side (azimuth {D.side_azimuth_deg[0]:g}-{D.side_azimuth_deg[1]:g} degrees).",
    ),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing output."),
) -> None:
    """Generate benchmark tasks: throws through the Panda's reach or static targets, with 1-3 sphere obstacles near the direct path (some moving); every task is checked solvable by a timed collision-free witness motion."""
    # the stage's library: imported when the command runs, so `dvi --help` stays fast
    from dvi.tasks.scenarios import generate_with_witnesses

    lo, hi = _range(obstacles, "--obstacles")
    if lo != int(lo) or hi != int(hi):
        raise InputError(f"--obstacles must be two whole numbers 'min,max', got {obstacles!r}")
    config = ScenarioConfig(
        kind=kind,
        count=count,
        seed=seed,
        obstacles=(int(lo), int(hi)),
        moving_fraction=moving_fraction,
        obstacle_speed=_range(obstacle_speed, "--obstacle-speed"),
        obstacle_radius=_range(obstacle_radius, "--obstacle-radius"),
        obstacle_offset=obstacle_offset,
        ball_speed=_range(ball_speed, "--ball-speed"),
        throw_distance=_range(throw_distance, "--throw-distance"),
        throw_azimuth_deg=throw_azimuth,
        release_height=_range(release_height, "--release-height"),
        flight_time=_range(flight_time, "--flight-time"),
        reaction_time=reaction_time,
        static_time_limit=static_time_limit,
        catch_radius=catch_radius,
        clearance=clearance,
        camera_eye=tuple(parse_floats(camera_position, 3, "--camera-position").tolist()),
        camera_look_at=tuple(parse_floats(camera_look_at, 3, "--camera-look-at").tolist()),
        camera_rate=camera_rate,
        camera_latency=camera_latency,
        pixel_noise=pixel_noise,
        depth_noise=_range(depth_noise, "--depth-noise"),
        blocking=blocking,
        side_fraction=side_throws,
    )
    check_writable(out, force)
    with progress_bar() as bar:
        task = bar.add_task("scenarios", total=config.count, info="")
        sc, witnesses = generate_with_witnesses(config, progress=lambda k: bar.advance(task, k))
    write_scenarios(out, sc, config=config, force=force)

    flying = sc.kind == 1
    used = sc.occupied
    moving = used & (np.linalg.norm(sc.obstacle_v, axis=-1) > 0)
    slack = np.array([w.t_catch - w.arrival() for w in witnesses])
    line = (
        f"wrote {out}: {len(sc)} tasks ({int((~flying).sum())} static, {int(flying.sum())} flying), "
        f"{used.sum(1).mean():.2f} obstacles per task ({int(moving.sum())} of {int(used.sum())} moving)"
    )
    if flying.any():
        speed = np.linalg.norm(sc.ball_v0[flying], axis=1)
        line += (
            f"; throws {speed.min():.1f}-{speed.max():.1f} m/s, time limits "
            f"{sc.time_limit[flying].min():.2f}-{sc.time_limit[flying].max():.2f} s, "
            f"witness arrives {np.median(slack[flying]) * 1000:.0f} ms before the ball (median)"
        )
    console.print(line)
