"""Benchmark tasks (`dvi.scenarios/1`): static targets and thrown balls among sphere obstacles.

Every task comes with a *witness*: a joint-space motion that solves it (piecewise straight
segments, each timed by a synchronised trapezoid at the datasheet speed and acceleration
limits), checked against the task before the task is kept, so no task is impossible by
construction.

- Static task: a reachable target; the witness is a collision-free IK solution reached from
  `start_q` well inside `static_time_limit`.
- Flying task: a hand-like throw (release 2-4 m away at hand height, 3-6 m/s) aimed through a
  point of the catch region (`workspace.in_reach`) reached `flight_time` after release. The
  time limit is when the ball leaves the catch region. The witness waits `reaction_time` after
  the first camera frame that sees the ball, then moves to an IK solution of a point of the ball
  path and arrives before the ball does.
- Obstacles: 1-3 spheres placed near the straight line from the start catch point to the
  target / catch point (where they get in the way), some moving at constant velocity; each is
  kept only if, at every sampled instant of the task, it stays clear of the start pose (while
  the robot waits), the goal pose, the ball's whole path, and the witness motion.

Robot-obstacle checks keep a `clearance` margin, by the conservative sphere model where it
suffices and by pybullet's exact mesh distance where it does not; `check_witness(...,
exact=True)` re-checks a witness with meshes every 5 ms, for the tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dvi.data.camera import look_at
from dvi.data.schema import Scenarios
from dvi.errors import InputError
from dvi.tasks.config import TARGET_HI, TARGET_LO, ScenarioConfig
from dvi.tracking.flight import Flight, shoot
from dvi.world import timing
from dvi.world.clearance import clearance as mesh_clearance
from dvi.world.clearance import sphere_bound
from dvi.world.ik import solve_ik
from dvi.world.kinematics import catch_point
from dvi.world.limits import A_MAX, Q_MAX, Q_MIN, Q_READY, V_MAX, within_limits
from dvi.world.obstacles import Obstacles
from dvi.world.panda import shared_world
from dvi.world.paths import densify
from dvi.world.spheres import panda_spheres
from dvi.world.workspace import crossing, in_reach

CHECK_DT = 0.01  # s between the instants at which a witness is checked
DENSE_STEP = 0.05  # rad between the configurations of a witness checked for self-collision
FLIGHT_HORIZON = 2.5  # s of flight simulated to find the catch window


# --------------------------------------------------------------------------- timing of joint-space moves


def move_time(q_a: np.ndarray, q_b: np.ndarray) -> float:
    """Shortest time (s) of a straight joint-space move q_a -> q_b, rest to rest, under V_MAX and A_MAX
    themselves (feasibility is defined by the datasheet; the arm's plans keep `LIMIT_SAFETY` below it)."""
    return timing.move_time(q_a, q_b, V_MAX, A_MAX)


def _profile(tau: np.ndarray, q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """Positions (T, 7) of the timed straight move at times tau (T,) since its start (clipped to [0, T])."""
    return timing.straight_at(tau, q_a, q_b, V_MAX, A_MAX)


@dataclass(frozen=True)
class Witness:
    """A motion that solves a task: rest at `q[j]` from `t[j]`, then move straight to `q[j+1]`.

    `t` (K,) are departure times; each move takes `move_time`; after the last waypoint the arm
    stays. `t_catch` (s) is when the catch point meets the ball / target.
    """

    q: np.ndarray  # (K, 7) rad
    t: np.ndarray  # (K,) s
    t_catch: float

    def arrival(self) -> float:
        t = self.t[0]
        for j in range(1, len(self.q)):
            t = max(t, self.t[j - 1]) + move_time(self.q[j - 1], self.q[j])
        return float(t)

    def at(self, times: np.ndarray) -> np.ndarray:
        """Joint positions (T, 7) at absolute times (T,) s."""
        times = np.asarray(times, dtype=float)
        out = np.broadcast_to(self.q[0], (len(times), 7)).copy()
        start = self.t[0]
        for j in range(1, len(self.q)):
            start = max(start, self.t[j - 1])
            dur = move_time(self.q[j - 1], self.q[j])
            sel = times >= start
            out[sel] = _profile(times[sel] - start, self.q[j - 1], self.q[j])
            start += dur
        return out


# --------------------------------------------------------------------------- checks


def _self_free(qs: np.ndarray) -> bool:
    world = shared_world()
    for q in np.atleast_2d(qs):
        world.set_q(q)
        if world.self_collides():
            return False
    return True


def obstacle_clearance(
    q: np.ndarray,
    times: np.ndarray,
    p0: np.ndarray,
    v: np.ndarray,
    r: np.ndarray,
    sphere_centres: np.ndarray | None = None,
) -> np.ndarray:
    """Sphere-model lower bound of the robot-obstacle distance (T,) m: robot at q (T, 7) at times (T,).

    `sphere_centres` (T, S, 3), the model's world centres at q, may be passed to save recomputing them.
    """
    if len(r) == 0:
        return np.full(len(times), np.inf)
    return sphere_bound(q, Obstacles(p0, r, v).centres_at(times), r, sphere_centres).min(axis=1)


def robot_clearance(
    q: np.ndarray,
    times: np.ndarray,
    p0: np.ndarray,
    v: np.ndarray,
    r: np.ndarray,
    need: float,
    sphere_centres: np.ndarray | None = None,
) -> float:
    """Smallest robot-obstacle distance (m) over times (T,) with the robot at q (T, 7), as far as `need`:
    exact on the meshes wherever it is below `need` (`dvi.world.clearance`)."""
    if len(r) == 0:
        return np.inf
    return mesh_clearance(
        q, Obstacles(p0, r, v).centres_at(times), r, need, sphere_centres=sphere_centres, stop_below_need=True
    ).distance


def check_witness(
    sc: Scenarios, i: int, w: Witness, exact: bool = False, clearance: float = 0.0, obstacles: bool = True
) -> list[str]:
    """Problems (empty = none) of witness `w` for task i, checked at `CHECK_DT` (exact: 5 ms, pybullet meshes).

    Checks: joint limits, joint speeds (finite differences), arrival and catch within the time
    limit, the catch point within half the catch radius of the ball / target at t_catch,
    no self-collision, and (with `obstacles`) no obstacle contact (sphere model >= clearance, or exact mesh
    distance > 0) at every sampled instant from 0 to the time limit.
    """
    problems = []
    limit = float(sc.time_limit[i])
    dt = 0.005 if exact else CHECK_DT
    times = np.arange(0.0, limit + 1e-9, dt)
    q = w.at(times)
    if not within_limits(w.q).all():
        problems.append("a waypoint is outside the joint limits")
    speed = np.abs(np.diff(q, axis=0)) / dt
    if (speed > V_MAX * (1 + 1e-6)).any():
        problems.append(f"joint speed {speed.max():.3f} rad/s exceeds the limit")
    if not w.arrival() <= w.t_catch + 1e-9 or not w.t_catch <= limit + 1e-9:
        problems.append(f"arrives at {w.arrival():.3f} s, catch at {w.t_catch:.3f} s, limit {limit:.3f} s")
    q_catch = w.at(np.array([w.t_catch]))
    if int(sc.kind[i]) == 1:
        goal = Flight(sc.ball_p0[i], sc.ball_v0[i], sc.gravity, sc.ball_drag, horizon=limit + 0.1).state(
            np.array([w.t_catch])
        )[0][0]
    else:
        goal = sc.target[i]
    miss = float(np.linalg.norm(catch_point(q_catch)[0] - goal))
    if miss > 0.5 * float(sc.catch_radius):
        problems.append(f"catch point misses the goal by {miss * 1000:.1f} mm")
    if not _self_free(densify(w.at(np.append(times[::10], times[-1])), DENSE_STEP)):
        problems.append("the motion self-collides")
    spheres = sc.obstacles(i)
    if len(spheres) and obstacles:
        if exact:
            worst = mesh_clearance(q, spheres.centres_at(times), spheres.radii).distance
            if worst <= 0:
                problems.append(f"the robot touches an obstacle (mesh distance {worst * 1000:.1f} mm)")
        else:
            worst = robot_clearance(q, times, spheres.centres, spheres.velocities, spheres.radii, clearance)
            if worst < clearance:
                problems.append(f"robot-obstacle clearance {worst * 1000:.1f} mm < {clearance * 1000:.0f} mm")
    return problems


# --------------------------------------------------------------------------- generation


def _ik(rng: np.random.Generator, start_q: np.ndarray, points: np.ndarray, extra_seeds: int = 2):
    """IK solutions of every point from several seeds: (q (P*S, 7), point index (P*S,)) with error < 1 mm."""
    seeds = [start_q, Q_READY]
    for _ in range(extra_seeds):
        seeds.append(np.clip(Q_READY + rng.normal(0, 0.4, 7), Q_MIN + 0.05, Q_MAX - 0.05))
    seeds = np.asarray(seeds)
    q0 = np.repeat(seeds[None], len(points), axis=0)  # (P, S, 7)
    az = np.arctan2(points[:, 1], points[:, 0])
    q0[:, 2:, 0] = az[:, None]  # random seeds face the point
    q0 = q0.reshape(-1, 7)
    idx = np.repeat(np.arange(len(points)), len(seeds))
    q, err = solve_ik(q0, points[idx], iterations=60)
    ok = (err < 1e-3) & within_limits(q)
    return q[ok], idx[ok]


def _place_obstacle(rng, cfg: ScenarioConfig, a: np.ndarray, b: np.ndarray, t_mid: float):
    """One obstacle near the segment a -> b: (p0 (3,), v (3,), r)."""
    r = rng.uniform(*cfg.obstacle_radius)
    s = rng.uniform(0.2, 0.8)
    d = b - a
    n = rng.normal(size=3)
    n -= n @ d / max(d @ d, 1e-12) * d
    n /= max(np.linalg.norm(n), 1e-12)
    place = a + s * d + n * rng.uniform(0.0, cfg.obstacle_offset)
    v = np.zeros(3)
    if rng.random() < cfg.moving_fraction:
        u = rng.normal(size=3)
        v = u / np.linalg.norm(u) * rng.uniform(*cfg.obstacle_speed)
    return place - t_mid * v, v, r  # it passes `place` at t_mid


@dataclass
class _Task:
    kind: int
    start_q: np.ndarray
    target: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    ball_p0: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    ball_v0: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    obstacles: list = field(default_factory=list)  # (p0, v, r)
    time_limit: float = np.nan
    witness: Witness | None = None


def _start_q(rng, cfg: ScenarioConfig) -> np.ndarray:
    for _ in range(100):
        q = np.clip(Q_READY + rng.normal(0, cfg.start_noise, 7), Q_MIN + 0.05, Q_MAX - 0.05)
        if _self_free(q):
            return q
    return Q_READY.copy()


#: deg: a throw released farther than this from the +x axis, seen from the base, comes from the side (the
#: generator's front throws leave within `throw_azimuth_deg` of it, its side throws at `side_azimuth_deg`).
SIDE_FROM_DEG = 45.0


def throw_directions(scenarios) -> np.ndarray:
    """(N,) str per task: 'front' or 'side' for a throw, by its release point's azimuth about the base
    (`SIDE_FROM_DEG`); '' for a static task."""
    p0 = np.asarray(scenarios.ball_p0, float).reshape(-1, 3)
    azimuth = np.degrees(np.abs(np.arctan2(p0[:, 1], p0[:, 0])))
    side = np.where(azimuth > SIDE_FROM_DEG, "side", "front")
    return np.where(np.asarray(scenarios.kind) == 1, side, "")


def _sample_point(rng) -> np.ndarray:
    while True:
        p = TARGET_LO + (TARGET_HI - TARGET_LO) * rng.random(3)
        if in_reach(p):
            return p


def _throw(rng, cfg: ScenarioConfig):
    """(p0, v0, flight, times (T,), path (T, 3), t_in, t_out) of a throw through the catch region."""
    for _ in range(100):
        aim = _sample_point(rng)
        t_hit = rng.uniform(*cfg.flight_time)
        dist = rng.uniform(*cfg.throw_distance)
        if cfg.side_fraction > 0 and rng.random() < cfg.side_fraction:
            az = np.radians(rng.choice([-1.0, 1.0]) * rng.uniform(*cfg.side_azimuth_deg))
        else:
            az = np.radians(rng.uniform(-cfg.throw_azimuth_deg, cfg.throw_azimuth_deg))
        p0 = np.array([dist * np.cos(az), dist * np.sin(az), rng.uniform(*cfg.release_height)])
        v0 = shoot(p0, aim, t_hit, cfg.gravity, cfg.ball_drag)
        speed = np.linalg.norm(v0)
        if not cfg.ball_speed[0] <= speed <= cfg.ball_speed[1]:
            continue
        flight = Flight(p0, v0, cfg.gravity, cfg.ball_drag, horizon=FLIGHT_HORIZON)
        times = np.arange(0.0, FLIGHT_HORIZON, CHECK_DT)
        path = flight.state(times)[0]
        window = crossing(times, path)
        if window is None or window[1] - window[0] < 0.05:
            continue
        return p0, v0, flight, times, path, window[0], window[1]
    return None


def _witness_candidates(rng, cfg, task: _Task, points: np.ndarray, catch_times: np.ndarray, depart: float):
    """Witnesses (sorted, best first) straight from start_q to IK solutions of points reached by catch_times."""
    q, idx = _ik(rng, task.start_q, points)
    out = []
    for qi, j in zip(q, idx):
        arrive = depart + move_time(task.start_q, qi)
        slack = catch_times[j] - arrive
        if slack >= 0:
            out.append((slack, qi, j))
    out.sort(key=lambda c: -c[0])
    return [
        (
            Witness(np.stack([task.start_q, task.start_q, qi]), np.array([0.0, depart, depart]), float(catch_times[j])),
            qi,
        )
        for _, qi, j in out
    ]


def _obstacle_clear_of_goal(cfg, task: _Task, p0, v, r, times, ball_path) -> bool:
    """An obstacle stays above z = 0.05 m and clear of the ball's whole path / the static target."""
    centres = p0[None] + times[:, None] * v[None]  # (T, 3)
    if (centres[:, 2] < 0.05).any():
        return False
    if ball_path is not None:  # clear of every point of the path, at every instant
        d = np.linalg.norm(centres[::5, None, :] - ball_path[None], axis=-1)
        return bool(d.min() >= cfg.ball_radius + r + cfg.clearance)
    return bool(np.linalg.norm(centres - task.target, axis=1).min() >= r + cfg.catch_radius + cfg.clearance)


class _Motion:
    """A witness sampled at the check instants, with its sphere centres, for fast obstacle tests."""

    def __init__(self, w: Witness, times: np.ndarray) -> None:
        self.witness, self.times = w, times
        self.q = w.at(times)
        self.centres = panda_spheres().world_centres(self.q)

    def clear(self, p0, v, r, need: float) -> bool:
        """The obstacle keeps `need` m from the motion (which ends at, and holds, the goal pose) throughout."""
        return bool(robot_clearance(self.q, self.times, p0[None], v[None], np.array([r]), need, self.centres) >= need)


def _throw_task(rng, cfg: ScenarioConfig, task: _Task):
    """Give `task` a throw and its time limit: (witness candidates, ball path up to the limit (T, 3)), or None."""
    throw = _throw(rng, cfg)
    if throw is None:
        return None
    task.ball_p0, task.ball_v0, flight, ftimes, path, t_in, t_out = throw
    task.time_limit = t_out
    # The estimator can first act `reaction_time` after the camera first sees the ball (a side throw may start
    # outside its view): the witness departs then.
    frames = np.arange(0.0, t_out + 1e-9, 1.0 / cfg.camera_rate)
    seen = cfg.camera().first_seen(frames, flight.state(frames)[0])
    if seen is None:
        return None
    depart = cfg.reaction_time + seen
    sel = (ftimes >= t_in) & (ftimes <= t_out) & (ftimes >= depart)
    sel &= (np.arange(len(ftimes)) % 2 == 0) | (ftimes == t_out)  # every 20 ms
    cands = _witness_candidates(rng, cfg, task, path[sel], ftimes[sel], depart)
    return cands, path[ftimes <= t_out]


def _task_goal(rng, cfg: ScenarioConfig, task: _Task):
    """Give `task` its throw or static target and time limit: (witness candidates, ball path (T, 3) or None)."""
    if task.kind == 1:
        return _throw_task(rng, cfg, task)
    task.target = _sample_point(rng)
    task.time_limit = cfg.static_time_limit
    cands = _witness_candidates(rng, cfg, task, task.target[None], np.array([cfg.static_time_limit]), 0.0)
    # a static catch happens on arrival
    return [(Witness(w.q, w.t, w.arrival()), qi) for w, qi in cands], None


def _attempts(rng, cfg: ScenarioConfig, kind: int):
    """Up to `max_tries` fresh attempts at a task: (task with its start, goal candidates, ball path) each."""
    for _ in range(cfg.max_tries):
        task = _Task(kind=kind, start_q=_start_q(rng, cfg))
        goal = _task_goal(rng, cfg, task)
        if goal is not None:
            yield task, *goal


def _generate_task(rng, cfg: ScenarioConfig, kind: int) -> _Task:
    n_obs = int(rng.integers(cfg.obstacles[0], cfg.obstacles[1] + 1))
    for task, cands, ball_path in _attempts(rng, cfg, kind):
        times = np.arange(0.0, task.time_limit + 1e-9, CHECK_DT)
        active = [_Motion(w, times) for w, _ in cands[:12] if _self_free(densify(w.q[1:], DENSE_STEP))][:6]
        if not active:
            continue
        a = catch_point(task.start_q[None])[0]
        for _ in range(25 * max(n_obs, 1)):
            if len(task.obstacles) >= n_obs:
                break
            w0 = active[0].witness
            b = catch_point(w0.q[-1][None])[0]
            p0, v, r = _place_obstacle(rng, cfg, a, b, 0.5 * (w0.t[-1] + w0.arrival()))
            if not _obstacle_clear_of_goal(cfg, task, p0, v, r, times, ball_path):
                continue
            keep = [m for m in active if m.clear(p0, v, r, cfg.clearance)]
            if keep:  # some witness still solves the task with this obstacle too
                active = keep
                task.obstacles.append((p0, v, r))
        if len(task.obstacles) < n_obs:
            continue
        task.witness = active[0].witness
        return task
    raise InputError(
        f"could not generate a solvable {'flying' if kind else 'static'} task in {cfg.max_tries} tries; "
        "loosen the difficulty options (fewer obstacles, wider flight time or ball speed range)"
    )


#: Links a blocking obstacle is aimed at: panda_link4 .. panda_link7 and the hand (pybullet indices).
BLOCKED_LINKS = (3, 4, 5, 6, 8)
#: s the goal configuration must stay clear after a static target is reached.
GOAL_CLEAR_S = 0.2


def _crossing_obstacle(rng, cfg: ScenarioConfig, q_a: np.ndarray, q_b: np.ndarray, depart: float):
    """An obstacle (p0, v, r) that crosses the straight rest-to-rest motion q_a -> q_b (departing at `depart`)
    at a random fraction of the way, at the instant the arm passes there, centred on a sphere of a random
    link from link 4 to the hand; it moves at a speed drawn from `obstacle_speed` in a random direction."""
    total = move_time(q_a, q_b)
    tau = np.linspace(0.0, total, 401)
    d = q_b - q_a
    s = (_profile(tau, q_a, q_b) - q_a) @ d / max(d @ d, 1e-18)
    f = rng.uniform(*cfg.blocked_fraction)
    t_cross = depart + float(tau[min(int(np.searchsorted(s, f)), len(tau) - 1)])
    model = panda_spheres()
    link = int(rng.choice(BLOCKED_LINKS))
    k = int(rng.choice(np.flatnonzero(model.link == link)))
    aim = model.world_centres((q_a + f * d)[None])[0, k]
    u = rng.normal(size=3)
    v = u / np.linalg.norm(u) * rng.uniform(max(cfg.obstacle_speed[0], 1e-3), max(cfg.obstacle_speed[1], 1e-3))
    return aim - t_cross * v, v, rng.uniform(*cfg.obstacle_radius)


def _pose_clear(q: np.ndarray, t0: float, t1: float, p0, v, r, need: float) -> bool:
    """Configuration q (7,) stays `need` m clear of the obstacle over [t0, t1] s (sphere bound, then meshes)."""
    times = np.arange(t0, t1 + 1e-9, CHECK_DT)
    if not len(times):
        return True
    qs = np.repeat(np.asarray(q, float)[None], len(times), axis=0)
    return bool(robot_clearance(qs, times, p0[None], v[None], np.array([r]), need) >= need)


def _generate_blocking_task(rng, cfg: ScenarioConfig, kind: int) -> _Task:
    """A task whose straight motion is blocked (see `ScenarioConfig.blocking` and docs/evaluation.md).

    Feasible by construction: every obstacle stays clear of the start configuration throughout the task (an
    arm that has not moved is never hit), of the goal configuration from the straight motion's arrival to the catch
    (+ GOAL_CLEAR_S for a static target), of the ball's whole path and of the floor; the throw is catchable
    by that straight motion (timed within the speed and acceleration limits, starting `reaction_time` after the
    camera first sees the ball) when the obstacles are ignored. The witness is that obstacle-blind motion.
    """
    n_obs = int(rng.integers(max(1, cfg.obstacles[0]), cfg.obstacles[1] + 1))
    for task, cands, ball_path in _attempts(rng, cfg, kind):
        cands = [c for c in cands[:12] if _self_free(densify(c[0].q[1:], DENSE_STEP))]
        if not cands:
            continue
        witness, q_goal = cands[int(rng.integers(len(cands)))]
        depart = float(witness.t[1])  # when the arm may first move (see `_throw_task`)
        arrival = witness.arrival()
        goal_until = witness.t_catch if kind == 1 else min(arrival + GOAL_CLEAR_S, task.time_limit)
        times = np.arange(0.0, task.time_limit + 1e-9, CHECK_DT)
        a = catch_point(task.start_q[None])[0]
        b = catch_point(q_goal[None])[0]

        def feasible(
            p0, v, r, task=task, times=times, q_goal=q_goal, arrival=arrival, goal_until=goal_until, ball_path=ball_path
        ) -> bool:
            return (
                _obstacle_clear_of_goal(cfg, task, p0, v, r, times, ball_path)
                and _pose_clear(task.start_q, 0.0, task.time_limit, p0, v, r, cfg.clearance)
                and _pose_clear(q_goal, arrival, goal_until, p0, v, r, cfg.clearance)
            )

        for _ in range(25):
            p0, v, r = _crossing_obstacle(rng, cfg, task.start_q, q_goal, depart)
            if feasible(p0, v, r):
                task.obstacles.append((p0, v, r))
                break
        if not task.obstacles:
            continue
        for _ in range(25 * n_obs):
            if len(task.obstacles) >= n_obs:
                break
            p0, v, r = _place_obstacle(rng, cfg, a, b, rng.uniform(depart, arrival))
            if feasible(p0, v, r):
                task.obstacles.append((p0, v, r))
        if len(task.obstacles) < n_obs:
            continue
        task.witness = witness
        return task
    raise InputError(
        f"could not generate a {'flying' if kind else 'static'} blocking task in {cfg.max_tries} tries; "
        "loosen the difficulty options (fewer obstacles, wider flight time or ball speed range)"
    )


def _scenarios(cfg: ScenarioConfig, tasks: list[_Task], seeds: np.ndarray) -> Scenarios:
    s, m = len(tasks), max(1, cfg.obstacles[1])
    obs_p0, obs_v = np.zeros((s, m, 3)), np.zeros((s, m, 3))
    obs_r = np.full((s, m), np.nan)
    for i, t in enumerate(tasks):
        for j, (p0, v, r) in enumerate(t.obstacles):
            obs_p0[i, j], obs_v[i, j], obs_r[i, j] = p0, v, r
    return Scenarios(
        kind=np.array([t.kind for t in tasks], dtype=np.int8),
        start_q=np.array([t.start_q for t in tasks]),
        target=np.array([t.target for t in tasks]),
        ball_p0=np.array([t.ball_p0 for t in tasks]),
        ball_v0=np.array([t.ball_v0 for t in tasks]),
        obstacle_p0=obs_p0,
        obstacle_v=obs_v,
        obstacle_radius=obs_r,
        time_limit=np.array([t.time_limit for t in tasks]),
        seed=seeds,
        gravity=float(cfg.gravity),
        ball_radius=float(cfg.ball_radius),
        ball_drag=float(cfg.ball_drag),
        catch_radius=float(cfg.catch_radius),
        camera_pose=look_at(cfg.camera_eye, cfg.camera_look_at),
        camera_intrinsics=np.asarray(cfg.camera_intrinsics, dtype=float),
        camera_resolution=np.asarray(cfg.camera_resolution, dtype=np.int64),
        camera_rate=float(cfg.camera_rate),
        camera_latency=float(cfg.camera_latency),
        pixel_noise=float(cfg.pixel_noise),
        depth_noise=np.asarray(cfg.depth_noise, dtype=float),
    )


def generate_with_witnesses(cfg: ScenarioConfig, progress=None) -> tuple[Scenarios, list[Witness]]:
    """The tasks of `cfg` and one checked witness motion per task. Task i is seeded by (seed, i)."""
    root = np.random.default_rng(np.random.SeedSequence([cfg.seed, 0]))
    if cfg.kind == "mixed":
        kinds = root.permutation(np.array([0] * (cfg.count // 2) + [1] * (cfg.count - cfg.count // 2)))
    else:
        kinds = np.full(cfg.count, 1 if cfg.kind == "flying" else 0)
    tasks, seeds = [], np.empty(cfg.count, dtype=np.int64)
    for i in range(cfg.count):
        ss = np.random.SeedSequence([cfg.seed, 1, i])
        seeds[i] = int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))
        make = _generate_blocking_task if cfg.blocking else _generate_task
        tasks.append(make(np.random.default_rng(ss), cfg, int(kinds[i])))
        if progress:
            progress(1)
    sc = _scenarios(cfg, tasks, seeds)
    witnesses = [t.witness for t in tasks]
    for i, w in enumerate(witnesses):  # the final check, on the file's own numbers
        problems = check_witness(sc, i, w, clearance=cfg.clearance * 0.5, obstacles=not cfg.blocking)
        if problems:
            raise AssertionError(f"task {i}: generated witness fails its check: {'; '.join(problems)}")
    return sc, witnesses


def generate(cfg: ScenarioConfig, progress=None) -> Scenarios:
    """`cfg.count` tasks, each solvable by a checked witness motion (see the module docstring)."""
    return generate_with_witnesses(cfg, progress)[0]
