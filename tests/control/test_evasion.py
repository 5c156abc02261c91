"""Evasion: an escape from an approaching obstacle stays clear of it, within the limits."""

from __future__ import annotations

import numpy as np

from dvi.control.evasion import find_escape
from dvi.control.loop import world_tools
from dvi.control.motion import Ruckig
from dvi.control.options import SafetyOptions
from dvi.planners.timed import SpaceTimeOptions, departures_clear, start_caps
from dvi.world.fast import sphere_world
from dvi.world.limits import Q_READY, within_limits
from dvi.world.obstacles import Obstacles


def _approaching(q: np.ndarray, speed: float = 0.3, arrive: float = 0.45):
    """An obstacle driving straight at the hand, reaching it `arrive` s from now."""
    hand = sphere_world(q[None])[0, -5]
    v = np.array([-speed, 0.0, 0.0])
    return Obstacles((hand - arrive * v)[None], np.array([0.05]), v[None])


def test_standing_still_would_be_hit_and_the_escape_is_clear():
    world, _, itself = world_tools()
    obs = _approaching(Q_READY)
    standing = departures_clear(
        sphere_world(Q_READY[None]),
        np.zeros(1),
        np.arange(0, 1.0, 0.01),
        obs,
        SpaceTimeOptions(margin=0.0, margin_rate=0.0, margin_max=0.0),
    )
    assert not standing.all()
    escape = find_escape(Q_READY, np.zeros(7), np.zeros(7), 0.0, obs, Ruckig(), itself, np.random.default_rng(0))
    assert escape is not None
    traj = escape.trajectory
    bt = np.append(np.arange(0.0, traj.duration, 0.005), traj.duration)
    qs = np.array([traj.at_time(float(x))[0] for x in bt])
    hold = np.arange(traj.duration, traj.duration + 0.5, 0.01)
    ts = np.concatenate([bt, hold])
    qs = np.vstack([qs, np.repeat(qs[-1:], len(hold), axis=0)])
    assert within_limits(qs).all()
    margin = SafetyOptions().threat_margin
    opts = SpaceTimeOptions(margin=margin, margin_rate=0.0, margin_max=margin)
    # the margin, or (for an arm already closer) never closer than it is now
    assert departures_clear(sphere_world(qs), ts, np.zeros(1), obs, opts, start_caps(Q_READY, obs, opts))[0]
    for t, q in zip(ts[::5], qs[::5]):
        world.set_q(q)
        assert world.sphere_distance(obs.centres[0] + t * obs.velocities[0], 0.05) > 0


def test_the_escape_is_the_quickest_clear_one():
    """Every candidate motion (recorded as ruckig makes it) is checked here on its own: the escape chosen is
    clear and no clear candidate free of self-collision is quicker."""
    _, _, itself = world_tools()
    obs = _approaching(Q_READY)
    ruckig, made = Ruckig(), []
    to_state = ruckig.to_state

    def recording(*args):
        traj = to_state(*args)
        if traj is not None:
            made.append(traj)
        return traj

    ruckig.to_state = recording
    o = SafetyOptions()
    escape = find_escape(Q_READY, np.zeros(7), np.zeros(7), 0.0, obs, ruckig, itself, np.random.default_rng(3), o)
    assert escape is not None and len(made) > 10
    opts = SpaceTimeOptions(margin=o.threat_margin, margin_rate=0.0, margin_max=o.threat_margin)
    cap = start_caps(Q_READY, obs, opts)

    def clear(traj) -> bool:
        bt = np.append(np.arange(0.0, traj.duration, o.escape_sample_s), traj.duration)
        qs = np.array([traj.at_time(float(x))[0] for x in bt])
        hold = np.arange(
            traj.duration + o.escape_sample_s, traj.duration + o.threat_horizon_s + 1e-9, o.escape_sample_s
        )
        qs = np.vstack([qs, np.repeat(qs[-1:], len(hold), axis=0)])
        ok = departures_clear(sphere_world(qs), np.concatenate([bt, hold]), np.zeros(1), obs, opts, cap)[0]
        return bool(ok and itself.configs_free(qs).all())

    assert clear(escape.trajectory)
    assert min(t.duration for t in made if clear(t)) == escape.trajectory.duration
