"""The simulated arm keeps every limit; it follows feasible plans exactly and blends onto new ones."""

from __future__ import annotations

import numpy as np
import pytest

from dvi.control.motion import DT, Arm, Motion, SampledPath
from dvi.control.truth import limit_violation
from dvi.world.limits import A_MAX, Q_MAX, Q_MIN, Q_READY, V_MAX
from dvi.world.timing import time_parameterize


def _fd(q):
    v = np.diff(q, axis=0) / DT
    a = np.diff(np.vstack([np.zeros(7), v]), axis=0) / DT
    return v, a


def test_arm_never_exceeds_limits_under_wild_commands(rng):
    arm = Arm(Q_READY)
    qs = [arm.q.copy()]
    target = Q_READY
    for k in range(1000):  # jumps of up to 3 rad, then a command far outside the joint limits
        if k < 400 and k % 40 == 0:
            target = Q_READY + rng.uniform(-3, 3, 7)
        elif k >= 400:
            target = Q_MAX + 1.0
        qs.append(arm.step(target).copy())
    q = np.array(qs)
    v, a = _fd(q)
    assert np.all(q >= Q_MIN - 1e-12) and np.all(q <= Q_MAX + 1e-12)
    assert np.all(np.abs(v) <= V_MAX * (1 + 1e-9))
    assert np.all(np.abs(a) <= A_MAX * (1 + 1e-6))
    assert limit_violation(np.arange(len(q)) * DT, q) == ""
    assert np.abs(q[-1] - Q_MAX).max() < 0.01  # it does get to the limit it was pushed to


def _follow(q_ref: np.ndarray, t_ref: np.ndarray) -> tuple[Motion, Arm, float]:
    """The arm following the sampled plan (q_ref, t_ref) from rest at its start: (motion, arm, largest
    distance in rad of the arm from the plan)."""
    arm, motion = Arm(q_ref[0]), Motion(q_ref[0])
    p = SampledPath(q_ref, t_ref, 0.0)
    motion.follow(p, arm, 0.0)
    err = []
    for k in range(int(t_ref[-1] / DT) + 20):
        arm.step(motion.reference((k + 1) * DT))
        err.append(np.abs(arm.q - p.at((k + 1) * DT)).max())
    return motion, arm, max(err)


def test_follows_a_feasible_plan_exactly(rng):
    path = np.vstack([Q_READY, Q_READY + rng.uniform(-0.5, 0.5, 7), Q_READY + rng.uniform(-0.5, 0.5, 7)])
    motion, arm, err = _follow(*time_parameterize(path))
    assert motion.blend_count == 0
    assert err < 1e-3  # Hermite reading of 100 Hz samples: exact where the acceleration is constant
    assert np.abs(arm.q - path[-1]).max() < 1e-9


def test_follows_a_blended_plan_through_its_corners(rng):
    """A plan whose corners are blended (`blend_waypoints`: a curve sampled at 100 Hz, passed at speed) is
    read with the curve's velocities, not as rest-to-rest corners at every sample, so the arm keeps to it."""
    from dvi.world.timing import blend_waypoints

    for _ in range(3):
        path = np.vstack([Q_READY, Q_READY + rng.uniform(-0.8, 0.8, 7), Q_READY + rng.uniform(-0.8, 0.8, 7)])
        _, arm, err = _follow(*blend_waypoints(path))
        assert err < 2e-3  # read as a rest at every sample it was 0.19 rad behind
        assert np.abs(arm.q - path[-1]).max() < 1e-6


def test_blend_onto_a_new_plan_keeps_limits_and_joins_it(rng):
    path = np.vstack([Q_READY, Q_READY + np.array([0.8, -0.5, 0.3, -0.6, 0.4, 0.5, -0.3])])
    q_ref, t_ref = time_parameterize(path)
    arm, motion = Arm(Q_READY), Motion(Q_READY)
    motion.follow(SampledPath(q_ref, t_ref, 0.0), arm, 0.0)
    qs = [arm.q.copy()]
    for k in range(200):
        if k == 60:  # mid-motion, at speed: a plan in another direction, from rest at the reference
            t = k * DT
            q2, t2 = time_parameterize(np.vstack([motion.reference(t), Q_READY - 0.3]))
            new = SampledPath(q2, t2, t)
            motion.follow(new, arm, t)
            assert motion.blend is not None
        qs.append(arm.step(motion.reference((k + 1) * DT)).copy())
    q = np.array(qs)
    assert limit_violation(np.arange(len(q)) * DT, q) == ""
    end = motion.blend.end
    later = np.arange(len(q)) * DT > end + 0.05
    gap = [np.abs(q[k] - new.at(k * DT)).max() for k in np.flatnonzero(later)]
    assert max(gap) < 2e-3  # back on the (re-timed) new path after the blend


def test_follow_lets_a_vetting_callback_refuse_blends():
    path = np.vstack([Q_READY, Q_READY + np.array([0.8, -0.5, 0.3, -0.6, 0.4, 0.5, -0.3])])
    q_ref, t_ref = time_parameterize(path)
    t = 60 * DT

    def moving():
        arm, motion = Arm(Q_READY), Motion(Q_READY)
        motion.follow(SampledPath(q_ref, t_ref, 0.0), arm, 0.0)
        for k in range(60):
            arm.step(motion.reference((k + 1) * DT))
        q2, t2 = time_parameterize(np.vstack([motion.reference(t), Q_READY - 0.3]))
        return arm, motion, SampledPath(q2, t2, t)

    arm, motion, new = moving()
    old_path = motion.path
    seen = []
    assert not motion.follow(new, arm, t, lambda traj, t0: seen.append(traj.duration) or False)
    assert motion.path is old_path and motion.blend is None and len(seen) > 1  # untouched; every blend tried
    arm, motion, new = moving()
    assert motion.follow(new, arm, t, lambda traj, t0: traj.duration > min(seen) + 1e-9)
    assert motion.blend is not None and motion.blend.duration > min(seen)  # not the quickest: it was refused
    times, qs = motion.remaining(t, 0.05)
    assert times[0] == t and np.all(np.diff(times) > 0) and np.allclose(qs[-1], Q_READY - 0.3)
    assert np.allclose(qs[0], motion.reference(t)) and np.abs(np.diff(qs, axis=0)).max() <= 0.05 + 1e-9


def test_brake_stops_within_limits():
    path = np.vstack([Q_READY, Q_READY + 1.0 * np.sign(np.arange(7) % 2 - 0.5)])
    q_ref, t_ref = time_parameterize(path)
    arm, motion = Arm(Q_READY), Motion(Q_READY)
    motion.follow(SampledPath(q_ref, t_ref, 0.0), arm, 0.0)
    qs = [arm.q.copy()]
    for k in range(150):
        if k == 50:
            stop = motion.brake(arm, k * DT)
        qs.append(arm.step(motion.reference((k + 1) * DT)).copy())
    q = np.array(qs)
    assert limit_violation(np.arange(len(q)) * DT, q) == ""
    assert np.abs(arm.v).max() < 1e-6 and np.abs(arm.q - stop).max() < 1e-6


def test_a_timed_path_that_begins_with_a_wait_departs_as_planned():
    from dvi.control.motion import Arm, Motion, SampledPath
    from dvi.world.limits import Q_READY

    q1 = Q_READY + 0.3
    q = np.vstack([Q_READY, Q_READY, Q_READY, Q_READY + 0.1, q1])
    t = np.array([0.0, 0.1, 0.3, 0.45, 0.6])
    for timed, expected_t0 in ((True, 1.0), (False, 1.05)):
        path = SampledPath(q, t, 1.0, timed=timed)
        assert path.initial_wait() == pytest.approx(0.3)
        motion = Motion(Q_READY)
        assert motion.follow(path, Arm(Q_READY), 1.05)  # the arm at rest, 50 ms after the path's start
        assert motion.path.t0 == pytest.approx(expected_t0)  # timed: the wait absorbs the delay


def test_a_late_timed_path_runs_late_only_where_the_shift_is_checked_clear():
    """A timed path was planned against where the obstacles will be: starting it late from rest (planning
    took longer than expected) is a shift like any other, vetted by shift_free; untimed paths just shift."""
    q_ref, t_ref = time_parameterize(np.vstack([Q_READY, Q_READY + 0.3]))
    asked: list[float] = []

    def refuse(path, shift):
        asked.append(shift)
        return False

    motion = Motion(Q_READY)
    late = SampledPath(q_ref, t_ref, 1.0, timed=True)
    assert not motion.follow(late, Arm(Q_READY), 1.05, shift_free=refuse)  # no on-time join exists from rest
    assert asked and asked[0] == pytest.approx(0.05) and all(s > 0 for s in asked)
    assert motion.path is None  # the motion was left as it was

    late = SampledPath(q_ref, t_ref, 1.0, timed=True)
    assert motion.follow(late, Arm(Q_READY), 1.05, shift_free=lambda path, shift: True)
    assert motion.path is late and late.t0 == pytest.approx(1.05)

    untimed = SampledPath(q_ref, t_ref, 1.0)
    assert Motion(Q_READY).follow(untimed, Arm(Q_READY), 1.05, shift_free=refuse)
    assert untimed.t0 == pytest.approx(1.05)
