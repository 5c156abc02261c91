"""The simulation side of an episode: the arm, the truth, frame delivery and latency accounting.

`Simulation` steps the kinematic arm (`dvi.control.motion.Arm`) at `dt` along its `Motion`, delivers
camera frames to the estimator once they are available, ends the episode at the catch (judged on the
truth, which only the simulation sees) or at the time limit, and keeps the wall times of planning calls
for the expected-latency estimate. `first_contact` is what the arm can predict from the obstacles as
they are now and their velocities; the controller builds on it.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from dvi.control.motion import Arm, Motion
from dvi.control.options import ControlOptions
from dvi.world.kinematics import catch_point


@dataclass
class PlanCall:
    """One planning call of an episode."""

    t: float  # simulated time of the call, s
    wall_ms: float  # real wall time of plan(), ms
    reason: str
    success: bool
    goal: np.ndarray  # (3,) m
    arrival: float  # s, when the new path ends (NaN if it failed)
    route: str = ""  # what answered: "direct segment", "search" (the planner's own search) or why it failed
    t_start: float = math.nan  # s, when the new path starts (the state the plan was made from)


@dataclass
class Episode:
    """What one episode executed: t (T,) s, q (T, 7) rad at every step, and its planning calls."""

    t: np.ndarray
    q: np.ndarray
    calls: list[PlanCall] = field(default_factory=list)
    caught: bool = False
    blends: int = 0
    clipped_steps: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def plan_ms(self) -> np.ndarray:
        return np.array([c.wall_ms for c in self.calls], dtype=float)


@functools.cache
def _world_tools():
    """One pybullet world and one fcl robot per process, reused by every episode."""
    from dvi.world.collision import FclRobot
    from dvi.world.checker import CollisionChecker
    from dvi.world.limits import Q_READY
    from dvi.world.panda import shared_world
    from dvi.world.spheres import panda_spheres

    world = shared_world()
    # Compile the checker's kernels now: a one-time start-up cost, not planning time of an episode.
    CollisionChecker(np.array([[2.0, 2.0, 2.0]]), np.array([0.1]), world=world).segment_free(Q_READY, Q_READY + 0.1)
    itself = CollisionChecker(np.zeros((0, 3)), np.zeros(0), world=world)  # datasheet limits + self-collision
    return world, FclRobot(), panda_spheres(), itself


class Simulation:
    """One task's simulated world and arm; see the module docstring."""

    def __init__(self, scenarios, task: int, estimator=None, frames=None, options: ControlOptions = ControlOptions(),
                 clock: Callable[[], float] = time.perf_counter) -> None:  # fmt: skip
        from dvi.control.truth import target_positions

        self.s, self.i, self.est, self.o, self.clock = scenarios, task, estimator, options, clock
        self.flying = int(scenarios.kind[task]) == 1
        if self.flying and estimator is None:
            raise ValueError("a flying task needs an estimator")
        self.frames = sorted(frames or [], key=lambda f: f.t_available)
        self.dt = options.dt
        self.t_limit = float(scenarios.time_limit[task])
        self.n_max = int(math.floor(self.t_limit / self.dt + 1e-9))
        self.times = np.arange(self.n_max + 1) * self.dt
        # The simulator's truth, used only to end the episode at the catch.
        self._truth = target_positions(scenarios, task, self.times)
        self._catch_radius = float(scenarios.catch_radius)
        used = ~np.isnan(scenarios.obstacle_radius[task])
        self.obs_p0 = np.asarray(scenarios.obstacle_p0[task][used], float).reshape(-1, 3)
        self.obs_v = np.asarray(scenarios.obstacle_v[task][used], float).reshape(-1, 3)
        self.obs_r = np.asarray(scenarios.obstacle_radius[task][used], float).reshape(-1)
        self.world, self.fcl, self.spheres, self.itself = _world_tools()

        q0 = np.asarray(scenarios.start_q[task], float)
        self.arm = Arm(q0, self.dt)
        self.motion = Motion(q0)
        self.k = 0
        self.Q = [q0.copy()]
        self.caught = False
        self.fi = 0
        self.new_frame = False
        self.walls: list[float] = []
        self.ep = Episode(np.zeros(0), np.zeros((0, 7)))
        if self.est is not None:
            self.est.reset()

    # ------------------------------------------------------------------ helpers
    @property
    def t(self) -> float:
        return self.k * self.dt

    def obstacles_now(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.obs_p0 + t * self.obs_v, self.obs_r

    def latency(self) -> float:
        if not self.walls:
            return max(self.o.latency_init_s, self.dt)
        return float(min(self.o.latency_max_s, max(self.dt, 1.3 * max(self.walls[-5:]))))

    def _feed(self) -> None:
        t = self.t + 1e-12
        while self.fi < len(self.frames) and self.frames[self.fi].t_available <= t:
            if self.est is not None:
                self.est.update(self.frames[self.fi])
            self.fi += 1
            self.new_frame = True

    def advance(self, n: int) -> None:
        """Simulate n steps on the current motion (sensing goes on); stops at the catch or the time limit."""
        for _ in range(n):
            if self.caught or self.k >= self.n_max:
                return
            q = self.arm.step(self.motion.reference((self.k + 1) * self.dt))
            self.k += 1
            self.Q.append(q.copy())
            if np.linalg.norm(catch_point(q[None])[0] - self._truth[self.k]) <= self._catch_radius:
                self.caught = True
            self._feed()

    def first_contact(self, ts: np.ndarray, qs: np.ndarray, margin: float = 0.0,
                      horizon: float = math.inf) -> int | None:  # fmt: skip
        """Index of the first configuration of qs (N, 7) at absolute times ts (N,) s that comes within
        `margin` m of an obstacle where it is then (constant velocity, extrapolated at most `horizon` s past
        now); the conservative sphere bound first, the mesh where it is unsure. None when clear."""
        c0, r = self.obstacles_now(self.t)
        ahead = np.minimum(np.asarray(ts, float) - self.t, horizon)
        centres = c0[None] + ahead[:, None, None] * self.obs_v[None]  # (N, M, 3)
        radii = r + margin
        sph = self.spheres.world_centres(qs)
        gap = np.linalg.norm(sph[:, :, None, :] - centres[:, None], axis=-1) - self.spheres.radius[None, :, None]
        unsure = gap.min(axis=1) - radii[None] < 0  # (N, M)
        for n in np.flatnonzero(unsure.any(axis=1)):
            self.world.set_q(qs[n])
            for m in np.flatnonzero(unsure[n]):
                if self.world.sphere_collides(centres[n, m], radii[m]):
                    return int(n)
        return None
