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

from dvi.control.motion import Arm, Motion, SampledPath
from dvi.control.options import ControlOptions
from dvi.world.clearance import first_contact
from dvi.world.kinematics import catch_point
from dvi.world.obstacles import Obstacles
from dvi.world.paths import densify, held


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
    from dvi.world.checker import CollisionChecker
    from dvi.world.collision import FclRobot
    from dvi.world.ik import solve_ik
    from dvi.world.limits import Q_READY
    from dvi.world.panda import shared_world
    from dvi.world.timing import straight_samples

    world = shared_world()
    # Compile the checker's, IK's and timing's kernels now: a one-time start-up cost, not planning time of an
    # episode.
    CollisionChecker(np.array([[2.0, 2.0, 2.0]]), np.array([0.1]), world=world).segment_free(Q_READY, Q_READY + 0.1)
    solve_ik(Q_READY[None], catch_point(Q_READY[None] + 0.1), iterations=2)
    straight_samples(Q_READY, Q_READY + 0.1)
    itself = CollisionChecker(np.zeros((0, 3)), np.zeros(0), world=world)  # datasheet limits + self-collision
    return world, FclRobot(), itself


class Simulation:
    """One task's simulated world and arm; see the module docstring."""

    def __init__(
        self,
        scenarios,
        task: int,
        estimator=None,
        frames=None,
        options: ControlOptions = ControlOptions(),
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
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
        self.obstacles = scenarios.obstacles(task)  # the truth at t = 0; the loop knows them (DESIGN.md)
        self.world, self.fcl, self.itself = _world_tools()

        q0 = np.asarray(scenarios.start_q[task], float)
        self.arm = Arm(q0, self.dt)
        self.motion = Motion(q0)
        self.k = 0
        self.Q = [q0.copy()]
        self.caught = False
        self.fi = 0
        self.new_frame = False
        self.last_sight = None  # the latest valid camera frame of a throw
        self.faced = None  # the frame the arm last turned to face (`Controller.face_throw`)
        self.walls: list[float] = []
        self.ep = Episode(np.zeros(0), np.zeros((0, 7)))
        if self.est is not None:
            self.est.reset()

    # ------------------------------------------------------------------ helpers
    @property
    def t(self) -> float:
        return self.k * self.dt

    def on_step(self, t: float) -> float:
        """The first simulation step at or after t (s)."""
        return math.ceil(t / self.dt - 1e-9) * self.dt

    def obstacles_now(self, t: float) -> Obstacles:
        return self.obstacles.at(t)

    def latency(self) -> float:
        if not self.walls:
            return max(self.o.latency_init_s, self.dt)
        return float(min(self.o.latency_max_s, max(self.dt, 1.3 * max(self.walls[-5:]))))

    def _feed(self) -> None:
        t = self.t + 1e-12
        while self.fi < len(self.frames) and self.frames[self.fi].t_available <= t:
            if self.est is not None:
                self.est.update(self.frames[self.fi])
            if self.frames[self.fi].valid:
                self.last_sight = self.frames[self.fi]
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

    def first_contact(
        self, ts: np.ndarray, qs: np.ndarray, margin: float = 0.0, horizon: float = math.inf
    ) -> float | None:
        """Time (s) of the first instant of the motion qs (N, 7) at absolute times ts (N,) s that comes within
        `margin` m of an obstacle where it is then (constant velocity, extrapolated at most `horizon` s past
        now); the conservative sphere bound first, the mesh where it is unsure. None when clear. Among moving
        obstacles the motion is sampled at least every `check_step_s`, waits included."""
        now = self.obstacles_now(self.t)
        ts, qs = np.asarray(ts, float).reshape(-1), np.asarray(qs, float).reshape(-1, 7)
        if len(ts) > 1 and np.any(now.velocities):
            ts, qs = densify(qs, math.inf, ts, self.o.check_step_s)
        ahead = np.minimum(ts - self.t, horizon)
        n = first_contact(qs, now.centres_at(ahead), now.radii + margin, self.world)
        return None if n is None else float(ts[n])

    def path_blocked(self) -> float | None:
        """Time (s) of the first configuration on the rest of the path that hits an obstacle extrapolated to
        when the arm gets there (an untimed path: at most block_horizon_s ahead); None when clear."""
        if self.motion.path is None or not len(self.obstacles) or self.motion.end <= self.t:
            return None
        # The blend onto the path too: it leaves the planned (checked) line between the arm and the path.
        ts, qs = self.motion.remaining(self.t, self.o.block_resolution)
        # A timed path was planned against the obstacles' constant-velocity motion to any look-ahead (with a
        # margin that grows with it); capping the extrapolation would call it blocked where it was timed to pass.
        horizon = math.inf if self.motion.path.timed else self.o.block_horizon_s
        return self.first_contact(ts, qs, margin=self.o.contact_margin, horizon=horizon)

    def blocked_soon(self, blocked_at: float | None) -> bool:
        """A blockage at `blocked_at` (s, `path_blocked`) comes before a new plan could take over (the expected
        latency + brake_horizon_s from now): the arm must brake rather than run on."""
        return blocked_at is not None and blocked_at <= self.t + self.latency() + self.o.brake_horizon_s

    def blend_free(self, trajectory, t0: float) -> bool:
        """A ruckig blend from absolute time t0 (what `Motion.follow` would switch to) keeps the limits, is
        free of self-collision and clear of the obstacles extrapolated to its instants (every 5 ms, capped
        at block_horizon_s)."""
        bt = np.append(np.arange(0.0, trajectory.duration, 0.005), trajectory.duration)
        qs = np.array([trajectory.at_time(x)[0] for x in bt])
        if not self.itself.configs_free(qs).all():
            return False
        return self.first_contact(t0 + bt, qs, margin=self.o.contact_margin, horizon=self.o.block_horizon_s) is None

    def shift_free(self, path: SampledPath, shift: float) -> bool:
        """A timed path run `shift` s off its planned times (< 0: earlier, > 0: later) stays `plan_margin`
        clear of the obstacles where they will be, up to its end (the goal then held until the interception
        time)."""
        ts, qs = path.remaining(self.t - shift, self.o.block_resolution)
        until = self.goal_time if self.flying and math.isfinite(self.goal_time) else -math.inf
        return self.first_contact(*held(ts + shift, qs, until), margin=self.o.plan_margin) is None

    def timed_segment(
        self, q_start: np.ndarray, t_start: float, q_goal: np.ndarray, hold_until: float
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The straight segment q_start -> q_goal timed from rest at t_start, as (q (K, 7), t (K,) s from
        t_start), when it is free of self-collision and stays `plan_margin` clear of every obstacle where
        that obstacle IS at each instant (constant velocity, as the arm sees it), holding q_goal until
        `hold_until` (s); else None."""
        from dvi.world.timing import time_parameterize

        if not self.itself.segment_free(q_start, q_goal, 0.01):
            return None
        q, t = time_parameterize(np.vstack([q_start, q_goal]))
        ts, qs = held(*SampledPath(q, t, t_start).remaining(t_start, self.o.block_resolution), hold_until)
        if self.first_contact(ts, qs, margin=self.o.plan_margin) is not None:
            return None
        return q, t

    # ------------------------------------------------------------------ planning
