"""The simulated arm: a kinematic Panda stepped at a fixed rate that never breaks the datasheet limits.

Discrete model (step `dt`, 1/240 s by default): the arm's state is its position q_k and the
velocity v_{k-1} of the step just taken; a step picks v_k and sets q_{k+1} = q_k + v_k dt.
So the recorded positions' finite differences ARE the executed velocities (v_k) and
accelerations ((v_k - v_{k-1}) / dt), and `Arm.step` bounds exactly those: |v_k| <= V_MAX,
|v_k - v_{k-1}| <= A_MAX dt, and a braking bound keeps q inside [Q_MIN, Q_MAX].

What the arm is told to follow is a `Motion`: an optional jerk-limited blend (one ruckig
trajectory, computed once when a new plan arrives while the arm is moving) followed by the
planned trajectory (`SampledPath`), or a hold. The arm tracks the reference position one step
ahead (deadbeat), filtered by the limits; on a feasible reference this is exact up to the
small acceleration spikes of linearly interpolated 100 Hz plan samples (sub-milliradian).
"""

from __future__ import annotations

import math

import numpy as np
from ruckig import ControlInterface

from dvi.world.limits import A_MAX, A_SAFE, Q_MAX, Q_MIN, V_MAX, V_SAFE
from dvi.world.paths import densify
from dvi.world.timing import make_ruckig, ruckig_trajectory

DT = 1.0 / 240.0
#: Join times (s after the switch) always tried for a blend onto a new path.
BLEND_HORIZONS = (0.03, 0.06, 0.1, 0.15, 0.2, 0.3)
#: Extra join points spread along the new path's first segment.
JOIN_CANDIDATES = 8


def node_velocities(q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Velocities (T, 7) at the samples of a sampled trajectory: straight joint-space segments run
    rest-to-rest, or a smooth (blended) curve.

    At a sample inside a straight stretch, or on a curve the arm passes at speed: the slope at the middle
    node of the parabola through three neighbouring samples (exact for constant acceleration, which a
    trapezoid profile has almost everywhere). At a corner where the arm comes to rest (the direction changes
    and both neighbouring chords are as slow as a stop within the acceleration limits makes them) and at
    both ends: zero, so a rest-to-rest path never leaves its segments.
    """
    n = len(q)
    v = np.zeros_like(q)
    if n < 3:
        return v
    h0, h1 = np.diff(t)[:-1, None], np.diff(t)[1:, None]
    d0, d1 = q[1:-1] - q[:-2], q[2:] - q[1:-1]
    central = (h0**2 * d1 + h1**2 * d0) / (h0 * h1 * (h0 + h1))
    n0, n1 = np.linalg.norm(d0, axis=1), np.linalg.norm(d1, axis=1)
    cos = np.einsum("ij,ij->i", d0, d1) / np.maximum(n0 * n1, 1e-300)
    straight = (cos > 1.0 - 1e-9) & (n0 > 1e-12) & (n1 > 1e-12)
    # A chord that starts or ends at rest averages at most a h / 2 per joint; a curve passed at speed is faster.
    slow = np.all((np.abs(d0) <= A_MAX * h0**2) & (np.abs(d1) <= A_MAX * h1**2), axis=1)
    v[1:-1] = np.where((straight | ~slow)[:, None], central, 0.0)
    return v


class SampledPath:
    """A planned trajectory q (T, 7) at times t (T,) s, placed at absolute time `t0`; holds both ends.

    Read between samples by cubic Hermite interpolation with `node_velocities`, which is exact
    on constant-acceleration stretches: linear interpolation of 100 Hz samples would ask the
    240 Hz arm for 2.4x the planned acceleration at every sample and make it lag.
    """

    def __init__(self, q: np.ndarray, t: np.ndarray, t0: float, timed: bool = False) -> None:
        self.timed = bool(timed)  # planned against moving obstacles: its times matter, not only its shape
        self.q = np.atleast_2d(np.asarray(q, dtype=float))
        self.t = np.asarray(t, dtype=float).reshape(-1) + float(t0)
        if len(self.q) != len(self.t) or self.q.shape[1] != 7:
            raise ValueError(f"path q {self.q.shape} and t {self.t.shape} do not match")
        if len(self.t) > 1 and not np.all(np.diff(self.t) > 0):
            raise ValueError("path times must increase strictly")
        self.t0 = float(self.t[0])
        self.v = node_velocities(self.q, self.t)

    @property
    def end(self) -> float:
        return float(self.t[-1])

    @property
    def final(self) -> np.ndarray:
        return self.q[-1]

    def shift(self, dt: float) -> None:
        """Run the whole path `dt` s later."""
        self.t = self.t + dt
        self.t0 += dt

    def _locate(self, t: float) -> tuple[int, float]:
        if t <= self.t[0] or len(self.t) == 1:
            return 0, 0.0
        if t >= self.t[-1]:
            return len(self.t) - 2, 1.0
        j = int(np.searchsorted(self.t, t, side="right")) - 1
        return j, (t - self.t[j]) / (self.t[j + 1] - self.t[j])

    def at(self, t: float) -> np.ndarray:
        """Position (7,) rad at absolute time t."""
        if len(self.t) == 1:
            return self.q[0]
        j, s = self._locate(t)
        h = self.t[j + 1] - self.t[j]
        s2, s3 = s * s, s * s * s
        return (
            (2 * s3 - 3 * s2 + 1) * self.q[j]
            + (s3 - 2 * s2 + s) * h * self.v[j]
            + (3 * s2 - 2 * s3) * self.q[j + 1]
            + (s3 - s2) * h * self.v[j + 1]
        )

    def velocity(self, t: float) -> np.ndarray:
        """Velocity (7,) rad/s at absolute time t (zero outside the path)."""
        if len(self.t) == 1 or t < self.t[0] or t >= self.t[-1]:
            return np.zeros(7)
        j, s = self._locate(t)
        h = self.t[j + 1] - self.t[j]
        s2 = s * s
        return (
            (6 * s2 - 6 * s) * (self.q[j] - self.q[j + 1]) / h
            + (3 * s2 - 4 * s + 1) * self.v[j]
            + (3 * s2 - 2 * s) * self.v[j + 1]
        )

    def initial_wait(self) -> float:
        """How long (s) the path stays at its first configuration before it moves."""
        moved = np.flatnonzero(np.abs(self.q - self.q[0]).max(axis=1) > 1e-9)
        return float(self.t[moved[0] - 1] - self.t0) if len(moved) else self.end - self.t0

    def first_stop_after(self, t: float) -> float:
        """Time (s) of the first sample after t where the path is at rest (a corner or its end)."""
        rest = np.flatnonzero((np.abs(self.v).max(axis=1) == 0.0) & (self.t > t))
        return float(self.t[rest[0]]) if rest.size else self.end

    def remaining(self, t: float, resolution: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
        """The path from t on, resampled so no joint moves more than `resolution` rad between samples:
        times (N,) s, configurations (N, 7)."""
        keep = self.t > t
        ts = np.concatenate([[t], self.t[keep]])
        qs = np.vstack([self.at(t)[None], self.q[keep]])
        return densify(qs, resolution, ts)


class Blend:
    """A ruckig trajectory from absolute time t0 for `duration` s."""

    def __init__(self, trajectory, t0: float) -> None:
        self.trajectory = trajectory
        self.t0 = float(t0)
        self.duration = float(trajectory.duration)

    @property
    def end(self) -> float:
        return self.t0 + self.duration

    def at(self, t: float) -> np.ndarray:
        p, _, _ = self.trajectory.at_time(min(max(t - self.t0, 0.0), self.duration))
        return np.asarray(p)

    def final(self) -> np.ndarray:
        return self.at(self.end)


class Ruckig:
    """One reusable ruckig instance (7 DoF) with the planned-motion limits (`V_SAFE`, `A_SAFE`)."""

    def __init__(self) -> None:
        self.otg, self.inp = make_ruckig(position_limits=False)

    def _current(self, q, v, a) -> None:
        # The arm may run up to the datasheet limits, a hair past ruckig's: such a state is clipped to them.
        self.inp.current_position = np.asarray(q, float).tolist()
        self.inp.current_velocity = np.clip(v, -V_SAFE, V_SAFE).tolist()
        self.inp.current_acceleration = np.clip(a, -A_SAFE, A_SAFE).tolist()

    def to_state(self, q, v, a, target_q, target_v, minimum_duration: float | None):
        """Trajectory (or None when ruckig refuses) from (q, v, a) to (target_q, target_v, 0)."""
        self._current(q, v, a)
        self.inp.control_interface = ControlInterface.Position
        self.inp.target_position = np.asarray(target_q, float).tolist()
        self.inp.target_velocity = np.clip(target_v, -V_SAFE, V_SAFE).tolist()
        self.inp.target_acceleration = [0.0] * 7
        self.inp.minimum_duration = minimum_duration
        return self._calculate()

    def _calculate(self):
        """Ruckig's trajectory for the current input, or None when it refuses."""
        return ruckig_trajectory(self.otg, self.inp)

    def stop(self, q, v, a):
        """Time-optimal jerk-limited stop from (q, v, a) (velocity interface): trajectory or None."""
        self._current(q, v, a)
        self.inp.control_interface = ControlInterface.Velocity
        self.inp.target_velocity = [0.0] * 7
        self.inp.target_acceleration = [0.0] * 7
        self.inp.minimum_duration = None
        try:
            return self._calculate()
        finally:
            self.inp.control_interface = ControlInterface.Position


class Arm:
    """Kinematic Panda: position `q` (7,), last step velocity `v` (7,), last step acceleration `a` (7,)."""

    def __init__(self, q0: np.ndarray, dt: float = DT) -> None:
        self.q = np.array(q0, dtype=float).reshape(7)
        self.v = np.zeros(7)
        self.a = np.zeros(7)
        self.dt = float(dt)
        # The simulated hardware enforces the datasheet limits themselves; what it is told to follow was
        # planned within LIMIT_SAFETY of them, so the filter only acts on infeasible references.
        self._v_max = V_MAX
        self._dv = A_MAX * self.dt
        self._a_brake = A_MAX
        self.clipped_steps = 0  # steps where the filter changed the command (for diagnostics)

    def step(self, q_des: np.ndarray) -> np.ndarray:
        """Move one step towards q_des (7,) within every limit; returns the new q."""
        dt = self.dt
        v_des = (np.asarray(q_des, dtype=float) - self.q) / dt
        lo = np.maximum(self.v - self._dv, -self._v_max)
        hi = np.minimum(self.v + self._dv, self._v_max)
        # Braking bound: at v the arm still stops inside the limits (v dt + v^2 / (2 a) <= room).
        a = self._a_brake
        room_hi = np.maximum(Q_MAX - self.q, 0.0)
        room_lo = np.maximum(self.q - Q_MIN, 0.0)
        v_up = a * (-dt + np.sqrt(dt * dt + 2.0 * room_hi / a))
        v_dn = a * (-dt + np.sqrt(dt * dt + 2.0 * room_lo / a))
        hi = np.maximum(np.minimum(hi, v_up), lo)  # never ask for more deceleration than exists
        lo = np.minimum(np.maximum(lo, -v_dn), hi)
        v = np.clip(v_des, lo, hi)
        if np.any(np.abs(v - v_des) > 1e-9):
            self.clipped_steps += 1
        self.a = (v - self.v) / dt
        self.v = v
        self.q = self.q + v * dt
        return self.q


class Motion:
    """What the arm follows: an optional blend, then a planned path; or a hold at one configuration."""

    def __init__(self, q_hold: np.ndarray) -> None:
        self.path: SampledPath | None = None
        self.blend: Blend | None = None
        self.hold = np.array(q_hold, dtype=float).reshape(7)
        self.ruckig = Ruckig()
        self.blend_count = 0

    def reference(self, t: float) -> np.ndarray:
        """Reference position (7,) at absolute time t."""
        if self.blend is not None and t < self.blend.end:
            return self.blend.at(t)
        if self.path is not None:
            return self.path.at(t)
        if self.blend is not None:
            return self.blend.final()
        return self.hold

    def reference_velocity(self, t: float, h: float = 1e-3) -> np.ndarray:
        return (self.reference(t + h) - self.reference(t)) / h

    def remaining(self, t: float, resolution: float = 0.05, blend_step: float = 0.005) -> tuple[np.ndarray, np.ndarray]:
        """The reference from t on: the blend (sampled every `blend_step` s) and then the path (no joint
        moving more than `resolution` rad between samples): times (N,) s, configurations (N, 7)."""
        ts, qs = [], []
        if self.blend is not None and t < self.blend.end:
            bt = np.append(np.arange(t, self.blend.end, blend_step), self.blend.end)
            ts.append(bt)
            qs.append(np.array([self.blend.at(x) for x in bt]))
            t = self.blend.end
        if self.path is not None and t < self.path.end:
            pt, pq = self.path.remaining(t, resolution)
            skip = 1 if ts else 0  # the blend's last sample is the path's first
            ts.append(pt[skip:])
            qs.append(pq[skip:])
        if not ts:
            return np.array([t]), self.reference(t)[None]
        return np.concatenate(ts), np.vstack(qs)

    @property
    def end(self) -> float:
        """Time (s) after which the reference stands still."""
        ends = [b.end for b in (self.blend,) if b is not None] + ([self.path.end] if self.path is not None else [])
        return max(ends) if ends else -math.inf

    def final(self) -> np.ndarray:
        """Where the reference comes to rest."""
        if self.path is not None:
            return self.path.final
        if self.blend is not None:
            return self.blend.final()
        return self.hold

    def follow(self, path: SampledPath, arm: Arm, t: float, blend_free=None, shift_free=None) -> bool:
        """Switch to `path` at time t, blending from the arm's state when it is not already on it.

        `blend_free(trajectory, t) -> bool` vets each candidate blend (a ruckig trajectory from t), quickest
        first; when every blend is refused the motion is left as it was and False is returned. A timed path
        (planned against where the obstacles will be) runs off its planned times, earlier (the arm's momentum
        skipping its slow start) or later (planning took longer than expected), only where
        `shift_free(path, shift) -> bool` finds the path, moved by shift s, still clear.
        """
        shift_ok: dict[float, bool] = {}

        def allowed(shift: float) -> bool:
            if not path.timed or abs(shift) <= 1e-9:
                return True
            key = round(shift, 4)
            if key not in shift_ok:
                shift_ok[key] = shift_free is not None and bool(shift_free(path, shift))
            return shift_ok[key]

        at_rest = np.abs(arm.v).max() < 1e-9 and np.abs(arm.a).max() < 1e-9
        if at_rest and np.abs(path.at(path.t0) - arm.q).max() < 1e-6:
            late = t - path.t0
            # A timed path that begins with a wait absorbs the delay in it and departs as planned.
            if late <= 1e-9 or (path.timed and path.initial_wait() >= late):
                self.path, self.blend = path, None
                return True
            if allowed(late):
                path.shift(late)  # planning took longer than expected: start from rest now
                self.path, self.blend = path, None
                return True
            # Late among moving obstacles: join it on time instead (below), or refuse it.
        elif np.abs(path.at(t) - arm.q).max() < 1e-4 and np.abs(path.velocity(t) - arm.v).max() < 1e-3:
            self.path, self.blend = path, None
            return True  # already on it
        # Join the new path where it is quickest to: ruckig, time-optimal from the arm's state, to a
        # sample of the path's first straight segment (a validated line; the blend cuts no corner of
        # the path), and the path is re-timed to continue from there. Joining at a later point than
        # t keeps the arm's momentum instead of restarting the path from rest.
        first_end = path.first_stop_after(t)
        joins = np.unique(
            np.concatenate(
                [
                    t + np.array(BLEND_HORIZONS),
                    np.linspace(t + BLEND_HORIZONS[0], first_end, JOIN_CANDIDATES),
                ]
            )
        )
        joins = joins[joins <= max(first_end, t + BLEND_HORIZONS[0]) + 1e-9]
        options = []
        for tau in joins:
            traj = self.ruckig.to_state(arm.q, arm.v, arm.a, path.at(tau), path.velocity(tau), None)
            if traj is not None:
                options.append((t + traj.duration - tau, float(tau), traj))  # shift: how much later than planned
            if path.timed and tau > t:
                # Planned against where the obstacles will be: also a blend of exactly tau - t s, which joins
                # the path on time, so it runs as planned.
                traj = self.ruckig.to_state(arm.q, arm.v, arm.a, path.at(tau), path.velocity(tau), tau - t)
                if traj is not None:
                    options.append((max(t + traj.duration - tau, 0.0), float(tau), traj))
        options.sort(key=lambda o: (o[0], o[1]))
        if not options:  # ruckig refused; the limit filter alone takes the arm onto the path
            if not allowed(t - path.t0):  # it then trails a late timed path by about its lateness
                return False
            self.path, self.blend = path, None
            return True
        for shift, _, traj in options:
            if allowed(shift) and (blend_free is None or blend_free(traj, t)):
                break
        else:
            return False
        if abs(shift) > 1e-12:
            path.shift(shift)
        self.path = path
        self.blend = Blend(traj, t)
        self.blend_count += 1
        return True

    def escape(self, trajectory, t: float) -> None:
        """Follow `trajectory` (ruckig, from the arm's state at absolute time t) and hold where it ends."""
        self.path = None
        self.blend = Blend(trajectory, t)
        self.hold = self.blend.final()
        self.blend_count += 1

    def brake(self, arm: Arm, t: float) -> np.ndarray:
        """Stop as fast as the limits allow from time t and hold there; returns the stopping configuration."""
        traj = self.ruckig.stop(arm.q, arm.v, arm.a)
        self.path = None
        if traj is None:
            self.blend = None
            self.hold = arm.q.copy()
        else:
            self.blend = Blend(traj, t)
            self.hold = self.blend.final()
        return self.hold.copy()
