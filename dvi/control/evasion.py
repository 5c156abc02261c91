"""Evasion: getting out of an approaching obstacle's way when no plan to the goal is clear.

The arm never waits in an obstacle's way. When an obstacle is predicted to reach the arm within
`safety.threat_horizon_s` and no plan to the goal is clear, the loop moves to a nearby configuration that stays clear
of every obstacle over that horizon (constant-velocity prediction, `safety.threat_margin` on the conservative sphere
model), then plans again from there; when no escape keeps the margin, the one that keeps farthest from the
obstacles, if that beats standing still. Candidates are random joint-space steps around the arm and steps
along the gradient that pushes its nearest spheres away from the obstacles; each is reached by the
time-optimal jerk-limited ruckig motion from the arm's moving state, within the datasheet limits, and
held to the end of the horizon. The quickest clear one that is free of self-collision wins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dvi.control.options import ControlOptions, SafetyOptions
from dvi.control.simulation import Simulation
from dvi.planners.timed import SpaceTimeOptions, departures_clear, start_caps
from dvi.world.clearance import sphere_bound, sphere_gaps
from dvi.world.fast import sphere_world
from dvi.world.limits import Q_MAX, Q_MIN
from dvi.world.obstacles import Obstacles
from dvi.world.paths import densify, held
from dvi.world.timing import sample_trajectory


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
    c, r = np.asarray(obstacles.centres, float), np.asarray(obstacles.radii, float)

    def gap(qs):
        return sphere_gaps(sphere_world(qs), c, r).min(axis=-1)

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
    options: SafetyOptions = SafetyOptions(),
) -> Escape | None:
    """The quickest clear escape from the arm's state (q, v, a) at absolute time t, or None.

    `obstacles` are the obstacles at time t with their velocities; `ruckig` is the arm's `Ruckig`;
    `itself` a `CollisionChecker` without obstacles (limits and self-collision). The escape keeps
    `threat_margin` (sphere model) over its motion and `threat_horizon_s` after it; the escape_* options
    set its candidates.
    """
    o = options
    n_away = max(4, o.escape_candidates // 4)
    steps = rng.normal(size=(o.escape_candidates - n_away, 7))
    steps *= (rng.uniform(o.escape_step_min, o.escape_step_max, size=len(steps)) / np.linalg.norm(steps, axis=1))[
        :, None
    ]
    steps = np.vstack([_away_steps(q, obstacles, n_away, o.escape_step_max), steps, np.zeros((1, 7))])
    targets = np.clip(q + steps, Q_MIN + 0.02, Q_MAX - 0.02)
    timing = SpaceTimeOptions(margin=o.threat_margin, margin_rate=0.0, margin_max=o.threat_margin)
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
        bt, qs = sample_trajectory(traj, o.escape_sample_s)
        ts, qs = held(bt, qs, duration + o.threat_horizon_s)
        ts, qs = densify(qs, np.inf, ts, o.escape_sample_s)  # the hold, every sample_s
        world = sphere_world(qs)
        if departures_clear(world, ts, np.zeros(1), obstacles, timing, cap)[0]:
            if _self_free(itself, qs):
                return Escape(traj, target, float(t), moving_gap(qs, ts, obstacles, sphere_centres=world))
        else:
            unclear.append((moving_gap(qs, ts, obstacles, sphere_centres=world), target, traj, qs))
    # None is clear: the one that keeps farthest from the obstacles, if that is farther than standing still
    # (the last target) keeps.
    unclear.sort(key=lambda f: -f[0])
    standing = moving_gap(
        np.repeat(q[None], 2, axis=0), np.array([0.0, o.threat_horizon_s]), obstacles, dense=o.escape_sample_s
    )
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


class Evasion:
    """The loop's view of threats along its reference, and the escape search (`find_escape`) from the arm's
    state now; reads the simulation, changes nothing."""

    def __init__(self, sim: Simulation, options: ControlOptions, rng: np.random.Generator) -> None:
        self.sim, self.options, self.rng = sim, options, rng

    def threat_at(self, horizon: float) -> float | None:
        """Time (s) at which the arm, following its reference over the next `horizon` s (the rest of its
        motion, then standing where it ends), first comes within threat_margin of an obstacle; None if never."""
        sim = self.sim
        ts, qs = sim.motion.remaining(sim.t, self.options.replan.block_resolution)
        keep = ts <= sim.t + horizon  # the first sample is now
        return sim.first_contact(*held(ts[keep], qs[keep], sim.t + horizon), margin=self.threat_margins())

    def threat_margins(self) -> np.ndarray:
        """Per obstacle, the margin (m) a threat is judged by: threat_margin, or less when the arm is already
        closer now (an obstacle that stays where it is beside the arm is no threat)."""
        sim = self.sim
        now = sim.obstacles_now(sim.t)
        gap = sphere_bound(sim.arm.q[None], now.centres, now.radii, solids=now.solids)[0]
        return np.clip(gap - 0.002, 0.0, self.options.safety.threat_margin)

    def search(self) -> Escape | None:
        """The quickest clear escape from the arm's state now (`find_escape`), or None."""
        sim = self.sim
        arm = sim.arm
        return find_escape(
            arm.q,
            arm.v,
            arm.a,
            sim.t,
            sim.obstacles_now(sim.t),
            sim.motion.ruckig,
            sim.itself,
            self.rng,
            self.options.safety,
        )
