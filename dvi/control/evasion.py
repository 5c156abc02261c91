"""Evasion: getting out of an approaching obstacle's way when no plan to the goal is clear.

The arm never waits in an obstacle's way. When an obstacle is predicted to reach the arm within
`horizon_s` and no plan to the goal is clear, the loop moves to a nearby configuration that stays clear
of every obstacle over that horizon (constant-velocity prediction, `margin` on the conservative sphere
model), then plans again from there; when no escape keeps the margin, the one that keeps farthest from the
obstacles, if that beats standing still. Candidates are random joint-space steps around the arm and steps
along the gradient that pushes its nearest spheres away from the obstacles; each is reached by the
time-optimal jerk-limited ruckig motion from the arm's moving state, within the datasheet limits, and
held to the end of the horizon. The quickest clear one that is free of self-collision wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dvi.control.simulation import PlanCall
from dvi.planners.base import Route
from dvi.planners.timed import SpaceTimeOptions, departures_clear, start_caps
from dvi.world.clearance import sphere_bound
from dvi.world.fast import sphere_world
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_MAX, Q_MIN
from dvi.world.obstacles import Obstacles
from dvi.world.paths import densify, held
from dvi.world.spheres import panda_spheres


@dataclass(frozen=True)
class EvasionOptions:
    """horizon_s: how far ahead a contact is looked for, and how long an escape must stay clear after it
    ends (s); candidates: escape targets tried; step: range (rad, joint-space norm) of the random steps;
    margin: clearance (m, sphere model) an escape keeps; sample_s: time step at which an escape is checked."""

    horizon_s: float = 0.5
    candidates: int = 48
    step: tuple[float, float] = (0.15, 0.7)
    margin: float = 0.01
    sample_s: float = 0.01


@dataclass
class Escape:
    """A chosen escape: the ruckig trajectory from absolute time t0 and its target configuration."""

    trajectory: object
    target: np.ndarray
    t0: float
    clearance: float  # m, smallest sphere-model gap to the moving obstacles over the escape and the hold after it


def _away_steps(q: np.ndarray, obstacles: Obstacles, n: int, scale: float) -> np.ndarray:
    """Joint steps (n, 7) that increase the sphere gap to the nearest obstacle (finite-difference gradient)."""
    if not len(obstacles) or n <= 0:
        return np.zeros((0, 7))
    radius = panda_spheres().radius
    c, r = np.asarray(obstacles.centres, float), np.asarray(obstacles.radii, float)

    def gap(qs):
        w = sphere_world(qs)
        return (np.linalg.norm(w[:, :, None] - c[None, None], axis=-1) - radius[None, :, None] - r[None, None]).min(
            axis=(1, 2)
        )

    h = 1e-3
    probe = np.vstack([q, q + h * np.eye(7)])
    g = gap(probe)
    grad = (g[1:] - g[0]) / h
    norm = np.linalg.norm(grad)
    if norm < 1e-9:
        return np.zeros((0, 7))
    unit = grad / norm
    return np.outer(np.linspace(0.3, 1.0, n) * scale, unit)


def find_escape(
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    t: float,
    obstacles: Obstacles,
    ruckig,
    itself,
    rng: np.random.Generator,
    options: EvasionOptions = EvasionOptions(),
) -> Escape | None:
    """The quickest clear escape from the arm's state (q, v, a) at absolute time t, or None.

    `obstacles` are the obstacles at time t with their velocities; `ruckig` is the arm's `_Ruckig`;
    `itself` a `CollisionChecker` without obstacles (limits and self-collision).
    """
    o = options
    n_away = max(4, o.candidates // 4)
    steps = rng.normal(size=(o.candidates - n_away, 7))
    steps *= (rng.uniform(*o.step, size=len(steps)) / np.linalg.norm(steps, axis=1))[:, None]
    steps = np.vstack([_away_steps(q, obstacles, n_away, o.step[1]), steps, np.zeros((1, 7))])
    targets = np.clip(q + steps, Q_MIN + 0.02, Q_MAX - 0.02)
    timing = SpaceTimeOptions(margin=o.margin, margin_rate=0.0, margin_max=o.margin)
    cap = start_caps(q, obstacles, timing)  # an arm already inside the margin may still leave
    # Quickest first: ruckig's time is cheap, the checks are not, and the first clear escape free of
    # self-collision wins; the gaps of the unclear ones are needed only when none does.
    moves = [
        (target, traj)
        for target in targets
        if (traj := ruckig.to_state(q, v, a, target, np.zeros(7), None)) is not None
    ]
    moves.sort(key=lambda m: float(m[1].duration))
    unclear = []
    for target, traj in moves:
        duration = float(traj.duration)
        bt = np.append(np.arange(0.0, duration, o.sample_s), duration)
        qs = np.array([traj.at_time(float(x))[0] for x in bt])
        ts, qs = held(bt, qs, duration + o.horizon_s)
        ts, qs = densify(qs, np.inf, ts, o.sample_s)  # the hold, every sample_s
        world = sphere_world(qs)
        if departures_clear(world, ts, np.zeros(1), obstacles, timing, cap)[0]:
            if _self_free(itself, qs):
                return Escape(traj, target, float(t), moving_gap(qs, ts, obstacles, sphere_centres=world))
        else:
            unclear.append((moving_gap(qs, ts, obstacles, sphere_centres=world), target, traj, qs))
    # None is clear: the one that keeps farthest from the obstacles, if that is farther than standing still
    # (the last target) keeps.
    unclear.sort(key=lambda f: -f[0])
    standing = moving_gap(np.repeat(q[None], 2, axis=0), np.array([0.0, o.horizon_s]), obstacles, dense=o.sample_s)
    for gap, target, traj, qs in unclear:
        if gap <= standing + 0.005:
            break
        if _self_free(itself, qs):
            return Escape(traj, target, float(t), gap)
    return None


def _self_free(itself, qs: np.ndarray) -> bool:
    """An escape's samples (every 40th of them and its end) are within the limits and free of self-collision."""
    return bool(itself.configs_free(qs[:: max(1, len(qs) // 40)]).all() and itself.configs_free(qs[-1:]).all())


def moving_gap(
    qs: np.ndarray,
    ts: np.ndarray,
    obstacles: Obstacles,
    dense: float | None = None,
    sphere_centres: np.ndarray | None = None,
) -> float:
    """Smallest sphere-model gap (m) between the arm at qs (N, 7) at times ts (N,) s and the moving obstacles
    (positions at time 0); with `dense`, a configuration held from ts[0] to ts[-1] sampled every dense s.
    `sphere_centres` (N, S, 3): the arm's sphere centres at qs, when already computed."""
    if not len(obstacles):
        return float("inf")
    if dense is not None:
        ts = np.arange(ts[0], ts[-1] + 1e-9, dense)
        qs, sphere_centres = np.repeat(qs[:1], len(ts), axis=0), None
    return float(sphere_bound(qs, obstacles.centres_at(ts), obstacles.radii, sphere_centres).min())


class EvasionMixin:
    """The controller's side of evasion (a mixin of `Controller`): threat prediction along its reference
    and the timed escape."""

    def future_contact(self, horizon: float) -> float | None:
        """Time (s) at which the arm, following its reference over the next `horizon` s (the rest of its
        motion, then standing where it ends), first comes within threat_margin of an obstacle; None if never."""
        ts, qs = self.motion.remaining(self.t, self.o.block_resolution)
        keep = ts <= self.t + horizon  # the first sample is now
        return self.first_contact(*held(ts[keep], qs[keep], self.t + horizon), margin=self.threat_margins())

    def threat_margins(self) -> np.ndarray:
        """Per obstacle, the margin (m) a threat is judged by: threat_margin, or less when the arm is already
        closer now (an obstacle that stays where it is beside the arm is no threat)."""
        gap = sphere_bound(self.arm.q[None], self.obstacles_now(self.t).centres, self.obstacles.radii)[0]
        return np.clip(gap - 0.002, 0.0, self.o.threat_margin)

    def evade(self, reason: str) -> bool:
        """Move out of the way of an approaching obstacle (`dvi.control.evasion`); the search is timed like a
        planning call and the arm keeps its old motion meanwhile. Returns whether an escape was taken."""
        from dvi.control.evasion import EvasionOptions, find_escape

        o = self.o
        t_call = self.t
        w0 = self.clock()
        escape = find_escape(
            self.arm.q,
            self.arm.v,
            self.arm.a,
            t_call,
            self.obstacles_now(t_call),
            self.motion._ruckig,
            self.itself,
            self.rng,
            EvasionOptions(horizon_s=o.threat_horizon_s),
        )
        wall = max(0.0, self.clock() - w0)
        self.walls.append(wall)
        self.advance(int(math.ceil(wall / self.dt - 1e-9)))
        ok, arrival = False, math.nan
        if escape is not None and not (self.caught or self.k >= self.n_max):
            # The search saw the state at the call; the escape starts from the state now, re-checked.
            traj = self.motion._ruckig.to_state(self.arm.q, self.arm.v, self.arm.a, escape.target, np.zeros(7), None)
            if traj is not None and self.blend_free(traj, self.t):
                self.motion.escape(traj, self.t)
                ok, arrival = True, self.t + float(traj.duration)
                self.have_plan = False  # plan again from where the escape ends
                self.arrival = math.inf
        point = catch_point((escape.target if escape is not None else self.arm.q)[None])[0]
        self.ep.calls.append(
            PlanCall(
                t_call, wall * 1e3, reason, ok, point, arrival, str(Route.EVASION) if ok else "no clear escape", t_call
            )
        )
        self.last_attempt = t_call
        return ok

    # ------------------------------------------------------------------ loop
