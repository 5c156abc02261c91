"""The unified control loop (the paper's Algorithm 1) in closed-loop kinematic simulation.

One episode = one task of a scenarios file, simulated at a fixed step `dt` (1/240 s):

- **Sensing.** Camera frames reach the estimator only once `t >= frame.t_available`; the
  controller never sees the true ball. Obstacles are seen as they are now, with their velocity.
- **Goal.** Static task: the target. Flying task: an interception point on the predicted
  flight, on a 20 ms grid inside the catch region with an IK solution (`select_candidate`):
  ranked by the slack left after the arm's jerk-limited time from its moving state (ruckig),
  then by the distance to the goal already held (a correction, not a new choice) or, for a
  first choice, by the time to get there; the first of them whose straight joint-space segment
  is free of the obstacles is taken, because a detour through the graph takes seconds and is
  useless for an interception (the graph is asked only while the arm has no plan yet). When every
  straight segment is blocked by the obstacles frozen at the plan's start, each timed segment is checked
  against where the moving obstacles will be (`timed_segment`) and one that passes is followed. The
  selection runs inside the timed planning call: its wall time is paid like the planner's.
- **Target moved.** The arm waits on the ball's path, so the trigger is the distance from
  the goal point to the whole predicted path (`closest_approach`), whose nearest time becomes
  the interception time; not where the ball is at one fixed time.
- **Replanning** (Algorithm 1's UPDATE branch) when
  the GJK robot-obstacle distance (python-fcl) falls below `lambda_obs`, when the ball's
  predicted position at the chosen interception time moves more than `lambda_obj`, when the
  rest of the current path is blocked by the obstacles extrapolated to the time the arm gets
  there, when the interception time passes without a catch, or when the current plan is late.
  Otherwise the arm follows its path (EXECUTE).
- **Real planning time.** Every `plan()` call is timed with `time.perf_counter`. The arm
  keeps moving on the OLD motion while a plan is computed: the new plan starts from the state
  the old reference reaches after the expected latency L (a running estimate, 1.3 x the worst
  of the last five calls), and the simulation advances max(L, wall time) on the old motion
  before it switches; the arm then blends onto the new path (`Motion.follow`). A path found
  blocked close ahead is not followed into the obstacle: the arm brakes and plans from its
  stopping point instead.
- **Limits.** The arm (`dvi.control.motion.Arm`) never exceeds the datasheet position, speed
  or acceleration limits, whatever it is told.

The episode ends at the catch (judged on the truth, as the simulator sees it) or at the task's
time limit. `dvi.control.truth.judge` then applies the success rule to the recorded (t, q).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from dvi.control.motion import DT, Arm, Motion, SampledPath
from dvi.planners.base import Goal, Obstacles, PlanResult, Route
from dvi.world.kinematics import catch_point, solve_ik
from dvi.world.limits import A_MAX, Q_MAX, Q_MIN, V_MAX


@dataclass(frozen=True)
class ControlOptions:
    """Thresholds and rates of the control loop (units: m, s, rad).

    lambda_obs: GJK distance below which the loop replans. lambda_obj: move of the estimated
    interception point that triggers a replan, raised to lambda_obj_rate x (time to the
    interception) while the ball is far off: an early estimate jumps by centimetres every frame
    and chasing each jump only makes the arm restart its path; the arm needs the precision at the end. obstacle_cooldown_s: least time between two
    replans triggered by lambda_obs (a new plan near an obstacle is still near it). block_check_every:
    steps between checks of the rest of the path; block_resolution: joint step (rad) of that
    check; block_horizon_s: how far ahead obstacles are extrapolated at their velocity;
    brake_horizon_s: a blockage closer than latency + this makes the arm brake first.
    candidate_step_s: grid of interception times; arrival_margin_s: the arm must be there this
    long before the ball; preferred_slack_s: the earliest candidate with this much spare time is
    preferred (room for the corrections to come), else the earliest in time at all; lower_bound_factor: slack on the straight-line time screen.
    goal_tolerance: Goal.tolerance given to the planner; ik_tolerance: IK error (m) a candidate
    may have. plan_margin: added to every obstacle radius the planner sees; sweep_s: each
    obstacle's motion over the next sweep_s s is added as extra spheres every sweep_step m.
    latency_init_s / latency_max_s: first and largest expected planning latency. attempts:
    plan calls per interception decision: a later point is tried only when a plan arrives late AND
    more than retry_slower_s after the time the selection assumed (a detour through the graph); a plan
    that is late as the selection knew is kept, because every other point ranked below it (retrying
    then only made the arm switch between points 10 cm apart, each switch costing time: dev throws,
    86.0% -> 96.5% caught). retry_s: wait before trying again after a failure.
    direct_screen: take the best candidate whose straight segment from the plan's start is free
    (checked on the planner's obstacles), at most screen_max checked per decision.
    graph_fallback: when no screened candidate is free, plan the best one through the graph even
    if the arm already follows a plan (False: keep the current motion and decide again at the next
    trigger; the graph is still asked while there is no plan at all). spatial_goal: "target moved"
    is the distance from the goal point to the predicted path sampled every path_step_s (and
    replans prefer candidates near the held goal); False: the prediction at the fixed goal time.
    correction_slack_s: slack wanted while correcting a held goal (preferred_slack_s for a first
    choice); 0.08 s, not 0.2: a late correction then stays near the held goal instead of jumping
    to a far point of the path that leaves 0.2 s (which the arm then reaches late; dev throws).
    spacetime_screen: when every straight segment is blocked by the planner's (frozen, swept) obstacles,
    check each timed segment against where the obstacles will be and follow one that passes as the loop's
    own plan (`timed_segment`; dev throws 96.5% -> 98.0%). ruckig_reach: candidates' time to reach =
    contact_margin: clearance (m) the rest of the path and every blend onto a new one must keep (so no
    success rests on a millimetre of model error). threat_margin / threat_horizon_s: an obstacle predicted
    within this of the arm's reference over the horizon is a threat (plan again, else evade).
    graph_candidates: candidates a space-time planner is asked to plan for when no straight one is in time.
    ruckig time from the reference state at
    the plan's start (what `Motion.follow` achieves on a one-segment plan); False: the
    rest-to-rest line time x lower_bound_factor.
    """

    dt: float = DT
    lambda_obs: float = 0.05
    lambda_obj: float = 0.03
    lambda_obj_rate: float = 0.15
    preferred_slack_s: float = 0.2
    obstacle_cooldown_s: float = 0.15
    block_check_every: int = 4
    block_resolution: float = 0.05
    block_horizon_s: float = 0.6
    brake_horizon_s: float = 0.15
    candidate_step_s: float = 0.02
    arrival_margin_s: float = 0.04
    lower_bound_factor: float = 1.1
    goal_tolerance: float = 0.01
    ik_tolerance: float = 0.005
    plan_margin: float = 0.02
    sweep_s: float = 0.25
    sweep_step: float = 0.04
    latency_init_s: float = 0.02
    latency_max_s: float = 1.0
    attempts: int = 3
    retry_slower_s: float = 0.05
    spacetime_screen: bool = True
    check_blends: bool = True
    retry_s: float = 0.1
    direct_screen: bool = True
    screen_max: int = 16
    spatial_goal: bool = True
    correction_slack_s: float = 0.08
    ruckig_reach: bool = True
    graph_fallback: bool = False
    path_step_s: float = 0.005
    graph_candidates: int = 1
    evasion: bool = True
    threat_horizon_s: float = 0.5
    threat_margin: float = 0.01
    contact_margin: float = 0.005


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


def rest_to_rest_time(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Shortest time (s) of a straight joint-space move from rest to rest, q0 (7,) to each of q1 (N, 7)."""
    d = np.abs(np.atleast_2d(q1) - np.asarray(q0)[None])
    tri = d < V_MAX**2 / A_MAX
    per_joint = np.where(tri, 2.0 * np.sqrt(d / A_MAX), d / V_MAX + V_MAX / A_MAX)
    return per_joint.max(axis=1)


@dataclass(frozen=True)
class Candidate:
    time: float  # s, when the ball is predicted there
    point: np.ndarray  # (3,) m
    q: np.ndarray | None  # (7,) IK solution from the arm's state, None if IK missed
    lower_bound: float  # s, straight-line rest-to-rest time
    plan: tuple[np.ndarray, np.ndarray] | None = None  # (q, t) found during the selection
    route: str = Route.SPACETIME_SEGMENT  # what found `plan`


def interception_candidates(estimator, t_from: float, t_limit: float, q_from: np.ndarray,
                            options: ControlOptions) -> list[Candidate]:  # fmt: skip
    """Predicted ball positions inside the catch region at grid times in [t_from, t_limit), with IK."""
    from dvi.tracking.workspace import in_reach

    step = options.candidate_step_s
    taus = np.arange(math.ceil(t_from / step) * step, t_limit - 1e-9, step)
    if not len(taus):
        return []
    points = np.asarray(estimator.predict(taus), dtype=float).reshape(-1, 3)
    ok = in_reach(points) & np.all(np.isfinite(points), axis=1)
    if not ok.any():
        return []
    idx = np.flatnonzero(ok)
    q_ik, err = solve_ik(np.repeat(q_from[None], len(idx), axis=0), points[idx], iterations=40)
    lb = rest_to_rest_time(q_from, q_ik)
    return [
        Candidate(float(taus[j]), points[j], q_ik[n] if err[n] <= options.ik_tolerance else None, float(lb[n]))
        for n, j in enumerate(idx)
    ]


def choose_candidate(cands: list[Candidate], t_ready: float, options: ControlOptions,
                     duration: float | None = None) -> Candidate | None:  # fmt: skip
    """The earliest candidate the arm can reach: from t_ready, in the straight-line lower bound (x factor)
    or, when `duration` (s) of an actual plan is known, in that time; None if there are none.
    When none is in time, the one with the least lateness."""
    good = [c for c in cands if c.q is not None]
    if not good:
        return None
    need = [(duration if duration is not None else c.lower_bound * options.lower_bound_factor) for c in good]
    slack = [c.time - (t_ready + n + options.arrival_margin_s) for c, n in zip(good, need)]
    for want in (options.preferred_slack_s, 0.0):
        for c, s in zip(good, slack):
            if s >= want:
                return c
    return good[int(np.argmax(slack))]


class Controller:
    """Runs one episode of the unified control loop; see the module docstring."""

    def __init__(self, scenarios, task: int, planner, estimator=None, frames=None,
                 options: ControlOptions = ControlOptions(),
                 clock: Callable[[], float] = time.perf_counter) -> None:  # fmt: skip
        from dvi.control.truth import target_positions

        self.s, self.i, self.planner, self.est, self.o, self.clock = scenarios, task, planner, estimator, options, clock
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
        # Goal state
        self.goal: Goal | None = None
        self.goal_time = math.inf
        self.arrival = math.inf
        self.last_attempt = -math.inf
        self.last_obstacle_replan = -math.inf
        self.have_plan = False
        self.candidates: list[Candidate] = []
        self.last_candidate: Candidate | None = None
        self.last_need = math.inf  # s, time to reach the last selected candidate that the selection assumed
        # A space-time planner gets the obstacles as they are, with their velocities, and times its own plans.
        self.spacetime = bool(getattr(planner, "spacetime", False))
        self.rng = np.random.default_rng(int(scenarios.seed[task]) if scenarios.seed is not None else 0)
        self.last_threat_check = -math.inf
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

    def planner_obstacles(self, t_start: float, q_start: np.ndarray) -> Obstacles:
        """The obstacles as the planner sees them: at t_start (constant velocity), inflated, swept ahead;
        inflation and sweep spheres that would swallow the start configuration are trimmed."""
        o = self.o
        c0, r0 = self.obstacles_now(t_start)
        if not len(r0):
            return Obstacles.none()
        if self.spacetime:
            return Obstacles(c0, r0, self.obs_v.copy())
        centres, radii, vels = [], [], []
        self.world.set_q(q_start)
        for m in range(len(r0)):
            speed = float(np.linalg.norm(self.obs_v[m]))
            n = 1 + (int(math.ceil(speed * o.sweep_s / o.sweep_step)) if o.sweep_s > 0 else 0)
            for j, s in enumerate(np.linspace(0.0, o.sweep_s, n) if n > 1 else [0.0]):
                c = c0[m] + s * self.obs_v[m]
                d = self.world.point_distance(c, max_distance=r0[m] + o.plan_margin + 0.01)
                r = min(r0[m] + o.plan_margin, d - 0.005)
                if r < r0[m]:
                    if j > 0:
                        continue  # a future position that reaches the start: leave it out
                    r = r0[m]  # the start is (nearly) touching now; the planner must say so
                centres.append(c)
                radii.append(r)
                vels.append(self.obs_v[m])
        return Obstacles(np.array(centres), np.array(radii), np.array(vels))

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

    def path_blocked(self) -> float | None:
        """Time (s) of the first configuration on the rest of the path that hits an obstacle extrapolated to
        when the arm gets there (capped at block_horizon_s ahead); None when clear."""
        if self.motion.path is None or not len(self.obs_r) or self.motion.end <= self.t:
            return None
        # The blend onto the path too: it leaves the planned (checked) line between the arm and the path.
        ts, qs = self.motion.remaining(self.t, self.o.block_resolution)
        n = self.first_contact(ts, qs, margin=self.o.contact_margin, horizon=self.o.block_horizon_s)
        return None if n is None else float(ts[n])

    def blend_free(self, trajectory, t0: float) -> bool:
        """A ruckig blend from absolute time t0 (what `Motion.follow` would switch to) keeps the limits, is
        free of self-collision and clear of the obstacles extrapolated to its instants (every 5 ms, capped
        at block_horizon_s)."""
        bt = np.append(np.arange(0.0, trajectory.duration, 0.005), trajectory.duration)
        qs = np.array([trajectory.at_time(x)[0] for x in bt])
        if not self.itself.configs_free(qs).all():
            return False
        return self.first_contact(t0 + bt, qs, margin=self.o.contact_margin, horizon=self.o.block_horizon_s) is None

    def early_free(self, path: SampledPath, shift: float) -> bool:
        """A timed path run `shift` s (< 0) earlier than planned stays `plan_margin` clear of the obstacles
        where they will be, up to its end (the goal then held until the interception time)."""
        ts, qs = path.remaining(self.t - shift, self.o.block_resolution)
        ts = ts + shift
        if self.flying and math.isfinite(self.goal_time) and self.goal_time > ts[-1]:
            hold = np.arange(ts[-1] + 0.02, self.goal_time + 1e-9, 0.02)
            ts, qs = np.concatenate([ts, hold]), np.vstack([qs, np.repeat(qs[-1:], len(hold), axis=0)])
        return self.first_contact(ts, qs, margin=self.o.plan_margin) is None

    def timed_segment(self, q_start: np.ndarray, t_start: float, q_goal: np.ndarray,
                      hold_until: float) -> tuple[np.ndarray, np.ndarray] | None:  # fmt: skip
        """The straight segment q_start -> q_goal timed from rest at t_start, as (q (K, 7), t (K,) s from
        t_start), when it is free of self-collision and stays `plan_margin` clear of every obstacle where
        that obstacle IS at each instant (constant velocity, as the arm sees it), holding q_goal until
        `hold_until` (s); else None."""
        from dvi.planners.timing import time_parameterize

        if not self.itself.segment_free(q_start, q_goal, 0.01):
            return None
        q, t = time_parameterize(np.vstack([q_start, q_goal]))
        ts, qs = SampledPath(q, t, t_start).remaining(t_start, self.o.block_resolution)
        hold = np.arange(ts[-1], hold_until, 0.05)[1:]
        ts, qs = np.concatenate([ts, hold]), np.vstack([qs, np.repeat(q[-1:], len(hold), axis=0)])
        if self.first_contact(ts, qs, margin=self.o.plan_margin) is not None:
            return None
        return q, t

    # ------------------------------------------------------------------ planning
    def plan_once(self, goal: Goal | None, reason: str, blocked_at: float | None = None,
                  select: Callable | None = None) -> PlanResult | None:  # fmt: skip
        """One timed planning call; the arm moves on meanwhile; switches to the new path if it succeeded.

        `select(q_start, t_start, obstacles) -> Candidate | None` picks the goal inside the timed section
        (its wall time is paid like the planner's) and sets `self.last_candidate`.
        """
        o = self.o
        t_call = self.t
        latency = self.latency()
        if blocked_at is not None and blocked_at <= t_call + latency + o.brake_horizon_s:
            q_start = self.motion.brake(self.arm, t_call)
            t_start = max(t_call, self.motion.end)
        else:
            t_start = t_call + latency
            q_start = np.clip(self.motion.reference(t_start), Q_MIN, Q_MAX)
        w0 = self.clock()
        obstacles = self.planner_obstacles(t_start, q_start)
        cand = None
        if select is not None:
            cand = self.last_candidate = select(q_start, t_start, obstacles)
            goal = None if cand is None else Goal(cand.point, o.goal_tolerance, cand.q, max(0.0, cand.time - t_start))
        elif goal is not None and self.flying and math.isfinite(self.goal_time):
            goal = dataclasses.replace(goal, hold_s=max(0.0, self.goal_time - t_start))
        if cand is not None and cand.plan is not None:
            result = PlanResult(True, *cand.plan, 0.0, 0, str(cand.route))
        else:
            result = self.planner.plan(q_start, goal, obstacles) if goal is not None else None
        wall = max(0.0, self.clock() - w0)
        self.last_attempt = t_call
        if goal is None:  # nothing to plan for: only the selection's time was spent
            self.advance(int(math.ceil(wall / self.dt - 1e-9)))
            return None
        self.walls.append(wall)
        self.advance(int(math.ceil(max(wall, t_start - t_call) / self.dt - 1e-9)))
        ok = bool(result.success) and len(result.q) > 0
        arrival = math.nan
        route = (result.reason or "search") if result is not None else "no result"
        if ok and not (self.caught or self.k >= self.n_max):
            q, t = np.asarray(result.q, float).reshape(-1, 7), np.asarray(result.t, float).reshape(-1)
            keep = np.concatenate([[True], np.diff(t) > 1e-9])  # tolerate repeated time stamps
            path = SampledPath(q[keep], t[keep], t_start, timed=self.spacetime or route == Route.SPACETIME_SEGMENT)
            checks = o.check_blends and len(self.obs_r)
            if self.motion.follow(path, self.arm, self.t, self.blend_free if checks else None,
                                  self.early_free if checks else (lambda p, s: True)):  # fmt: skip
                arrival = path.end
                self.have_plan = True
            else:
                ok, route = False, "every blend onto the new path meets an obstacle"
        elif ok:
            arrival = t_start + float(result.t[-1])
        self.ep.calls.append(PlanCall(t_call, wall * 1e3, reason, ok, np.asarray(goal.point, float), arrival, route,
                                      t_start))  # fmt: skip
        return result if ok else None

    def select_candidate(self, cands: list[Candidate], q_start: np.ndarray, t_start: float, obstacles: Obstacles,
                         duration: float | None = None) -> Candidate | None:  # fmt: skip
        """The interception candidate to plan for (None when no candidate has an IK solution).

        Ranked by class (slack >= preferred_slack_s, slack >= 0, late; slack from the straight-line time
        x lower_bound_factor, or `duration` of a plan already made), then, while a goal is held
        (`spatial_goal`), by the distance to it (a correction, not a new choice), else by the straight-line
        time. With `direct_screen`, the first of the `screen_max` best whose straight segment from q_start
        is free of `obstacles` is taken: the planner then answers with that segment in milliseconds, where
        a detour through the graph is seconds long and useless for an interception.
        """
        o = self.o
        good = [c for c in cands if c.q is not None]
        if not good:
            return None
        if duration is not None:
            need = np.full(len(good), float(duration))
        elif o.ruckig_reach:
            need = self.reach_times(t_start, np.array([c.q for c in good]))
        else:
            need = np.array([c.lower_bound * o.lower_bound_factor for c in good])
        slack = np.array([c.time for c in good]) - (t_start + need + o.arrival_margin_s)
        correcting = o.spatial_goal and self.goal is not None
        want = o.correction_slack_s if correcting else o.preferred_slack_s
        cls = np.where(slack >= want, 0, np.where(slack >= 0.0, 1, 2))
        if correcting:
            second = np.array([np.linalg.norm(c.point - self.goal.point) for c in good])
        else:
            second = np.array([c.lower_bound for c in good])
        second = np.where(cls == 2, -slack, second)  # late ones: the least late first
        order = np.lexsort((second, cls))

        def take(j: int, plan=None, route: str = Route.SPACETIME_SEGMENT) -> Candidate:
            self.last_need = float(need[j])
            return good[int(j)] if plan is None else dataclasses.replace(good[int(j)], plan=plan, route=route)

        if self.spacetime:
            # A candidate the arm cannot reach in time even straight and at once is not worth timing.
            return self.select_spacetime(good, order[cls[order] < 2], order, q_start, t_start, obstacles, take)
        if o.direct_screen:
            radii = np.asarray(obstacles.radii, float).reshape(-1)
            if not len(radii):
                return take(order[0])
            from dvi.world.checker import CollisionChecker

            checker = CollisionChecker(np.asarray(obstacles.centres, float).reshape(-1, 3), radii, world=self.world)
            for j in order[: o.screen_max]:
                if checker.segment_free(q_start, good[j].q, 0.01):
                    return take(j)
            if o.spacetime_screen and len(self.obs_r):
                # Blocked against the obstacles frozen (and swept) at t_start, but a moving obstacle may be
                # gone by the time the arm passes: check the timed segment against where they will be.
                for j in order[: o.screen_max]:
                    timed = self.timed_segment(q_start, t_start, good[j].q, good[j].time)
                    if timed is not None:
                        return take(j, timed)
            if not o.graph_fallback and self.have_plan:
                return None  # keep the current motion; the next frame or obstacle move may free a line
        return take(order[0])

    def select_spacetime(self, good: list[Candidate], order: np.ndarray, ranked: np.ndarray, q_start: np.ndarray,
                         t_start: float, obstacles: Obstacles, take: Callable) -> Candidate | None:  # fmt: skip
        """Selection for a space-time planner: the best-ranked candidate whose straight segment, timed with
        a wait where one helps, arrives in time; else the planner's graph routes for the best
        `graph_candidates`; else (no plan yet) the best candidate, to plan for late."""
        o = self.o

        def in_time(c: Candidate, arrival: float) -> bool:
            return t_start + arrival + o.arrival_margin_s <= c.time

        late = None  # (lateness s, index, plan, route) of the least late plan found
        for j in ranked[: o.screen_max]:
            c = good[j]
            timed = self.planner.straight(q_start, c.q, obstacles, hold_s=c.time - t_start)
            if timed is not None:
                route = Route.DIRECT if timed.waited == 0 else Route.WAIT_DIRECT
                # In the ranking's order (late ones least late first), as the loop does for every planner: a
                # straight segment that is clear at once is taken; one that must wait only if still in time.
                if timed.waited == 0 or in_time(c, timed.arrival):
                    return take(j, timed.trajectory(), route)
                lateness = t_start + timed.arrival - c.time
                if late is None or lateness < late[0]:
                    late = (lateness, j, timed.trajectory(), route)
        for j in order[: o.graph_candidates]:
            c = good[j]
            result = self.planner.plan(q_start, Goal(c.point, o.goal_tolerance, c.q, c.time - t_start), obstacles)
            if result.success:
                if in_time(c, float(result.t[-1])):
                    return take(j, (result.q, result.t), result.reason or Route.SEARCH)
                lateness = t_start + float(result.t[-1]) - c.time
                if late is None or lateness < late[0]:
                    late = (lateness, j, (result.q, result.t), result.reason or Route.SEARCH)
        if self.have_plan:
            return None  # keep the current motion; the next frame or obstacle move may free a way
        if late is not None:
            return take(late[1], late[2], late[3])  # late, but the arm gets as close as it can
        return take(ranked[0]) if len(ranked) else None

    def reach_times(self, t_start: float, targets: np.ndarray) -> np.ndarray:
        """Time (s) from the reference state at t_start (moving) to rest at each of targets (N, 7): the
        jerk-limited time-optimal ruckig time, which `Motion.follow` can achieve on a one-segment plan
        (its blend may join the path at its end), so the arrival after a switch at t_start; the
        rest-to-rest line time x lower_bound_factor where ruckig refuses."""
        q = np.clip(self.motion.reference(t_start), Q_MIN, Q_MAX)
        v = np.clip(self.motion.reference_velocity(t_start), -V_MAX, V_MAX)
        lb = rest_to_rest_time(q, targets) * self.o.lower_bound_factor
        out = lb.copy()
        for n, target in enumerate(targets):
            traj = self.motion._ruckig.to_state(q, v, np.zeros(7), target, np.zeros(7), None)
            if traj is not None:
                out[n] = float(traj.duration)
        return out

    def plan_interception(self, reason: str, blocked_at: float | None = None) -> None:
        """Choose an interception point and plan to it, trying later points when the plan is too slow."""
        o = self.o
        tried: set[float] = set()
        duration: float | None = None
        for _ in range(o.attempts):

            def select(q_start, t_start, obstacles, duration=duration):
                cands = interception_candidates(self.est, t_start, self.t_limit, q_start, o)
                self.candidates = [c for c in cands if c.time not in tried]
                return self.select_candidate(self.candidates, q_start, t_start, obstacles, duration)

            self.last_candidate = None
            result = self.plan_once(None, reason, blocked_at, select=select)
            blocked_at = None
            cand = self.last_candidate
            if self.caught or self.k >= self.n_max or cand is None:
                return
            tried.add(cand.time)
            if result is not None:
                self.goal, self.goal_time = Goal(cand.point, o.goal_tolerance, cand.q), cand.time
                self.arrival = self.ep.calls[-1].arrival
                if self.arrival + o.arrival_margin_s <= cand.time:
                    return
                expected = self.ep.calls[-1].t_start + self.last_need
                if self.arrival <= expected + o.retry_slower_s:
                    return  # as slow as the selection knew: no other point is quicker (it ranked them)
                duration = float(result.t[-1])  # slower than assumed (a detour): a point that duration reaches
            reason = "later interception"

    def closest_approach(self, point: np.ndarray) -> tuple[float, float]:
        """Distance (m) from `point` (3,) to the predicted flight over [now, time limit], and when (s)."""
        taus = np.arange(self.t, self.t_limit, self.o.path_step_s)
        taus = np.append(taus, self.t_limit) if not len(taus) or taus[-1] < self.t_limit - 1e-9 else taus
        pts = np.asarray(self.est.predict(taus), float).reshape(-1, 3)
        if len(pts) == 1:
            return float(np.linalg.norm(pts[0] - point)), float(taus[0])
        a, d = pts[:-1], np.diff(pts, axis=0)
        s = np.clip(np.einsum("ij,ij->i", point - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-18), 0.0, 1.0)
        gap = np.linalg.norm(a + s[:, None] * d - point, axis=1)
        j = int(np.argmin(gap))
        return float(gap[j]), float(taus[j] + s[j] * (taus[j + 1] - taus[j]))

    def replan(self, reason: str, blocked_at: float | None = None) -> None:
        n_calls = len(self.ep.calls)
        if self.flying and not self.est.ready():
            pass  # nothing to plan for yet: only an escape can help
        elif self.flying and (self.goal is None or reason != "obstacle near"):
            self.plan_interception(reason, blocked_at)
        elif self.goal is not None:
            result = self.plan_once(self.goal, reason, blocked_at)
            if result is not None and self.flying:
                self.arrival = self.ep.calls[-1].arrival
        planned = any(c.success for c in self.ep.calls[n_calls:])
        if self.o.evasion and len(self.obs_r) and not planned and not (self.caught or self.k >= self.n_max):
            if self.future_contact(self.o.threat_horizon_s) is not None:
                self.evade(reason)

    def future_contact(self, horizon: float) -> float | None:
        """Time (s) at which the arm, following its reference over the next `horizon` s (the rest of its
        motion, then standing where it ends), first comes within threat_margin of an obstacle; None if never."""
        t = self.t
        ts, qs = self.motion.remaining(t, self.o.block_resolution)
        keep = ts <= t + horizon
        ts, qs = ts[keep], qs[keep]
        t_end = max(t, float(ts[-1]) if len(ts) else t)
        stand = np.arange(t_end + 0.02, t + horizon + 1e-9, 0.02)
        ts = np.concatenate([ts, stand])
        qs = np.vstack([qs, np.repeat(self.motion.final()[None], len(stand), axis=0)])
        n = self.first_contact(ts, qs, margin=self.threat_margins())
        return None if n is None else float(ts[n])

    def threat_margins(self) -> np.ndarray:
        """Per obstacle, the margin (m) a threat is judged by: threat_margin, or less when the arm is already
        closer now (an obstacle that stays where it is beside the arm is no threat)."""
        c, r = self.obstacles_now(self.t)
        gap = (np.linalg.norm(self.spheres.world_centres(self.arm.q[None])[0][:, None] - c[None], axis=-1)
               - self.spheres.radius[:, None]).min(axis=0) - r  # fmt: skip
        return np.clip(gap - 0.002, 0.0, self.o.threat_margin)

    def evade(self, reason: str) -> bool:
        """Move out of the way of an approaching obstacle (`dvi.control.evasion`); the search is timed like a
        planning call and the arm keeps its old motion meanwhile. Returns whether an escape was taken."""
        from dvi.control.evasion import EvasionOptions, find_escape

        o = self.o
        t_call = self.t
        w0 = self.clock()
        c, r = self.obstacles_now(t_call)
        escape = find_escape(self.arm.q, self.arm.v, self.arm.a, t_call, Obstacles(c, r, self.obs_v), self.motion._ruckig,
                             self.itself, self.rng, EvasionOptions(horizon_s=o.threat_horizon_s))  # fmt: skip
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
        self.ep.calls.append(PlanCall(t_call, wall * 1e3, reason, ok, point, arrival, str(Route.EVASION) if ok else
                                      "no clear escape", t_call))  # fmt: skip
        self.last_attempt = t_call
        return ok

    # ------------------------------------------------------------------ loop
    def decide(self) -> tuple[str, float | None] | None:
        """Algorithm 1's test: the reason to replan now (and where the path is blocked), or None to EXECUTE."""
        o, t = self.o, self.t
        if len(self.obs_r) and o.evasion and self.k % o.block_check_every == 0 and t - self.last_attempt >= o.retry_s:
            # Standing (or about to stand) where an obstacle will come: plan again, and evade if that fails.
            # Checked before anything else: the arm must not wait in an obstacle's way for the first estimate.
            if self.motion.end <= t + o.threat_horizon_s and self.future_contact(o.threat_horizon_s) is not None:
                return "obstacle approaching", None
        if self.flying:
            if not self.est.ready():
                return None
            if self.goal is None:
                return ("first estimate", None) if t - self.last_attempt >= o.retry_s else None
            if self.new_frame:
                if o.spatial_goal:
                    # The arm waits on the ball's path: what matters is how far the predicted path now
                    # passes from the goal point (and when), not where the ball is at one fixed time.
                    gap, self.goal_time = self.closest_approach(self.goal.point)
                else:
                    p = np.asarray(self.est.predict(np.array([self.goal_time])), float).reshape(3)
                    gap = float(np.linalg.norm(p - self.goal.point))
                threshold = max(o.lambda_obj, o.lambda_obj_rate * (self.goal_time - t))
                if gap > threshold:
                    return "target moved", None
            if t > self.goal_time + 2 * o.candidate_step_s and t - self.last_attempt >= o.retry_s:
                return "interception missed", None
            if self.arrival + o.arrival_margin_s > self.goal_time and t - self.last_attempt >= o.retry_s:
                return "plan late", None
        elif not self.have_plan:
            return ("start", None) if t - self.last_attempt >= o.retry_s else None
        if self.motion.path is None and self.goal is not None and self.have_plan and t - self.last_attempt >= o.retry_s:
            return "resume after stop", None  # braked for a blocked path and the replan failed
        if len(self.obs_r):
            centres, radii = self.obstacles_now(t)
            if t - self.last_obstacle_replan >= o.obstacle_cooldown_s:
                d_obs = self.fcl.distance(self.arm.q, centres, radii)
                if d_obs < o.lambda_obs:
                    self.last_obstacle_replan = t
                    return "obstacle near", None
            if self.k % o.block_check_every == 0:
                blocked = self.path_blocked()
                if blocked is not None and t - self.last_attempt >= min(o.retry_s, 0.05):
                    return "path blocked", blocked
        return None

    def run(self) -> Episode:
        o = self.o
        if not self.flying:
            self.goal = Goal(np.asarray(self.s.target[self.i], float), o.goal_tolerance)
            q_ik, err = solve_ik(self.arm.q[None], self.goal.point[None], iterations=60)
            if err[0] <= o.ik_tolerance:
                self.goal = Goal(self.goal.point, o.goal_tolerance, q_ik[0])
        self._feed()
        if np.linalg.norm(catch_point(self.arm.q[None])[0] - self._truth[0]) <= self._catch_radius:
            self.caught = True
        while not self.caught and self.k < self.n_max:
            why = self.decide()
            self.new_frame = False
            if why is None:
                self.advance(1)
            else:
                k0 = self.k
                self.replan(*why)
                if self.k == k0:
                    self.advance(1)  # a decision always costs at least one step of simulated time
        self.ep.t = np.arange(len(self.Q)) * self.dt
        self.ep.q = np.array(self.Q)
        self.ep.caught = self.caught
        self.ep.blends = self.motion.blend_count
        self.ep.clipped_steps = self.arm.clipped_steps
        return self.ep


def run_episode(scenarios, task: int, planner, estimator=None, frames=None,
                options: ControlOptions = ControlOptions(),
                clock: Callable[[], float] = time.perf_counter) -> Episode:  # fmt: skip
    """Simulate task `task` under the unified control loop with `planner` (and, for a flying task,
    `estimator` fed with `frames`); returns the executed t, q at every step and the planning calls."""
    return Controller(scenarios, task, planner, estimator, frames, options, clock).run()
