"""Franka Panda datasheet limits (libfranka), narrower than the pybullet URDF's.

Angles in rad, speeds in rad/s, accelerations in rad/s^2, jerks in rad/s^3.
"""

from __future__ import annotations

import numpy as np

N_JOINTS = 7

Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
V_MAX = np.array([2.175] * 4 + [2.61] * 3)
A_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
J_MAX = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
EE_SPEED_MAX = 1.7  # m/s, catch-point Cartesian speed

#: Fraction of the speed and acceleration limits that planned and executed motions use, so that
#: rounding never shows as a violation by finite differences.
LIMIT_SAFETY = 0.999
V_SAFE = LIMIT_SAFETY * V_MAX
A_SAFE = LIMIT_SAFETY * A_MAX

#: The usual "ready" pose of the Panda: collision-free, well inside the limits.
Q_READY = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])

#: Finger opening (m per finger) held fixed everywhere: open, to catch a ball.
FINGER_OPENING = 0.04

#: Margin (rad) kept from each joint limit when sampling configurations.
SAMPLING_MARGIN = 0.05


def within_limits(q: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """(..., 7) rad -> (...) bool: every joint inside [Q_MIN + margin, Q_MAX - margin]."""
    q = np.asarray(q, dtype=float)
    return np.all((q >= Q_MIN + margin) & (q <= Q_MAX - margin), axis=-1)


def sample_uniform(rng: np.random.Generator, n: int, margin: float = SAMPLING_MARGIN) -> np.ndarray:
    """(n, 7) joint configurations drawn uniformly inside the limits less `margin` (rad)."""
    lo, hi = Q_MIN + margin, Q_MAX - margin
    return lo + (hi - lo) * rng.random((n, N_JOINTS))
