"""The simulated side of an episode: the arm, its motion, the truth, frame delivery, and what the arm can
foresee of the obstacles.

`Simulation` owns the kinematic arm (`dvi.control.motion.Arm`) stepped at `dt` along its `Motion`, the
recorded configurations, the camera frames (delivered to the estimator once available), the end of the
episode (the catch, judged on the truth, which only the simulation sees, or the time limit) and the wall
times of the planning calls (the expected-latency estimate). Its checks (`first_contact` and the ones
built on it) predict from the obstacles as they are now and their velocities, as the arm sees them.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from dvi.control.motion import Arm, Motion, SampledPath
from dvi.control.options import ControlOptions
from dvi.control.truth import target_positions
from dvi.world.checker import CollisionChecker
from dvi.world.clearance import first_contact
from dvi.world.collision import FclRobot
from dvi.world.ik import solve_ik
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_READY
from dvi.world.obstacles import Obstacles
from dvi.world.panda import PandaWorld, shared_world
from dvi.world.paths import densify, held
from dvi.world.timing import sample_trajectory, straight_samples, time_parameterize


@functools.cache
def world_tools() -> tuple[PandaWorld, FclRobot, CollisionChecker]:
    """The process's pybullet world, its fcl robot and a checker of the limits and self-collision only;
    reused by every episode."""
    world = shared_world()
    # Compile the checker's, IK's and timing's kernels now: a one-time start-up cost, not planning time of an
    # episode.
    CollisionChecker(np.array([[2.0, 2.0, 2.0]]), np.array([0.1]), world=world).segment_free(Q_READY, Q_READY + 0.1)
    solve_ik(Q_READY[None], catch_point(Q_READY[None] + 0.1), iterations=2)
    straight_samples(Q_READY, Q_READY + 0.1)
    itself = CollisionChecker(np.zeros((0, 3)), np.zeros(0), world=world)
    return world, FclRobot(), itself


class Simulation:
    """One task's simulated world and arm; see the module docstring."""

    def __init__(self, scenarios, task: int, estimator=None, frames=None, options: ControlOptions = ControlOptions()):
        self.options = options
        if int(scenarios.kind[task]) == 2:
            raise ValueError(f"task {task} is a joint-goal task (kind 2), which the control loop does not run yet")
        self.flying = int(scenarios.kind[task]) == 1
        if self.flying and estimator is None:
            raise ValueError("a flying task needs an estimator")
        self.estimator = estimator
        self.frames = sorted(frames or [], key=lambda f: f.t_available)
        self.dt = options.dt
        self.t_limit = float(scenarios.time_limit[task])
        self.n_max = int(math.floor(self.t_limit / self.dt + 1e-9))
        times = np.arange(self.n_max + 1) * self.dt
        # The simulator's truth, used only to end the episode at the catch.
        self._truth = target_positions(scenarios, task, times)
        self._catch_radius = float(scenarios.catch_radius)
        self.obstacles = scenarios.obstacles(task)  # the truth at t = 0, seen by the loop with their velocities
        self.world, self.fcl, self.itself = world_tools()

        q0 = np.asarray(scenarios.start_q[task], float)
        self.arm = Arm(q0, self.dt)
        self.motion = Motion(q0)
        self.k = 0
        self.q_log = [q0.copy()]
        self.caught = False
        self._next_frame = 0
        self.new_frame = False  # a frame arrived since the loop last cleared this
        self.last_sight = None  # the latest valid camera frame of a throw
        self.walls: list[float] = []  # the loop's clock time (s) of every planning call and escape search
        if self.estimator is not None:
            self.estimator.reset()
        self._feed()
        self.caught = self._at_target(0)

    # ------------------------------------------------------------------ time and the arm
    @property
    def t(self) -> float:
        return self.k * self.dt

    @property
    def done(self) -> bool:
        """The episode is over: caught, or at the time limit."""
        return self.caught or self.k >= self.n_max

    def on_step(self, t: float) -> float:
        """The first simulation step at or after t (s)."""
        return math.ceil(t / self.dt - 1e-9) * self.dt

    def took(self, seconds: float, at_least: float = 0.0) -> None:
        """A planning call or escape search took `seconds` s of the loop's clock: the latency estimate counts
        it, and the arm moves on for that long, or `at_least` s if longer (until a new plan's start)."""
        self.walls.append(seconds)
        self.spend(max(seconds, at_least))

    def frame_seen(self) -> None:
        """The loop has decided on the latest frame: a new one is news again only when it arrives."""
        self.new_frame = False

    def spend(self, seconds: float) -> None:
        """Simulate the `seconds` s a call took on the current motion: whole steps, rounded up, and at least
        one (a call of a frozen clock is the limit of a fast one, not a call that takes no time)."""
        self.advance(max(1, math.ceil(seconds / self.dt - 1e-9)))

    def obstacles_now(self, t: float) -> Obstacles:
        return self.obstacles.at(t)

    def latency(self) -> float:
        """Expected latency (s) of the next planning call: 1.3 x the slowest of the last five."""
        o = self.options.planning
        if not self.walls:
            return max(o.latency_init_s, self.dt)
        return float(min(o.latency_max_s, max(self.dt, 1.3 * max(self.walls[-5:]))))

    def _at_target(self, k: int) -> bool:
        return bool(np.linalg.norm(catch_point(self.q_log[k][None])[0] - self._truth[k]) <= self._catch_radius)

    def _feed(self) -> None:
        t = self.t + 1e-12
        while self._next_frame < len(self.frames) and self.frames[self._next_frame].t_available <= t:
            frame = self.frames[self._next_frame]
            if self.estimator is not None:
                self.estimator.update(frame)
            if frame.valid:
                self.last_sight = frame
            self._next_frame += 1
            self.new_frame = True

    def advance(self, n: int) -> None:
        """Simulate n steps on the current motion (sensing goes on); stops at the catch or the time limit."""
        for _ in range(n):
            if self.done:
                return
            q = self.arm.step(self.motion.reference((self.k + 1) * self.dt))
            self.k += 1
            self.q_log.append(q.copy())
            self.caught = self._at_target(self.k)
            self._feed()

    def executed(self) -> tuple[np.ndarray, np.ndarray]:
        """The executed motion so far: t (T,) s and q (T, 7) rad at every step."""
        return np.arange(len(self.q_log)) * self.dt, np.array(self.q_log)

    # ------------------------------------------------------------------ what the arm can foresee
    def first_contact(
        self, ts: np.ndarray, qs: np.ndarray, margin: float | np.ndarray = 0.0, horizon: float = math.inf
    ) -> float | None:
        """Time (s) of the first instant of the motion qs (N, 7) at absolute times ts (N,) s that comes within
        `margin` m of an obstacle where it is then (constant velocity, extrapolated at most `horizon` s past
        now); the conservative sphere bound first, the mesh where it is unsure. None when clear. Among moving
        obstacles the motion is sampled at least every `safety.check_step_s`, waits included."""
        now = self.obstacles_now(self.t)
        ts, qs = np.asarray(ts, float).reshape(-1), np.asarray(qs, float).reshape(-1, 7)
        if len(ts) > 1 and np.any(now.velocities):
            ts, qs = densify(qs, math.inf, ts, self.options.safety.check_step_s)
        ahead = np.minimum(ts - self.t, horizon)
        n = first_contact(qs, now.centres_at(ahead), now.radii + margin, self.world, solids=now.solids)
        return None if n is None else float(ts[n])

    def path_blocked(self) -> float | None:
        """Time (s) of the first configuration on the rest of the path that hits an obstacle extrapolated to
        when the arm gets there (an untimed path: at most `replan.block_horizon_s` ahead); None when clear."""
        o = self.options
        if self.motion.path is None or not len(self.obstacles) or self.motion.end <= self.t:
            return None
        # The blend onto the path too: it leaves the planned (checked) line between the arm and the path.
        ts, qs = self.motion.remaining(self.t, o.replan.block_resolution)
        # A timed path was planned against the obstacles' constant-velocity motion to any look-ahead (with a
        # margin that grows with it); capping the extrapolation would call it blocked where it was timed to pass.
        horizon = math.inf if self.motion.path.timed else o.replan.block_horizon_s
        return self.first_contact(ts, qs, margin=o.safety.contact_margin, horizon=horizon)

    def blocked_soon(self, blocked_at: float | None) -> bool:
        """A blockage at `blocked_at` (s, `path_blocked`) comes before a new plan could take over (the expected
        latency + `replan.brake_horizon_s` from now): the arm must brake rather than run on."""
        return blocked_at is not None and blocked_at <= self.t + self.latency() + self.options.replan.brake_horizon_s

    def blend_free(self, trajectory, t0: float) -> bool:
        """A ruckig blend from absolute time t0 (what `Motion.follow` would switch to) keeps the limits, is
        free of self-collision and clear of the obstacles extrapolated to its instants (every 5 ms, capped
        at `replan.block_horizon_s`)."""
        bt, qs = sample_trajectory(trajectory, 0.005)
        if not self.itself.configs_free(qs).all():
            return False
        o = self.options
        return self.first_contact(t0 + bt, qs, margin=o.safety.contact_margin, horizon=o.replan.block_horizon_s) is None

    def shift_free(self, path: SampledPath, shift: float, hold_until: float) -> bool:
        """A timed path run `shift` s off its planned times (< 0: earlier, > 0: later) stays
        `planning.plan_margin` clear of the obstacles where they will be, up to its end, its goal then held
        until `hold_until` (s; -inf: not held)."""
        ts, qs = path.remaining(self.t - shift, self.options.replan.block_resolution)
        return self.first_contact(*held(ts + shift, qs, hold_until), margin=self.options.planning.plan_margin) is None

    def timed_segment(
        self, q_start: np.ndarray, t_start: float, q_goal: np.ndarray, hold_until: float
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The straight segment q_start -> q_goal timed from rest at t_start, as (q (K, 7), t (K,) s from
        t_start), when it is free of self-collision and stays `planning.plan_margin` clear of every obstacle
        where that obstacle IS at each instant (constant velocity, as the arm sees it), holding q_goal until
        `hold_until` (s); else None."""
        if not self.itself.segment_free(q_start, q_goal, 0.01):
            return None
        q, t = time_parameterize(np.vstack([q_start, q_goal]))
        ts, qs = held(*SampledPath(q, t, t_start).remaining(t_start, self.options.replan.block_resolution), hold_until)
        if self.first_contact(ts, qs, margin=self.options.planning.plan_margin) is not None:
            return None
        return q, t
