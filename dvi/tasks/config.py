"""`ScenarioConfig`: every option of `dvi scenarios`, validated (units: m, s, m/s, rad, degrees where named).

Kept apart from the generator so that the CLI reads its defaults from here without loading it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dvi.data.camera import (
    DEFAULT_DEPTH_NOISE,
    DEFAULT_EYE,
    DEFAULT_INTRINSICS,
    DEFAULT_LATENCY,
    DEFAULT_LOOK_AT,
    DEFAULT_PIXEL_NOISE,
    DEFAULT_RATE,
    DEFAULT_RESOLUTION,
    look_at,
)
from dvi.data.validate import MAX_COUNT, check_count, check_seed
from dvi.errors import InputError
from dvi.tracking.camera import Camera

KINDS = ("static", "flying", "mixed")
#: Box (m) from which catch points and static targets are drawn (then kept if `in_reach`).
TARGET_LO = np.array([0.30, -0.45, 0.25])
TARGET_HI = np.array([0.75, 0.45, 0.95])


def _pair(value, what: str, lo: float = 0.0, strict: bool = False) -> tuple[float, float]:
    a, b = (float(x) for x in value)
    if not (np.isfinite(a) and np.isfinite(b)) or a > b or a < lo or (strict and a <= lo):
        raise InputError(
            f"{what} must be a range 'min,max' with {lo} {'<' if strict else '<='} min <= max, got {a},{b}"
        )
    return a, b


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything `generate` needs; units: m, s, m/s, rad, degrees where named `_deg`."""

    kind: str = "mixed"
    count: int = 100
    seed: int = 0
    obstacles: tuple[int, int] = (1, 3)  # obstacle count range per task
    moving_fraction: float = 0.5  # chance that an obstacle moves
    obstacle_speed: tuple[float, float] = (0.05, 0.3)  # m/s
    obstacle_radius: tuple[float, float] = (0.04, 0.10)  # m
    obstacle_offset: float = 0.15  # m, largest distance of an obstacle from the direct line
    ball_speed: tuple[float, float] = (3.0, 6.0)  # m/s at release
    throw_distance: tuple[float, float] = (2.0, 4.0)  # m, horizontal, release point to robot base
    throw_azimuth_deg: float = 25.0  # release within +-this angle of the +x axis (seen from the base)
    release_height: tuple[float, float] = (1.0, 1.8)  # m
    flight_time: tuple[float, float] = (0.6, 1.0)  # s from release to the aimed catch point
    reaction_time: float = 0.15  # s the witness waits before it moves (camera must see the ball)
    static_time_limit: float = 5.0  # s
    start_noise: float = 0.1  # rad, std of start_q about Q_READY
    clearance: float = 0.02  # m kept between robot spheres / ball and obstacles
    catch_radius: float = 0.05  # m
    ball_radius: float = 0.033  # m
    ball_drag: float = 0.02  # 1/m
    gravity: float = 9.81  # m/s^2
    camera_eye: tuple[float, float, float] = DEFAULT_EYE  # m
    camera_look_at: tuple[float, float, float] = DEFAULT_LOOK_AT  # m
    camera_intrinsics: tuple[float, float, float, float] = DEFAULT_INTRINSICS  # px
    camera_resolution: tuple[int, int] = DEFAULT_RESOLUTION  # px
    camera_rate: float = DEFAULT_RATE  # Hz
    camera_latency: float = DEFAULT_LATENCY  # s
    pixel_noise: float = DEFAULT_PIXEL_NOISE  # px std
    depth_noise: tuple[float, float] = DEFAULT_DEPTH_NOISE  # depth std = a + b Z^2 (m, 1/m)
    max_tries: int = 200  # attempts per task before giving up
    blocking: bool = False  # the first obstacle crosses the straight motion when the arm would pass there
    side_fraction: float = 0.0  # chance that a throw comes from the side (azimuth side_azimuth_deg)
    side_azimuth_deg: tuple[float, float] = (60.0, 100.0)  # |azimuth| range of side throws, degrees
    blocked_fraction: tuple[float, float] = (0.3, 0.7)  # where along the straight motion the obstacle crosses

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InputError(f"unknown scenario kind {self.kind!r}; valid: {', '.join(KINDS)}")
        if self.count <= 0:
            raise InputError(f"--count must be a positive whole number, got {self.count}")
        why = "each task is checked solvable, about 0.15 s a task on 2 cores"
        check_count(self.count, "--count", MAX_COUNT, why)
        check_seed(self.seed)
        lo, hi = (int(x) for x in self.obstacles)
        if not 0 <= lo <= hi <= 8:
            raise InputError(f"obstacle count range must satisfy 0 <= min <= max <= 8, got {lo},{hi}")
        if not 0.0 <= self.moving_fraction <= 1.0:
            raise InputError(f"--moving-fraction must be in [0, 1], got {self.moving_fraction}")
        _pair(self.obstacle_speed, "--obstacle-speed (m/s)")
        _pair(self.obstacle_radius, "--obstacle-radius (m)", strict=True)
        _pair(self.ball_speed, "--ball-speed (m/s)", strict=True)
        _pair(self.throw_distance, "--throw-distance (m)", lo=1.0)
        _pair(self.release_height, "--release-height (m)", strict=True)
        _pair(self.flight_time, "--flight-time (s)", strict=True)
        # upper bounds: beyond them no throw passes through the Panda's reach and generation only spins
        for what, (_, hi), top in (
            ("--ball-speed (m/s)", self.ball_speed, 30.0),
            ("--throw-distance (m)", self.throw_distance, 10.0),
            ("--release-height (m)", self.release_height, 5.0),
            ("--flight-time (s)", self.flight_time, 3.0),
        ):
            if hi > top:
                raise InputError(f"{what} must be at most {top:g} (a throw that can reach the arm), got max {hi:g}")
        if self.kind != "static":
            lo, hi = _throw_speed_bounds(self)
            if lo > self.ball_speed[1] or hi * 1.25 < self.ball_speed[0]:
                raise InputError(
                    f"no throw can reach the arm: from {self.throw_distance[0]:g}-{self.throw_distance[1]:g} m away "
                    f"with a {self.flight_time[0]:g}-{self.flight_time[1]:g} s flight a throw needs {lo:.1f}-{hi:.1f} "
                    f"m/s (drag aside), outside --ball-speed {self.ball_speed[0]:g},{self.ball_speed[1]:g}"
                )
        scalars = {
            "--throw-azimuth (deg)": (self.throw_azimuth_deg, 0.0, 90.0),
            "--reaction-time (s)": (self.reaction_time, 0.0, 1.0),
            "--static-time-limit (s)": (self.static_time_limit, 0.5, 60.0),
            "--start-noise (rad)": (self.start_noise, 0.0, 0.5),
            "--clearance (m)": (self.clearance, 0.0, 0.2),
            "--catch-radius (m)": (self.catch_radius, 1e-3, 0.5),
            "--camera-rate (Hz)": (self.camera_rate, 1.0, 1000.0),
            "--camera-latency (s)": (self.camera_latency, 0.0, 1.0),
            "--pixel-noise (px)": (self.pixel_noise, 0.0, 50.0),
            "--obstacle-offset (m)": (self.obstacle_offset, 0.0, 1.0),
        }
        for name, (value, lo_, hi_) in scalars.items():
            if not (np.isfinite(value) and lo_ <= value <= hi_):
                raise InputError(f"{name} must be in [{lo_}, {hi_}], got {value}")
        if self.max_tries <= 0:
            raise InputError(f"max_tries must be > 0, got {self.max_tries}")
        if not 0.0 <= self.side_fraction <= 1.0:
            raise InputError(f"--side-throws must be in [0, 1], got {self.side_fraction}")
        _pair(self.side_azimuth_deg, "side throw azimuth (deg)")
        lo_f, hi_f = _pair(self.blocked_fraction, "blocked fraction")
        if hi_f > 1.0:
            raise InputError(f"blocked fraction must lie in [0, 1], got {lo_f},{hi_f}")
        if self.blocking and self.obstacles[1] < 1:
            raise InputError("--blocking needs at least one obstacle per task (--obstacles min,max with max >= 1)")
        values = [*self.camera_eye, *self.camera_look_at, *self.camera_intrinsics, *self.depth_noise]
        if not np.all(np.isfinite(values)) or min(self.depth_noise) < 0:
            raise InputError("camera position, look-at point, intrinsics and depth noise must be finite (noise >= 0)")
        look_at(self.camera_eye, self.camera_look_at)  # raises on a degenerate pose

    def camera(self) -> Camera:
        """The camera these tasks are seen by (the one their scenarios file records)."""
        return Camera(
            look_at(self.camera_eye, self.camera_look_at),
            self.camera_intrinsics,
            self.camera_resolution,
            self.camera_rate,
            self.camera_latency,
            self.pixel_noise,
            self.depth_noise,
        )


def _throw_speed_bounds(cfg: ScenarioConfig) -> tuple[float, float]:
    """Least and greatest drag-free release speed (m/s) of any throw the ranges of `cfg` allow, on a grid of
    flight times: a quick check that generation is not asked for throws that cannot exist."""
    reach = float(np.hypot(TARGET_HI[0], max(abs(TARGET_LO[1]), TARGET_HI[1])))  # farthest aim point, horizontally
    near = max(cfg.throw_distance[0] - reach, 0.0)
    far = cfg.throw_distance[1] + reach
    dz_lo, dz_hi = TARGET_LO[2] - cfg.release_height[1], TARGET_HI[2] - cfg.release_height[0]
    t = np.linspace(cfg.flight_time[0], cfg.flight_time[1], 64)
    vz_lo, vz_hi = dz_lo / t + 0.5 * cfg.gravity * t, dz_hi / t + 0.5 * cfg.gravity * t
    vz_min = np.where((vz_lo <= 0) & (vz_hi >= 0), 0.0, np.minimum(np.abs(vz_lo), np.abs(vz_hi)))
    vz_max = np.maximum(np.abs(vz_lo), np.abs(vz_hi))
    return float(np.hypot(near / t, vz_min).min()), float(np.hypot(far / t, vz_max).max())
