"""An independent re-check of one recorded episode, from its stored t, q and the scenario alone.

It shares nothing with the control loop or `dvi.control.truth` but the world model: forward
kinematics, the true ball flight (`ball_state`) and pybullet's exact mesh distances. Every
step is checked exactly (no sphere bounds), self-collision on every step over all non-adjacent
link pairs, limits by finite differences of the stored q. Slower than `truth.judge`, which is
why `evaluate` runs it on the recorded successes (the claims that must hold).
"""

from __future__ import annotations

import numpy as np

from dvi.tracking.flight import ball_state
from dvi.world.kinematics import catch_point
from dvi.world.limits import A_MAX, Q_MAX, Q_MIN, V_MAX
from dvi.world.obstacles import SPHERE
from dvi.world.panda import shared_world

MIN_RATE_HZ = 100.0
TOLERANCE = 1e-3  # relative, on speed and acceleration limits


def recheck(scenarios, i: int, t: np.ndarray, q: np.ndarray) -> tuple[bool, str]:
    """(success, reason) of task i's episode by the success rule of the scenarios contract (`dvi.control.truth`); reason '' on success."""
    t = np.asarray(t, dtype=float).reshape(-1)
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape != (len(t), 7) or len(t) == 0:
        return False, f"episode arrays do not match: t {t.shape}, q {q.shape}"
    if abs(t[0]) > 1e-9 or np.any(np.diff(t) <= 0):
        return False, "time stamps must start at 0 and increase"
    if len(t) > 1 and np.diff(t).max() > 1.0 / MIN_RATE_HZ + 1e-9:
        return False, f"time stamps sparser than {MIN_RATE_HZ:g} Hz"
    if np.abs(q[0] - scenarios.start_q[i]).max() > 1e-6:
        return False, "episode does not start at the task's start_q"

    limit = float(scenarios.time_limit[i])
    if int(scenarios.kind[i]) == 1:
        goal = ball_state(scenarios, i, t)[0]
    else:
        goal = np.broadcast_to(np.asarray(scenarios.target[i], float), (len(t), 3))
    dist = np.linalg.norm(catch_point(q) - goal, axis=1)
    hit = np.flatnonzero((dist <= float(scenarios.catch_radius)) & (t <= limit + 1e-9))
    if not hit.size:
        return False, f"never within catch_radius by the time limit (closest {dist.min():.3f} m)"
    end = int(hit[0])

    # Limits, by finite differences (at rest before the first sample).
    qq, tt = q[: end + 1], t[: end + 1]
    if np.any(qq < Q_MIN - 1e-6) or np.any(qq > Q_MAX + 1e-6):
        return False, "joint position limit broken"
    if len(tt) > 1:
        vel = np.diff(qq, axis=0) / np.diff(tt)[:, None]
        if np.any(np.abs(vel) > V_MAX * (1 + TOLERANCE)):
            return False, f"speed limit broken (max ratio {(np.abs(vel) / V_MAX).max():.4f})"
        acc = np.diff(np.vstack([np.zeros(7), vel]), axis=0) / np.diff(tt)[:, None]
        if np.any(np.abs(acc) > A_MAX * (1 + TOLERANCE)):
            return False, f"acceleration limit broken (max ratio {(np.abs(acc) / A_MAX).max():.4f})"

    # Contacts: every step, every obstacle at its true position, exact meshes (a sphere, box or cylinder as
    # the file gives it, read from its slots here, not through the loop's obstacle type); and self-collision.
    used = scenarios.occupied[i]
    p0, v = scenarios.obstacle_p0[i][used], scenarios.obstacle_v[i][used]
    shape, size, quat = (
        scenarios.obstacle_shape[i][used],
        scenarios.obstacle_size[i][used],
        scenarios.obstacle_quat[i][used],
    )
    world = shared_world()
    for k in range(end + 1):
        world.set_q(qq[k])
        for m in range(len(p0)):
            centre = p0[m] + tt[k] * v[m]
            if int(shape[m]) == SPHERE:
                d = world.sphere_distance(centre, float(size[m, 0]))
            else:
                d = world.solid_distance(int(shape[m]), centre, size[m], quat[m])
            if d < 0:
                return False, f"touches obstacle {m} at t={tt[k]:.3f} s"
        if world.self_collides():
            return False, f"self-collision at t={tt[k]:.3f} s"
    return True, ""
