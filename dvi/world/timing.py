"""Time-parameterisation of joint-space paths within the datasheet speed and acceleration limits.

The one home of motion timing: the synchronised rest-to-rest trapezoid of a straight move
(`segment_profiles`, `trapezoid_s`, `move_time`, `straight_at`), the per-joint lower bound of any
rest-to-rest move (`reach_time_bound`), dense sampling of a timed path, and the one ruckig set-up
(`make_ruckig`, `ruckig_trajectory`) that the via-point blends here and the arm's blends use.
Every function takes the speed and acceleration limits it must keep; the defaults are the
datasheet limits less `LIMIT_SAFETY` (what planned motions use). The task generator defines
feasibility with the datasheet limits themselves, and the lower bound uses them too.

A path (K, 7) of waypoints joined by straight joint-space segments becomes a densely
sampled trajectory that starts and ends at rest. Each segment is run rest-to-rest with a
synchronised trapezoidal profile in its path parameter s in [0, 1]: every joint moves on
the straight line q0 + s (q1 - q0), so the trajectory never leaves the segments the
planner validated, and the limiting joint sets the segment's duration (time-optimal for a
straight line that must stop at its ends).

Samples are exact positions of the profile at times no more than `dt` apart (corners are
sampled exactly), so finite differences of the result never exceed the limits: a divided
difference is a weighted average of the true derivative.

Stopping at every corner is safe but slow. Given a `CollisionChecker`, the arm instead
passes the interior waypoints at a heuristic via velocity (per joint: the smaller of the
two adjacent straight-line cruise speeds when both segments move the joint the same way,
else zero; the classic via-point rule of Biagiotti & Melchiorri) with one time-optimal,
jerk-limited ruckig profile per segment. Such a trajectory leaves the straight segments
near the corners, so it is sampled every `dt` and checked against the meshes at
<= 0.01 rad; if any sample fails, or ruckig refuses, the corner-stopping version is used.
"""

from __future__ import annotations

import numba
import numpy as np

from dvi.world.limits import A_MAX, A_SAFE, J_MAX, Q_MAX, Q_MIN, V_MAX, V_SAFE


def _dedupe(path: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """Drop consecutive waypoints that coincide (zero-length segments)."""
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.abs(np.diff(path, axis=0)).max(axis=1) > eps
    return path[keep]


def segment_profiles(
    path: np.ndarray, v_max: np.ndarray = V_SAFE, a_max: np.ndarray = A_SAFE
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per segment of a (K, 7) path: peak path speed vs (1/s), path acceleration as (1/s^2), duration (s).

    Path speed/acceleration are in units of the segment's parameter s in [0, 1]: all joints follow one
    trapezoid, scaled so that the most limited joint meets its limit.
    """
    return _profiles(np.abs(np.diff(path, axis=0)), v_max, a_max)


def _profiles(d: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`segment_profiles` of straight moves whose joints travel d (N, 7) rad."""
    with np.errstate(divide="ignore", invalid="ignore"):
        vs = np.min(np.where(d > 0, v_max / d, np.inf), axis=1)
        acc = np.min(np.where(d > 0, a_max / d, np.inf), axis=1)
    tri = np.sqrt(acc) < vs  # peak speed of a triangle profile sqrt(acc) (reached at s = 1/2) is below vs
    vs = np.where(tri, np.sqrt(acc), vs)
    duration = np.where(tri, 2.0 / np.sqrt(acc), 1.0 / vs + vs / acc)
    return vs, acc, duration


def move_profiles(
    q_a: np.ndarray, q_b: np.ndarray, v_max: np.ndarray = V_SAFE, a_max: np.ndarray = A_SAFE
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`segment_profiles` of the straight moves from q_a (7,) to each of q_b (N, 7) rad: (N,) each."""
    d = np.abs(np.atleast_2d(np.asarray(q_b, float)) - np.asarray(q_a, float).reshape(1, 7))
    vs, acc, duration = np.zeros(len(d)), np.zeros(len(d)), np.zeros(len(d))
    moves = d.max(axis=1, initial=0.0) > 0  # a move of no length has no profile (and takes no time)
    if moves.any():
        vs[moves], acc[moves], duration[moves] = _profiles(d[moves], v_max, a_max)
    return vs, acc, duration


def trapezoid_s(tau: np.ndarray, vs: np.ndarray, acc: np.ndarray, duration: np.ndarray) -> np.ndarray:
    """Trapezoid position s(tau) in [0, 1] at local times tau (s) for per-sample profile parameters."""
    arrays = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (tau, vs, acc, duration)))
    flat = [np.ascontiguousarray(x).reshape(-1) for x in arrays]
    return _trapezoid_each(*flat).reshape(arrays[0].shape)


@numba.njit(cache=True)
def _trapezoid_at(tau, vs, acc, duration):
    """s(tau) of one trapezoid: the one formula behind `trapezoid_s` and `trapezoid_samples`."""
    ta = vs / acc  # acceleration phase length
    if tau < ta:
        x = 0.5 * acc * tau * tau
    elif tau <= duration - ta:
        x = 0.5 * vs * ta + vs * (tau - ta)
    else:
        rem = max(duration - tau, 0.0)
        x = 1.0 - 0.5 * acc * rem * rem
    return min(max(x, 0.0), 1.0)


@numba.njit(cache=True)
def _trapezoid_each(tau, vs, acc, duration):
    out = np.empty(tau.shape[0])
    for i in range(tau.shape[0]):
        out[i] = _trapezoid_at(tau[i], vs[i], acc[i], duration[i])
    return out


def move_time(q_a: np.ndarray, q_b: np.ndarray, v_max: np.ndarray = V_SAFE, a_max: np.ndarray = A_SAFE) -> float:
    """Duration (s) of the straight rest-to-rest move q_a -> q_b (7,) rad on the synchronised trapezoid."""
    path = np.vstack([np.asarray(q_a, float).reshape(7), np.asarray(q_b, float).reshape(7)])
    if not np.abs(path[1] - path[0]).any():
        return 0.0
    return float(segment_profiles(path, v_max, a_max)[2][0])


def move_times(q_a: np.ndarray, q_b: np.ndarray, v_max: np.ndarray = V_SAFE, a_max: np.ndarray = A_SAFE) -> np.ndarray:
    """`move_time` from q_a (7,) to each of q_b (N, 7) rad: (N,) s (0 where q_b is q_a)."""
    return move_profiles(q_a, q_b, v_max, a_max)[2]


def straight_at(
    tau: np.ndarray, q_a: np.ndarray, q_b: np.ndarray, v_max: np.ndarray = V_SAFE, a_max: np.ndarray = A_SAFE
) -> np.ndarray:
    """Positions (T, 7) rad of the straight rest-to-rest move q_a -> q_b at local times tau (T,) s
    (clipped to the move: before it the arm is at q_a, after it at q_b)."""
    q_a, q_b = np.asarray(q_a, float).reshape(7), np.asarray(q_b, float).reshape(7)
    tau = np.asarray(tau, float).reshape(-1)
    if not np.abs(q_b - q_a).any():
        return np.broadcast_to(q_a, (len(tau), 7)).copy()
    vs, acc, duration = (np.full_like(tau, x[0]) for x in segment_profiles(np.vstack([q_a, q_b]), v_max, a_max))
    s = trapezoid_s(np.clip(tau, 0.0, duration), vs, acc, duration)
    return q_a + s[:, None] * (q_b - q_a)


def reach_time_bound(
    q0: np.ndarray, q1: np.ndarray, v_max: np.ndarray = V_MAX, a_max: np.ndarray = A_MAX
) -> np.ndarray:
    """Lower bound (N,) s of any rest-to-rest motion from q0 (7,) to each of q1 (N, 7): the slowest joint
    moving alone on its own time-optimal trapezoid (the straight move is never faster)."""
    d = np.abs(np.atleast_2d(q1) - np.asarray(q0)[None])
    tri = d < v_max**2 / a_max
    per_joint = np.where(tri, 2.0 * np.sqrt(d / a_max), d / v_max + v_max / a_max)
    return per_joint.max(axis=1)


def make_ruckig(v_max: np.ndarray = V_SAFE, a_max: np.ndarray = A_SAFE, position_limits: bool = True):
    """A 7-DoF ruckig generator and its input, set to the speed, acceleration and jerk limits, and to the joint
    position limits unless `position_limits` is False (the arm's own blends: the arm brakes at them itself)."""
    from ruckig import InputParameter, Ruckig

    otg, inp = Ruckig(7), InputParameter(7)
    inp.max_velocity = np.asarray(v_max, float).tolist()
    inp.max_acceleration = np.asarray(a_max, float).tolist()
    inp.max_jerk = J_MAX.tolist()
    if position_limits:
        inp.min_position, inp.max_position = Q_MIN.tolist(), Q_MAX.tolist()
    return otg, inp


def ruckig_trajectory(otg, inp):
    """Ruckig's trajectory for `inp`, or None when it refuses (an error or no solution)."""
    from ruckig import Result, RuckigError, Trajectory

    traj = Trajectory(7)
    try:
        result = otg.calculate(inp, traj)
    except (RuckigError, RuntimeError):  # input errors raise RuckigError, some internal failures RuntimeError
        return None
    return traj if result in (Result.Working, Result.Finished) else None


def time_parameterize(
    path: np.ndarray,
    v_max: np.ndarray = V_SAFE,
    a_max: np.ndarray = A_SAFE,
    dt: float = 0.01,
    checker=None,
    resolution: float = 0.01,
) -> tuple[np.ndarray, np.ndarray]:
    """(K, 7) rad waypoints -> dense trajectory q (T, 7) rad and times t (T,) s from 0.

    Samples are at most `dt` s apart, the first and last samples are at rest, and no joint
    exceeds `v_max` (rad/s) or `a_max` (rad/s^2). Without `checker` every waypoint is a
    sample where the arm stops; with one (a `CollisionChecker`), the interior waypoints are
    passed without stopping when the blended trajectory checks free at `resolution` rad.
    A single waypoint gives q (1, 7), t = [0].
    """
    if checker is not None:
        blended = blend_waypoints(path, v_max, a_max, dt)
        if blended is not None and checker.path_free(blended[0], resolution):
            return blended
    return _stop_at_corners(path, v_max, a_max, dt)


def via_velocities(path: np.ndarray, v_max: np.ndarray = V_SAFE) -> np.ndarray:
    """(K, 7) waypoints -> (K, 7) rad/s velocities to pass each waypoint at (zero at both ends)."""
    d = np.diff(path, axis=0)
    t_min = np.maximum(np.abs(d) / v_max, 1e-9).max(axis=1)  # straight line at full speed
    cruise = d / t_min[:, None]
    v = np.zeros_like(path)
    a, b = cruise[:-1], cruise[1:]
    same = np.sign(a) == np.sign(b)
    v[1:-1] = np.where(same, np.sign(a) * np.minimum(np.abs(a), np.abs(b)), 0.0)
    return 0.8 * v


def blend_waypoints(
    path: np.ndarray, v_max: np.ndarray = V_SAFE, a_max: np.ndarray = A_SAFE, dt: float = 0.01
) -> tuple[np.ndarray, np.ndarray] | None:
    """Jerk-limited ruckig profiles through the waypoints at `via_velocities`; None if ruckig refuses."""
    path = _dedupe(np.atleast_2d(np.asarray(path, dtype=float)))
    if len(path) < 3:
        return None
    vel = via_velocities(path, v_max)
    otg, inp = make_ruckig(v_max, a_max)
    qs, ts, t0, acc = [path[:1]], [np.zeros(1)], 0.0, np.zeros(7)
    for k in range(len(path) - 1):
        inp.current_position, inp.current_velocity = path[k].tolist(), vel[k].tolist()
        inp.current_acceleration = acc.tolist()
        inp.target_position, inp.target_velocity = path[k + 1].tolist(), vel[k + 1].tolist()
        inp.target_acceleration = [0.0] * 7
        if (traj := ruckig_trajectory(otg, inp)) is None:
            return None
        local, q = sample_trajectory(traj, dt, uniform=True)
        qs.append(q[1:])
        ts.append(t0 + local[1:])
        t0 += traj.duration
    return np.vstack(qs), np.concatenate(ts)


def sample_trajectory(traj, step: float, uniform: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Positions of a ruckig trajectory (`ruckig_trajectory`, `traj.duration` s) sampled at most `step` s
    apart, both ends included: times ts (N,) s from 0 to the duration and configurations qs (N, 7) rad.

    Default: at 0, step, 2 step, ... below the duration, then at the duration (the last interval may be
    shorter). uniform: the duration cut into ceil(duration / step) equal intervals (what `blend_waypoints`
    samples its blends at)."""
    duration = float(traj.duration)
    if uniform:
        steps = max(1, int(np.ceil(traj.duration / step - 1e-9)))
        ts = np.arange(0, steps + 1) * (traj.duration / steps)
    else:
        ts = np.append(np.arange(0.0, duration, step), duration)
    return ts, np.array([traj.at_time(float(x))[0] for x in ts]).reshape(-1, 7)


def _stop_at_corners(
    path: np.ndarray, v_max: np.ndarray = V_SAFE, a_max: np.ndarray = A_SAFE, dt: float = 0.01
) -> tuple[np.ndarray, np.ndarray]:
    """The corner-stopping parameterisation (every waypoint is a sample where the arm is at rest)."""
    path = np.atleast_2d(np.asarray(path, dtype=float))
    if path.ndim != 2 or path.shape[1] != 7 or len(path) == 0:
        raise ValueError(f"path must be (K, 7) with K >= 1, got {path.shape}")
    if dt <= 0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    v_max = np.broadcast_to(np.asarray(v_max, dtype=float), (7,))
    a_max = np.broadcast_to(np.asarray(a_max, dtype=float), (7,))
    path = _dedupe(path)
    if len(path) == 1:
        return path.copy(), np.zeros(1)
    vs, acc, duration = segment_profiles(path, v_max, a_max)
    steps = np.maximum(1, np.ceil(duration / dt - 1e-9).astype(int))  # samples per segment, end excluded
    seg = np.repeat(np.arange(len(duration)), steps)
    first = np.concatenate([[0], np.cumsum(steps)[:-1]])
    k = np.arange(len(seg)) - first[seg]
    tau = k * (duration / steps)[seg]  # local time, uniform grid in each segment
    s = trapezoid_s(tau, vs[seg], acc[seg], duration[seg])
    q = path[seg] + s[:, None] * (path[seg + 1] - path[seg])
    start = np.concatenate([[0.0], np.cumsum(duration)[:-1]])
    t = start[seg] + tau
    q = np.vstack([q, path[-1]])
    t = np.append(t, duration.sum())
    return q, t


def trajectory_duration(path: np.ndarray, v_max: np.ndarray = V_SAFE, a_max: np.ndarray = A_SAFE) -> float:
    """Total time (s) `time_parameterize` takes for a (K, 7) path, without sampling it."""
    path = _dedupe(np.atleast_2d(np.asarray(path, dtype=float)))
    if len(path) < 2:
        return 0.0
    return float(segment_profiles(path, v_max, a_max)[2].sum())


def finite_difference_limits(q: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Largest |velocity| (7,) rad/s and |acceleration| (7,) rad/s^2 of a sampled trajectory by divided differences.

    The acceleration includes the rest conditions at both ends (v = 0 before the first and after the last sample).
    """
    q, t = np.asarray(q, float), np.asarray(t, float)
    if len(q) < 2:
        return np.zeros(7), np.zeros(7)
    h = np.diff(t)
    v = np.diff(q, axis=0) / h[:, None]
    mid = 0.5 * (t[1:] + t[:-1])
    a = np.diff(v, axis=0) / np.diff(mid)[:, None] if len(v) > 1 else np.zeros((0, 7))
    # Start and end at rest: the first/last averaged velocity must be reachable from 0 within a_max.
    a_ends = np.vstack([v[0] / (h[0] / 2), v[-1] / (h[-1] / 2)])
    return np.abs(v).max(axis=0), np.abs(np.vstack([a, a_ends])).max(axis=0)


def straight_samples(
    q0: np.ndarray,
    q1: np.ndarray,
    resolution: float = 0.02,
    max_dt: float = 0.01,
    v_max: np.ndarray = V_SAFE,
    a_max: np.ndarray = A_SAFE,
) -> tuple[np.ndarray, np.ndarray]:
    """The straight rest-to-rest move q0 -> q1 (the synchronised trapezoid of `time_parameterize`), sampled so
    no joint moves more than `resolution` rad and no more than `max_dt` s pass between samples.

    Returns local times u (n,) s from 0 to the move's duration and configurations (n, 7) rad, both ends included.
    """
    q0, q1 = np.asarray(q0, float).reshape(7), np.asarray(q1, float).reshape(7)
    span = float(np.abs(q1 - q0).max())
    if span <= 1e-12:
        return np.zeros(1), q0[None].copy()
    vs, acc, duration = (x[0] for x in segment_profiles(np.vstack([q0, q1]), v_max, a_max))
    u, s = trapezoid_samples(span, vs, acc, duration, resolution, max_dt)
    return u, q0 + s[:, None] * (q1 - q0)


@numba.njit(cache=True)
def trapezoid_samples(span, vs, acc, duration, resolution, max_dt):
    """Local times u (n,) s and path parameters s (n,) of `straight_samples` for one move of largest joint
    travel `span` rad on the trapezoid (vs, acc, duration) of `segment_profiles`. Compiled, so that the
    batched timing of `dvi.world.fast.straight_departures` checks exactly the samples the arm runs."""
    n = max(1, int(np.ceil(span / resolution)), int(np.ceil(duration / max_dt)))
    # Dense in time first (4n + 1 times), then thinned in path parameter where the joints move fastest.
    m = 4 * n + 1
    u = np.empty(m)
    s = np.empty(m)
    for k in range(m):
        u[k] = duration if k == m - 1 else duration * k / (m - 1)
        s[k] = _trapezoid_at(u[k], vs, acc, duration)
    keep = _thin(u, s, span, resolution, max_dt)
    return u[keep], s[keep]


@numba.njit(cache=True)
def _thin(u, s, span, resolution, max_dt):
    """Indices of the samples (u, s) kept by `straight_samples`: greedily, the last one before the joints
    move more than `resolution` rad or more than `max_dt` s pass since the last kept one; both ends kept."""
    keep = np.empty(len(u), dtype=np.int64)
    keep[0] = 0
    n = 1
    for k in range(1, len(u)):
        last = keep[n - 1]
        if (s[k] - s[last]) * span > resolution or u[k] - u[last] > max_dt - 1e-12:
            keep[n] = k - 1 if k - 1 > last else k
            n += 1
    if keep[n - 1] != len(u) - 1:
        keep[n] = len(u) - 1
        n += 1
    return keep[:n]
