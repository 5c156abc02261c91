"""Frames of a recorded episode, rendered with pybullet's TinyRenderer from its stored t, q and its task.

Nothing is re-simulated: the arm is placed at the stored q (interpolated to the frame times),
the ball and the obstacles at their true positions (`dvi.control.truth`). On top of the
rendered scene each frame draws, projected with the same camera: the ball's true path (solid
up to now, dotted after), each moving obstacle's path with an arrow for its velocity, the
catch point's trail with a dot at every planning call, the point the current plan aims at
(when the evaluation stored it), a ring at the catch, a caption (method, task, time, outcome,
the latest planning call with its reason and route) and a time bar with a tick per call.

`frame_camera` frames the arm and the interception region (the arm over the episode, the
obstacles and the ball where they come within reach, the target or catch point) so that they
fill most of the picture, from a three-quarter view across the throw.
"""

from __future__ import annotations

import functools
import itertools
import math
import os
import shutil
import subprocess
import sys
import time as _time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from dvi.control.truth import target_positions
from dvi.data.camera import look_at
from dvi.errors import DviError, InputError
from dvi.evaluation.episode import EpisodeView
from dvi.world._quiet import quiet_stdout
from dvi.world.kinematics import catch_point, link_frames
from dvi.world.limits import FINGER_OPENING

#: Link colours (RGBA): white links, dark grey hand and fingers, like the real arm.
LINK_RGBA = (0.93, 0.93, 0.95, 1.0)
HAND_RGBA = (0.25, 0.25, 0.28, 1.0)
BALL_RGBA = (0.95, 0.85, 0.10, 1.0)
OBSTACLE_RGBA = (0.85, 0.20, 0.20, 1.0)
MOVING_RGBA = (0.95, 0.45, 0.10, 1.0)
TARGET_RGBA = (0.10, 0.75, 0.25, 1.0)
GROUND_RGBA = (0.82, 0.84, 0.86, 1.0)
#: Overlay colours that every GIF palette keeps (ball, obstacles, trails, markers, caption).
PALETTE_SWATCH = (
    (200, 160, 0),
    (242, 217, 25),
    (190, 50, 0),
    (217, 51, 51),
    (242, 115, 25),
    (30, 90, 220),
    (150, 40, 200),
    (20, 130, 40),
    (20, 170, 40),
    (200, 30, 30),
    (210, 90, 0),
    (230, 40, 40),
    (255, 255, 255),
    (0, 0, 0),
    (60, 60, 60),
    (25, 191, 64),
)
#: Flips of the camera axes from OpenCV's (x right, y down, z forward) to OpenGL's (x right, y up, z back).
_CV_TO_GL = np.array([1.0, -1.0, -1.0])
#: Half the side of the square ground (m) and the spacing of its grid lines (m).
GROUND_HALF = 3.0
GRID_STEP = 0.25
#: Obstacles are framed only while this close to the base axis (m): inside the arm's reach.
FRAME_REACH = 1.3
#: The ball is framed only this close to the catch point at the catch / closest approach (m).
BALL_FRAME = 0.6


class NoDisplayError(DviError):
    """`--gui` without a display to open a window on."""

    exit_code = 2


class EncoderError(DviError):
    """An output format whose encoder is not installed (MP4 without ffmpeg)."""

    exit_code = 2


@dataclass(frozen=True)
class RenderOptions:
    """Frame size (px), animation rate, playback speed and what to draw."""

    width: int = 640
    height: int = 480
    fps: float = 25.0  # frames per second of the animation
    speed: float = 0.5  # playback speed: 1 = real time
    shadows: bool = False  # TinyRenderer shadows (about 3x slower); the ground gets drawn drop shadows anyway
    overlays: bool = True  # trails, markers, caption, time bar
    show_arm: bool = True
    hold_s: float = 1.0  # the last frame is held this long, s

    def __post_init__(self) -> None:
        if not (16 <= self.width <= 4096 and 16 <= self.height <= 4096):
            raise InputError(f"frame size must be 16-4096 px a side, got {self.width}x{self.height}")
        if not (0 < self.fps <= 120):
            raise InputError(f"--fps must be in (0, 120], got {self.fps}")
        if not (0 < self.speed <= 100):
            raise InputError(f"--speed must be in (0, 100] (1 = real time), got {self.speed}")


# --------------------------------------------------------------------------- camera


@dataclass(frozen=True)
class Camera:
    """A pinhole camera looking from `eye` at `target` (m, world frame), vertical field of view in degrees."""

    eye: np.ndarray
    target: np.ndarray
    fov_deg: float
    width: int
    height: int
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    near: float = 0.05
    far: float = 20.0

    @functools.cached_property
    def view(self) -> np.ndarray:
        """4x4 world -> camera (OpenGL: x right, y up, looking down -z), as `computeViewMatrix`: the inverse of
        `look_at`'s pose with its y and z axes flipped (OpenCV's y down, z forward -> OpenGL's y up, z back)."""
        rot = look_at(self.eye, self.target, self.up)[:3, :3].T * _CV_TO_GL[:, None]  # camera_R_world, rows x, -y, -z
        m = np.eye(4)
        m[:3, :3] = rot
        m[:3, 3] = -m[:3, :3] @ self.eye
        return m

    @functools.cached_property
    def projection(self) -> np.ndarray:
        """4x4 perspective projection, as `computeProjectionMatrixFOV`."""
        f = 1.0 / math.tan(math.radians(self.fov_deg) / 2)
        a = self.width / self.height
        n, fa = self.near, self.far
        return np.array(
            [[f / a, 0, 0, 0], [0, f, 0, 0], [0, 0, (fa + n) / (n - fa), 2 * fa * n / (n - fa)], [0, 0, -1, 0]]
        )

    def gl(self, m: np.ndarray) -> list[float]:
        """A 4x4 matrix as the column-major list of 16 floats pybullet takes."""
        return [float(x) for x in m.T.reshape(-1)]

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N, 2) (x right, y down) of world points (N, 3) and whether each is in front."""
        p = np.atleast_2d(np.asarray(points, float))
        h = np.hstack([p, np.ones((len(p), 1))])
        clip = h @ (self.projection @ self.view).T
        w = clip[:, 3]
        front = w > self.near
        ndc = clip[:, :2] / np.where(front, w, 1.0)[:, None]
        px = np.stack([(ndc[:, 0] + 1) / 2 * self.width, (1 - ndc[:, 1]) / 2 * self.height], axis=1)
        return px, front

    def pixels_per_metre(self, point: np.ndarray) -> float:
        """Approximate image scale (px / m) at a world point."""
        axis = (self.target - self.eye) / np.linalg.norm(self.target - self.eye)
        depth = float(np.dot(np.asarray(point, float) - self.eye, axis))
        return self.height / (2 * math.tan(math.radians(self.fov_deg) / 2) * max(depth, self.near))

    def yaw_pitch_distance(self) -> tuple[float, float, float]:
        """(yaw, pitch, distance) for pybullet's `resetDebugVisualizerCamera` (degrees, degrees, m)."""
        d = self.eye - self.target
        dist = float(np.linalg.norm(d))
        d = d / dist
        return math.degrees(math.atan2(d[0], -d[1])), -math.degrees(math.asin(np.clip(d[2], -1, 1))), dist


def arm_points(q: np.ndarray) -> np.ndarray:
    """(N, 10, 3) m: the base, the origins of links 0-7 and the catch point, per configuration (N, 7)."""
    fr = link_frames(q)[:, :, :3, 3]  # (N, 12, 3)
    base = np.zeros((len(fr), 1, 3))
    return np.concatenate([base, fr[:, :8], fr[:, 11:12]], axis=1)


def interest_points(ep: EpisodeView, n: int = 40) -> np.ndarray:
    """World points (K, 3) that the picture must contain: arm, reachable ball and obstacles, target."""
    sc, i = ep.scenarios, ep.task
    ts = np.linspace(0.0, ep.duration, n)
    arm = arm_points(ep.q_at(ts)).reshape(-1, 3)
    pts = [arm, np.array([[0.15, 0.15, 0.0], [-0.15, -0.15, 0.0], [0.15, -0.15, 0.0], [-0.15, 0.15, 0.0]])]
    tb = np.linspace(0.0, max(ep.duration, 1e-3), 4 * n)
    ball = target_positions(sc, i, tb)
    meet = catch_point(ep.q_at(np.array([default_still_time(ep)])))
    near = np.linalg.norm(ball - meet, axis=1) < BALL_FRAME
    pts += [meet, ball[near] if near.any() else ball[-1:]]
    obstacles = sc.obstacles(i)
    centres = obstacles.centres_at(ts)
    radii = obstacles.radii
    for m, rad in enumerate(radii):
        c = centres[:, m]
        keep = np.linalg.norm(c[:, :2], axis=1) < FRAME_REACH
        if keep.any():
            pts.append(c[keep] + rad * np.array([0, 0, 1.0]))
            pts.append(c[keep] - rad * np.array([0, 0, 1.0]))
    goals = ep.calls.goal[np.isfinite(ep.calls.goal).all(axis=1)]
    if len(goals):
        pts.append(goals)
    return np.vstack(pts)


def frame_camera(
    ep: EpisodeView,
    width: int = 640,
    height: int = 480,
    fov_deg: float = 40.0,
    elevation_deg: float = 22.0,
    fill: float = 0.92,
    top: float | None = None,
    bottom: float | None = None,
) -> Camera:
    """A camera that frames the arm and the interception region of `ep` (they fill ~`fill` of the frame
    between `top` and `bottom` px, by default the caption's and the time bar's height).

    The view is horizontal-ish (`elevation_deg` above), turned 55 degrees from the direction in
    which the arm reaches (towards the interception point), so a throw crosses the picture and
    the arm is seen three-quarter on.
    """
    top = 0.125 * height if top is None else top
    bottom = 0.05 * height if bottom is None else bottom
    pts = interest_points(ep)
    aim = catch_point(ep.q_at(np.array([ep.duration])))[0]
    if ep.flying:
        aim = 0.5 * (aim + target_positions(ep.scenarios, ep.task, np.array([ep.duration]))[0])
    reach = float(np.linalg.norm(aim[:2]))
    d = aim[:2] / reach if reach > 1e-6 else np.array([1.0, 0.0])
    ang = math.radians(-55.0)
    w = np.array([d[0] * math.cos(ang) - d[1] * math.sin(ang), d[0] * math.sin(ang) + d[1] * math.cos(ang)])
    el = math.radians(elevation_deg)
    back = np.array([w[0] * math.cos(el), w[1] * math.cos(el), math.sin(el)])  # from target towards eye
    right = np.cross(-back, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -back)
    # Centre on the box of the points as seen across the view, then back off until every point fits.
    cx = 0.5 * ((pts @ right).max() + (pts @ right).min())
    cy = 0.5 * ((pts @ up).max() + (pts @ up).min())
    cz = float((pts @ back).mean())
    centre = cx * right + cy * up + cz * back
    rel = pts - centre
    band = 1.0 - (top + bottom) / height  # the part of the height left to the scene
    ty = math.tan(math.radians(fov_deg) / 2) * fill * band
    tx = math.tan(math.radians(fov_deg) / 2) * fill * width / height
    dist = max(
        float(np.max(np.abs(rel @ right) / tx + rel @ back)), float(np.max(np.abs(rel @ up) / ty + rel @ back)), 0.5
    )
    # Shift the view so the scene sits in the middle of the band between the caption and the time bar.
    shift_px = 0.5 * (top - bottom)
    target = centre + up * shift_px * 2 * dist * math.tan(math.radians(fov_deg) / 2) / height
    return Camera(target + dist * back, target, fov_deg, width, height)


# --------------------------------------------------------------------------- scene


class EpisodeScene:
    """The arm, the ground, the ball (or target) and the obstacles of one episode in a pybullet client."""

    def __init__(self, ep: EpisodeView, gui: bool = False) -> None:
        with quiet_stdout():  # pybullet prints a banner when imported; slow to import, only to render
            import pybullet
            import pybullet_data
            from pybullet_utils.bullet_client import BulletClient

            self.client = BulletClient(connection_mode=pybullet.GUI if gui else pybullet.DIRECT)
        self.p = pybullet
        self.ep = ep
        c = self.client
        c.setAdditionalSearchPath(pybullet_data.getDataPath())
        if gui:
            c.configureDebugVisualizer(pybullet.COV_ENABLE_GUI, 0)
        ground = c.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=[GROUND_HALF, GROUND_HALF, 0.002], rgbaColor=GROUND_RGBA
        )
        self.ground = c.createMultiBody(baseMass=0, baseVisualShapeIndex=ground, basePosition=[0, 0, -0.002])
        self.robot = c.loadURDF("franka_panda/panda.urdf", useFixedBase=True)
        for link in range(-1, 11):
            c.changeVisualShape(self.robot, link, rgbaColor=HAND_RGBA if link >= 7 else LINK_RGBA)
        sc, i = ep.scenarios, ep.task
        self.ball = self._sphere(sc.ball_radius, BALL_RGBA) if ep.flying else None
        self.target = None
        if not ep.flying:
            self.target = self._sphere(0.015, TARGET_RGBA)
            c.resetBasePositionAndOrientation(self.target, [float(x) for x in sc.target[i]], [0, 0, 0, 1])
        obstacles = sc.obstacles(i)
        radii = obstacles.radii
        speeds = np.linalg.norm(obstacles.velocities, axis=1)
        self.obstacles = [self._sphere(r, MOVING_RGBA if s > 1e-9 else OBSTACLE_RGBA) for r, s in zip(radii, speeds)]

    def _sphere(self, radius: float, rgba) -> int:
        vis = self.client.createVisualShape(self.p.GEOM_SPHERE, radius=float(radius), rgbaColor=list(rgba))
        return self.client.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=[0, 0, -5])

    def pose(self, time: float, show_arm: bool = True) -> None:
        """Place everything where it was at `time` (s)."""
        c, ep = self.client, self.ep
        q = ep.q_at(np.array([time]))[0]
        c.resetJointStatesMultiDof(
            self.robot, list(range(7)) + [9, 10], [[float(x)] for x in q] + [[FINGER_OPENING], [FINGER_OPENING]]
        )
        c.resetBasePositionAndOrientation(self.robot, [0, 0, 0] if show_arm else [0, 0, -50], [0, 0, 0, 1])
        if self.ball is not None:
            b = target_positions(ep.scenarios, ep.task, np.array([time]))[0]
            c.resetBasePositionAndOrientation(self.ball, [float(x) for x in b], [0, 0, 0, 1])
        obstacles = ep.scenarios.obstacles(ep.task)
        centres = obstacles.centres_at(np.array([time]))
        for m, oid in enumerate(self.obstacles):
            c.resetBasePositionAndOrientation(oid, [float(x) for x in centres[0, m]], [0, 0, 0, 1])

    def render(self, camera: Camera, shadows: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(H, W, 3) uint8 picture of the scene as posed, and (H, W) bool: where it shows the ground."""
        w, h = camera.width, camera.height
        img = self.client.getCameraImage(
            w,
            h,
            camera.gl(camera.view),
            camera.gl(camera.projection),
            renderer=self.p.ER_TINY_RENDERER,
            shadow=int(shadows),
            lightDirection=[0.4, 0.3, 1.0],
        )
        rgb = np.asarray(img[2], dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()
        seg = np.asarray(img[4]).reshape(h, w)
        return rgb, (seg & ((1 << 24) - 1)) == self.ground

    def close(self) -> None:
        try:
            with quiet_stdout():  # the GUI's threads say goodbye on stdout
                self.client.disconnect()
        except Exception:
            pass


# --------------------------------------------------------------------------- overlays


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType
        return ImageFont.load_default()


@dataclass
class _Track:
    """Precomputed paths for the overlays (world points and their pixels)."""

    tb: np.ndarray
    ball_px: np.ndarray
    ball_ok: np.ndarray
    ee_t: np.ndarray
    ee_px: np.ndarray
    obs_px: list[np.ndarray]
    obs_v: list[np.ndarray]
    moving: list[bool]


def _track(ep: EpisodeView, cam: Camera) -> _Track:
    sc, i = ep.scenarios, ep.task
    tb = np.linspace(0.0, ep.time_limit if ep.flying else max(ep.duration, 1e-3), 240)
    ball = target_positions(sc, i, tb)
    ball_px, ball_ok = cam.project(ball)
    ee_t = np.linspace(0.0, ep.duration, max(2, min(len(ep.t), 400)))
    ee_px, _ = cam.project(catch_point(ep.q_at(ee_t)))
    to = np.array([0.0, max(ep.duration, 1e-3)])
    obstacles = sc.obstacles(i)
    centres = obstacles.centres_at(to)
    vel = obstacles.velocities
    obs_px = [cam.project(centres[:, m])[0] for m in range(centres.shape[1])]
    return _Track(
        tb,
        ball_px,
        ball_ok,
        ee_t,
        ee_px,
        obs_px,
        [vel[m] for m in range(len(vel))],
        [bool(np.linalg.norm(v) > 1e-9) for v in vel],
    )


def _grid_layer(cam: Camera):
    """An RGBA layer with the ground's grid lines (every GRID_STEP m; the axes through the base darker)."""
    layer = Image.new("RGBA", (cam.width, cam.height), (0, 0, 0, 0))
    draw = ImageDraw.Draw(layer)
    ticks = np.arange(-GROUND_HALF, GROUND_HALF + 1e-9, GRID_STEP)
    ends = np.linspace(-GROUND_HALF, GROUND_HALF, 25)
    for v in ticks:
        for line in (
            np.stack([ends, np.full_like(ends, v), np.zeros_like(ends)], 1),
            np.stack([np.full_like(ends, v), ends, np.zeros_like(ends)], 1),
        ):
            px, front = cam.project(line)
            px = px[front]
            if len(px) > 1:
                draw.line([tuple(p) for p in px], fill=(120, 125, 135, 150 if abs(v) < 1e-9 else 70), width=1)
    return layer


def _ground_marks(img: np.ndarray, ground: np.ndarray, ep: EpisodeView, cam: Camera, time: float, grid) -> np.ndarray:
    """The grid layer and drop shadows of the ball and obstacles, drawn only where the ground is visible
    (so the arm and the spheres stay in front of them)."""
    layer = grid.copy()
    draw = ImageDraw.Draw(layer)
    obstacles = ep.scenarios.obstacles(ep.task)
    centres = obstacles.centres_at(np.array([time]))
    radii = obstacles.radii
    blobs = [(centres[0, m], float(radii[m])) for m in range(len(radii))]
    if ep.flying:
        blobs.append((target_positions(ep.scenarios, ep.task, np.array([time]))[0], float(ep.scenarios.ball_radius)))
    ang = np.linspace(0, 2 * np.pi, 28, endpoint=False)
    for c, r in blobs:
        if c[2] <= 0 or c[2] > 3.0:
            continue
        ring = np.stack([c[0] + r * np.cos(ang), c[1] + r * np.sin(ang), np.zeros_like(ang)], 1)
        px, front = cam.project(ring)
        if front.all():
            draw.polygon([tuple(p) for p in px], fill=(40, 40, 50, int(110 * max(0.3, 1 - c[2] / 2.0))))
    mask = Image.fromarray((ground * 255).astype(np.uint8))
    base = Image.fromarray(img).convert("RGBA")
    marks = Image.alpha_composite(base, layer)
    return np.asarray(Image.composite(marks, base, mask).convert("RGB"))


def _dotted(draw, pts: np.ndarray, fill, width: int = 1, every: int = 2) -> None:
    for k in range(0, len(pts) - 1, every):
        draw.line([tuple(pts[k]), tuple(pts[k + 1])], fill=fill, width=width)


def _overlay(img: np.ndarray, ep: EpisodeView, cam: Camera, tr: _Track, time: float) -> np.ndarray:
    W, H = cam.width, cam.height
    s = H / 480.0
    lw = max(1, round(2 * s))
    im = Image.fromarray(img)
    draw = ImageDraw.Draw(im, "RGBA")
    # The ball's true path: solid up to now, dotted after (static: the target, a ring of the catch radius).
    if ep.flying:
        now = tr.tb <= time
        past = tr.ball_px[now & tr.ball_ok]
        fut = tr.ball_px[~now & tr.ball_ok]
        if len(fut) > 1:
            _dotted(draw, fut, (150, 130, 0, 200), max(1, lw - 1), 2)
        if len(past) > 1:
            draw.line([tuple(p) for p in past], fill=(200, 160, 0, 255), width=lw)
    else:
        tgt = ep.scenarios.target[ep.task]
        (px,), _ = cam.project(tgt[None])
        rr = max(3.0, ep.scenarios.catch_radius * cam.pixels_per_metre(tgt))
        draw.ellipse([px[0] - rr, px[1] - rr, px[0] + rr, px[1] + rr], outline=(20, 150, 40, 255), width=lw)
    # Obstacles' motion: a ring where each moving one started, its path over the episode, and an arrow
    # from its surface along its velocity (0.5 s of motion, at least 16 px).
    if tr.obs_px:
        obstacles = ep.scenarios.obstacles(ep.task)
        centres = obstacles.centres_at(np.array([0.0, time]))
        radii = obstacles.radii
        for m, pxs in enumerate(tr.obs_px):
            if not tr.moving[m]:
                continue
            c0, c = centres[0, m], centres[1, m]
            rr = radii[m] * cam.pixels_per_metre(c0)
            (p0,), _ = cam.project(c0[None])
            draw.ellipse([p0[0] - rr, p0[1] - rr, p0[0] + rr, p0[1] + rr], outline=(200, 80, 20, 150), width=1)
            _dotted(draw, np.linspace(pxs[0], pxs[1], 30), (200, 80, 20, 180), max(1, lw - 1), 2)
            v = tr.obs_v[m]
            (a, b), _ = cam.project(np.array([c, c + 0.5 * v]))
            d = b - a
            n = float(np.linalg.norm(d))
            if n < 1e-6:
                continue
            d = d / n
            start = a + d * radii[m] * cam.pixels_per_metre(c)
            tip = start + d * max(n, 16 * s)
            draw.line([tuple(start), tuple(tip)], fill=(190, 50, 0, 255), width=lw + 1)
            e = np.array([-d[1], d[0]])
            head = 6 * s
            draw.polygon(
                [tuple(tip + head * d), tuple(tip - head * d + head * e), tuple(tip - head * d - head * e)],
                fill=(190, 50, 0, 255),
            )
    # Catch-point trail with a dot at each planning call so far.
    sel = tr.ee_t <= time + 1e-9
    if sel.sum() > 1:
        draw.line([tuple(p) for p in tr.ee_px[sel]], fill=(30, 90, 220, 255), width=lw)
    calls = ep.calls
    done = np.flatnonzero(np.isfinite(calls.t) & (calls.t <= time + 1e-9))
    if len(done):
        cp = catch_point(ep.q_at(calls.t[done]))
        pts, _front = cam.project(cp)
        r = 3.5 * s
        for k, p in zip(done, pts):
            color = (255, 255, 255, 255) if calls.success[k] else (230, 40, 40, 255)
            draw.ellipse([p[0] - r, p[1] - r, p[0] + r, p[1] + r], fill=color, outline=(0, 0, 0, 255))
        g = calls.goal[done[-1]]
        if np.isfinite(g).all():  # the point the latest plan aims at
            (gp,), _ = cam.project(g[None])
            r = 6 * s
            draw.line([gp[0] - r, gp[1] - r, gp[0] + r, gp[1] + r], fill=(150, 40, 200, 255), width=lw)
            draw.line([gp[0] - r, gp[1] + r, gp[0] + r, gp[1] - r], fill=(150, 40, 200, 255), width=lw)
    ee = catch_point(ep.q_at(np.array([time])))[0]
    (ep_px,), _ = cam.project(ee[None])
    r = 3 * s
    draw.ellipse([ep_px[0] - r, ep_px[1] - r, ep_px[0] + r, ep_px[1] + r], fill=(30, 90, 220, 255))
    if ep.success and np.isfinite(ep.catch_time) and time >= ep.catch_time - 1e-9:
        r = 14 * s
        draw.ellipse([ep_px[0] - r, ep_px[1] - r, ep_px[0] + r, ep_px[1] + r], outline=(20, 170, 40, 255), width=lw + 1)
    # Caption.
    font, small = _font(max(9, round(15 * s))), _font(max(8, round(13 * s)))
    kind = "flying ball" if ep.flying else "static target"
    line1 = f"{ep.method} | task {ep.task} ({kind}) | t = {time:.2f} s"
    line2 = ep.outcome()
    color2 = (20, 130, 40, 255) if ep.success else (200, 30, 30, 255)
    line3, color3 = "", (60, 60, 60, 255)
    if len(done):
        k = done[-1]
        fresh = time - calls.t[k] <= 0.12
        line3 = f"{'REPLAN' if fresh else 'plan'} #{k + 1} at {calls.t[k]:.2f} s: {calls.label(k)}"
        color3 = (210, 90, 0, 255) if fresh else (60, 60, 60, 255)
    pad = round(6 * s)
    lines = [(line1, font, (20, 20, 20, 255)), (line2, small, color2)] + ([(line3, small, color3)] if line3 else [])
    heights = [draw.textbbox((0, 0), t, font=f)[3] + round(3 * s) for t, f, _ in lines]
    width = max(draw.textbbox((0, 0), t, font=f)[2] for t, f, _ in lines)
    draw.rectangle([0, 0, min(W, width + 2 * pad), sum(heights) + 2 * pad], fill=(255, 255, 255, 200))
    y = pad
    for (text, f, col), hgt in zip(lines, heights):
        draw.text((pad, y), text, font=f, fill=col)
        y += hgt
    # Time bar: the episode (to the time limit), a tick per planning call, the play head.
    t_end = max(ep.time_limit, ep.duration, 1e-3)
    x0, x1, yb = pad, W - pad, H - round(10 * s)
    bh = max(2, round(3 * s))
    draw.rectangle([x0, yb - bh, x1, yb + bh], fill=(255, 255, 255, 180), outline=(90, 90, 90, 255))
    xd = x0 + (x1 - x0) * ep.duration / t_end
    draw.rectangle([x0, yb - bh, xd, yb + bh], fill=(170, 190, 230, 220))
    for k in range(len(calls)):
        if np.isfinite(calls.t[k]):
            xk = x0 + (x1 - x0) * calls.t[k] / t_end
            col = (210, 90, 0, 255) if calls.success[k] else (220, 30, 30, 255)
            draw.line([xk, yb - 3 * bh, xk, yb + bh], fill=col, width=max(1, lw - 1))
    xh = x0 + (x1 - x0) * min(time, t_end) / t_end
    draw.polygon([(xh, yb - bh), (xh - 5 * s, yb - bh - 8 * s), (xh + 5 * s, yb - bh - 8 * s)], fill=(20, 20, 20, 255))
    return np.asarray(im)


# --------------------------------------------------------------------------- frames and files


def frame_times(ep: EpisodeView, opts: RenderOptions) -> np.ndarray:
    """Simulated times (s) of the animation's frames: every speed/fps s from 0, and the episode's end."""
    step = opts.speed / opts.fps
    times = np.arange(0.0, ep.duration, step)
    if not len(times) or ep.duration - times[-1] > 0.25 * step:
        times = np.append(times, ep.duration)
    else:
        times[-1] = ep.duration
    return times


def default_still_time(ep: EpisodeView) -> float:
    """The instant of the one-frame picture: the catch, else the closest approach to the ball / target."""
    if ep.success and np.isfinite(ep.catch_time):
        return float(ep.catch_time)
    d = np.linalg.norm(catch_point(ep.q) - target_positions(ep.scenarios, ep.task, ep.t), axis=1)
    return float(ep.t[int(np.argmin(d))])


def render_frames(
    ep: EpisodeView,
    opts: RenderOptions = RenderOptions(),
    times: np.ndarray | None = None,
    camera: Camera | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[np.ndarray]:
    """(H, W, 3) uint8 frames of `ep` at `times` (default `frame_times`); `progress(done, total)` per frame."""
    times = frame_times(ep, opts) if times is None else np.asarray(times, float).reshape(-1)
    cam = camera or frame_camera(ep, opts.width, opts.height)
    tr = _track(ep, cam) if opts.overlays else None
    grid = _grid_layer(cam)
    scene = EpisodeScene(ep)
    frames = []
    try:
        for n, time in enumerate(times):
            scene.pose(float(time), opts.show_arm)
            img, ground = scene.render(cam, opts.shadows)
            img = _ground_marks(img, ground, ep, cam, float(time), grid)
            frames.append(_overlay(img, ep, cam, tr, float(time)) if tr is not None else img)
            if progress:
                progress(n + 1, len(times))
    finally:
        scene.close()
    return frames


def find_ffmpeg() -> str | None:
    """An ffmpeg executable: on PATH, else the one of the optional `imageio-ffmpeg` package."""
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg  # optional: the bundled ffmpeg, when none is on PATH

        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:
        return None


def write_frames(frames: list[np.ndarray], path: Path, suffix: str, fps: float, hold_s: float = 1.0) -> None:
    """Write frames to `path` as `suffix` ('.gif', '.mp4' or '.png' = the first frame); `path` may be a
    temporary name (the format comes from `suffix`)."""
    if not frames:
        raise InputError("no frames to write")
    if suffix == ".png":  # 255 colours are plenty for a flat-shaded frame, and a third of the bytes
        Image.fromarray(frames[0]).quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
            path, format="PNG", optimize=True
        )
    elif suffix == ".gif":
        ms = max(20, int(round(1000 / fps)))
        durations = [ms] * len(frames)
        durations[-1] = max(ms, int(1000 * hold_s))
        # One palette for every frame (from a few frames and the overlay colours), no dithering: unchanged
        # pixels stay identical from frame to frame, so the GIF stores little more than what moved.
        picks = [frames[k] for k in np.unique(np.linspace(0, len(frames) - 1, 6).round().astype(int))]
        swatch = np.zeros((8, frames[0].shape[1], 3), np.uint8)
        for n, col in enumerate(PALETTE_SWATCH):
            swatch[:, n * 8 : n * 8 + 8] = col
        pal = Image.fromarray(np.vstack(picks + [swatch])).quantize(colors=255, method=Image.Quantize.MEDIANCUT)
        images = [Image.fromarray(f).quantize(palette=pal, dither=Image.Dither.NONE) for f in frames]
        images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0)
    elif suffix == ".mp4":
        exe = find_ffmpeg()
        if exe is None:
            raise EncoderError("writing .mp4 needs ffmpeg (on PATH, or pip install imageio-ffmpeg); use a .gif")
        h, w = frames[0].shape[:2]
        hold = max(0, int(round(hold_s * fps)))
        cmd = [
            exe,
            "-loglevel",
            "error",
            "-y",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            f"{w}x{h}",
            "-r",
            f"{fps:g}",
            "-i",
            "-",
            "-vf",
            "pad=ceil(iw/2)*2:ceil(ih/2)*2",
            "-c:v",
            "libx264",
            "-pix_fmt",
            "yuv420p",
            "-movflags",
            "+faststart",
            "-f",
            "mp4",
            str(path),
        ]
        proc = subprocess.run(
            cmd, input=b"".join(f.tobytes() for f in frames + [frames[-1]] * hold), capture_output=True
        )
        if proc.returncode != 0:
            msg = proc.stderr.decode(errors="replace").strip().splitlines()
            raise EncoderError(f"ffmpeg failed: {msg[-1] if msg else f'exit {proc.returncode}'}")
    else:
        raise InputError(f"unknown output format {suffix!r}; use .gif, .mp4 or .png")


# --------------------------------------------------------------------------- GUI


def display_problem() -> str:
    """'' when a window can be opened here, else why not (one line)."""
    if sys.platform.startswith(("linux", "freebsd", "openbsd")):
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            return "--gui needs a display and there is none here (DISPLAY is not set); render a file with --out instead"
    return ""


def play_gui(ep: EpisodeView, opts: RenderOptions = RenderOptions(), loops: int | None = None) -> int:
    """Play `ep` in pybullet's GUI at `opts.speed` x real time, again and again until the window is closed
    (or `loops` times); returns the number of plays. `NoDisplayError` without a display."""
    why = display_problem()
    if why:
        raise NoDisplayError(why)
    try:
        scene = EpisodeScene(ep, gui=True)
    except Exception as exc:
        raise NoDisplayError(f"--gui could not open a pybullet window: {exc}") from None
    c, p = scene.client, scene.p
    plays = 0
    try:
        cam = frame_camera(ep, opts.width, opts.height)
        yaw, pitch, dist = cam.yaw_pitch_distance()
        c.resetDebugVisualizerCamera(dist, yaw, pitch, [float(x) for x in cam.target])
        sc, i = ep.scenarios, ep.task
        if ep.flying:
            tb = np.linspace(0, ep.time_limit, 120)
            ball = target_positions(sc, i, tb)
            for a, b in itertools.pairwise(ball):
                c.addUserDebugLine(a.tolist(), b.tolist(), [0.8, 0.65, 0.0], 1.5)
        obstacles = sc.obstacles(i)
        centres = obstacles.centres_at(np.array([0.0, max(ep.duration, 1e-3)]))
        for m in range(centres.shape[1]):
            c.addUserDebugLine(centres[0, m].tolist(), centres[1, m].tolist(), [0.9, 0.4, 0.1], 1.5)
        ee = catch_point(ep.q_at(np.linspace(0, ep.duration, 120)))
        for a, b in itertools.pairwise(ee):
            c.addUserDebugLine(a.tolist(), b.tolist(), [0.1, 0.35, 0.9], 2.0)
        text = -1
        while loops is None or plays < loops:
            w0 = _time.perf_counter()
            while True:
                now = min((_time.perf_counter() - w0) * opts.speed, ep.duration)
                scene.pose(now)
                done = np.flatnonzero(np.isfinite(ep.calls.t) & (ep.calls.t <= now))
                caption = f"{ep.method} task {ep.task}  t = {now:.2f} s  {ep.outcome()}"
                if len(done):
                    caption += f"  | plan #{done[-1] + 1}: {ep.calls.label(done[-1])}"
                text = c.addUserDebugText(caption, [0, 0, 1.25], [0, 0, 0], 1.2, replaceItemUniqueId=text)
                if now >= ep.duration:
                    break
                _time.sleep(1 / 60)
            plays += 1
            _time.sleep(opts.hold_s)
    except p.error:  # the window was closed
        pass
    finally:
        scene.close()
    return plays
