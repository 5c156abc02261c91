"""Drag-ballistic ball flight: a = (0, 0, -g) - k |v| v (world frame: z up, gravity along -z; docs/tracking.md, "Flight and camera").

Positions in m, velocities in m/s, times in s, `k` in 1/m. The velocity obeys an ODE of
its own (the acceleration does not depend on position), which keeps the RK4 step and
its exact Jacobian cheap.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from dvi.errors import InputError

#: RK4 step (s) of the reference integrator; at throw speeds its error is < 1e-9 m per second.
REF_STEP = 1e-3


def acceleration(v: np.ndarray, g: float, k: float) -> np.ndarray:
    """(..., 3) m/s -> (..., 3) m/s^2."""
    v = np.asarray(v, dtype=float)
    a = -k * np.linalg.norm(v, axis=-1, keepdims=True) * v
    a[..., 2] -= g
    return a


def rk4_step(p: np.ndarray, v: np.ndarray, dt: float, g: float, k: float) -> tuple[np.ndarray, np.ndarray]:
    """One RK4 step of the flight ODE for (..., 3) positions and velocities."""
    a1 = acceleration(v, g, k)
    v2 = v + 0.5 * dt * a1
    a2 = acceleration(v2, g, k)
    v3 = v + 0.5 * dt * a2
    a3 = acceleration(v3, g, k)
    v4 = v + dt * a3
    a4 = acceleration(v4, g, k)
    p_new = p + dt / 6.0 * (v + 2 * v2 + 2 * v3 + v4)
    v_new = v + dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
    return p_new, v_new


def propagate(p: np.ndarray, v: np.ndarray, dt: float, g: float, k: float, step: float = REF_STEP):
    """State after `dt` s (dt >= 0) by RK4 sub-steps of at most `step` s."""
    p, v = np.asarray(p, dtype=float), np.asarray(v, dtype=float)
    n = max(1, int(np.ceil(abs(dt) / step - 1e-9)))
    h = dt / n
    for _ in range(n):
        p, v = rk4_step(p, v, h, g, k)
    return p, v


def simulate(
    p0: np.ndarray, v0: np.ndarray, times: np.ndarray, g: float, k: float, step: float = REF_STEP
) -> tuple[np.ndarray, np.ndarray]:
    """Flight from (p0, v0) at t = 0 sampled at `times` (T,) s, any order, t >= 0 -> p, v (T, 3)."""
    times = np.asarray(times, dtype=float).reshape(-1)
    if times.size and (not np.all(np.isfinite(times)) or times.min() < 0):
        raise InputError("flight times must be finite and >= 0 s")
    order = np.argsort(times, kind="stable")
    p_out = np.empty((len(times), 3))
    v_out = np.empty((len(times), 3))
    p, v, t = np.asarray(p0, dtype=float).copy(), np.asarray(v0, dtype=float).copy(), 0.0
    for j in order:
        if times[j] > t:
            p, v = propagate(p, v, times[j] - t, g, k, step)
            t = times[j]
        p_out[j], v_out[j] = p, v
    return p_out, v_out


def _grid(p0, v0, g: float, k: float, horizon: float, step: float = REF_STEP):
    """RK4 on a uniform grid in plain floats (numpy is slower for 3-vectors): times (N,), p, v (N, 3)."""
    n = int(np.ceil(horizon / step)) + 1
    out = np.empty((n, 6))
    x, y, z = (float(c) for c in p0)
    a, b, c = (float(c) for c in v0)
    h, h2, h6 = step, step / 2, step / 6
    sqrt = math.sqrt
    for i in range(n):
        out[i] = (x, y, z, a, b, c)
        s = sqrt(a * a + b * b + c * c)
        a1, b1, c1 = -k * s * a, -k * s * b, -k * s * c - g
        a2_, b2_, c2_ = a + h2 * a1, b + h2 * b1, c + h2 * c1
        s = sqrt(a2_ * a2_ + b2_ * b2_ + c2_ * c2_)
        a2, b2, c2 = -k * s * a2_, -k * s * b2_, -k * s * c2_ - g
        a3_, b3_, c3_ = a + h2 * a2, b + h2 * b2, c + h2 * c2
        s = sqrt(a3_ * a3_ + b3_ * b3_ + c3_ * c3_)
        a3, b3, c3 = -k * s * a3_, -k * s * b3_, -k * s * c3_ - g
        a4_, b4_, c4_ = a + h * a3, b + h * b3, c + h * c3
        s = sqrt(a4_ * a4_ + b4_ * b4_ + c4_ * c4_)
        a4, b4, c4 = -k * s * a4_, -k * s * b4_, -k * s * c4_ - g
        x += h6 * (a + 2 * a2_ + 2 * a3_ + a4_)
        y += h6 * (b + 2 * b2_ + 2 * b3_ + b4_)
        z += h6 * (c + 2 * c2_ + 2 * c3_ + c4_)
        a += h6 * (a1 + 2 * a2 + 2 * a3 + a4)
        b += h6 * (b1 + 2 * b2 + 2 * b3 + b4)
        c += h6 * (c1 + 2 * c2 + 2 * c3 + c4)
    return np.arange(n) * step, out[:, :3].copy(), out[:, 3:].copy()


class Flight:
    """One ball flight, integrated once on a 1 ms RK4 grid and read by cubic Hermite interpolation.

    `state(t)` is accurate to ~1e-12 m inside [0, horizon]; later times are integrated on from
    the grid's end.
    """

    def __init__(self, p0, v0, g: float, k: float, horizon: float = 3.0, step: float = REF_STEP) -> None:
        self.g, self.k, self.step = float(g), float(k), float(step)
        self.times, self.p, self.v = _grid(p0, v0, self.g, self.k, horizon, step)
        self.horizon = float(self.times[-1])

    def state(self, t) -> tuple[np.ndarray, np.ndarray]:
        """t (T,) s, t >= 0 -> p (T, 3) m, v (T, 3) m/s."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if not np.all(np.isfinite(t)) or (t.size and t.min() < 0):
            raise InputError("flight times must be finite and >= 0 s")
        inside = t <= self.horizon
        p_out, v_out = np.empty((len(t), 3)), np.empty((len(t), 3))
        ti = t[inside]
        j = np.minimum((ti / self.step).astype(int), len(self.times) - 2)
        h = self.step
        s = ((ti - self.times[j]) / h)[:, None]
        p0, p1, v0, v1 = self.p[j], self.p[j + 1], self.v[j] * h, self.v[j + 1] * h
        s2, s3 = s * s, s * s * s
        p_out[inside] = (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * v0 + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * v1
        v_out[inside] = (
            (6 * s2 - 6 * s) * p0 + (3 * s2 - 4 * s + 1) * v0 + (-6 * s2 + 6 * s) * p1 + (3 * s2 - 2 * s) * v1
        ) / h
        for m in np.flatnonzero(~inside):
            p_out[m], v_out[m] = propagate(self.p[-1], self.v[-1], t[m] - self.horizon, self.g, self.k)
        return p_out, v_out


@functools.lru_cache(maxsize=256)
def _cached_flight(key: tuple) -> Flight:
    return Flight(key[0:3], key[3:6], key[6], key[7], horizon=key[8])


def flight_of(scenarios, task: int) -> Flight:
    """The (cached) true flight of flying task `task`, gridded up to its time limit + 1 s."""
    if int(scenarios.kind[task]) != 1:
        raise InputError(f"task {task} is a static task; it has no ball flight")
    p0, v0 = np.asarray(scenarios.ball_p0[task], float), np.asarray(scenarios.ball_v0[task], float)
    if not (np.all(np.isfinite(p0)) and np.all(np.isfinite(v0))):
        raise InputError(f"task {task}: ball_p0 / ball_v0 are not finite")
    limit = float(scenarios.time_limit[task])
    horizon = min(max(limit, 0.0) + 1.0, 10.0) if np.isfinite(limit) else 3.0
    key = (*p0.tolist(), *v0.tolist(), float(scenarios.gravity), float(scenarios.ball_drag), horizon)
    return _cached_flight(key)


def ball_state(scenarios, task: int, t) -> tuple[np.ndarray, np.ndarray]:
    """True ball centre p (m) and velocity v (m/s) of flying task `task` at time(s) t (s).

    Scalar t -> (3,), (3,); array t (T,) -> (T, 3), (T, 3).
    """
    scalar = np.ndim(t) == 0
    p, v = flight_of(scenarios, task).state(np.atleast_1d(t))
    return (p[0], v[0]) if scalar else (p, v)


def shoot(p0: np.ndarray, target: np.ndarray, t_hit: float, g: float, k: float, iterations: int = 8) -> np.ndarray:
    """Initial velocity (3,) m/s whose drag-ballistic path from p0 passes through `target` at `t_hit` s.

    Starts from the drag-free answer and corrects by the miss (a fixed-point iteration: the
    drag changes the miss far less than it changes v0, so it converges to < 1e-9 m in a few steps).
    """
    p0, target = np.asarray(p0, dtype=float), np.asarray(target, dtype=float)
    v0 = (target - p0) / t_hit + np.array([0.0, 0.0, 0.5 * g * t_hit])
    for _ in range(iterations):
        p_hit, _ = propagate(p0, v0, t_hit, g, k, step=0.005)
        miss = target - p_hit
        if np.linalg.norm(miss) < 1e-10:
            break
        v0 = v0 + miss / t_hit
    return v0
