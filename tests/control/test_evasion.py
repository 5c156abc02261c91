"""Evasion: an escape from an approaching obstacle stays clear of it, within the limits."""

from __future__ import annotations

import numpy as np

from dvi.control.evasion import EvasionOptions, find_escape
from dvi.control.loop import _world_tools
from dvi.control.motion import _Ruckig
from dvi.planners.spacetime import SpaceTimeOptions, departures_clear, start_caps
from dvi.world.fast import sphere_world
from dvi.world.limits import Q_READY, within_limits
from dvi.world.obstacles import Obstacles


def _approaching(q: np.ndarray, speed: float = 0.3, arrive: float = 0.45):
    """An obstacle driving straight at the hand, reaching it `arrive` s from now."""
    hand = sphere_world(q[None])[0, -5]
    v = np.array([-speed, 0.0, 0.0])
    return Obstacles((hand - arrive * v)[None], np.array([0.05]), v[None])


def test_standing_still_would_be_hit_and_the_escape_is_clear():
    world, _, itself = _world_tools()
    obs = _approaching(Q_READY)
    standing = departures_clear(sphere_world(Q_READY[None]), np.zeros(1), np.arange(0, 1.0, 0.01), obs,
                                SpaceTimeOptions(margin=0.0, margin_rate=0.0, margin_max=0.0))  # fmt: skip
    assert not standing.all()
    escape = find_escape(Q_READY, np.zeros(7), np.zeros(7), 0.0, obs, _Ruckig(), itself, np.random.default_rng(0))
    assert escape is not None
    traj = escape.trajectory
    bt = np.append(np.arange(0.0, traj.duration, 0.005), traj.duration)
    qs = np.array([traj.at_time(float(x))[0] for x in bt])
    hold = np.arange(traj.duration, traj.duration + 0.5, 0.01)
    ts = np.concatenate([bt, hold])
    qs = np.vstack([qs, np.repeat(qs[-1:], len(hold), axis=0)])
    assert within_limits(qs).all()
    margin = EvasionOptions().margin
    opts = SpaceTimeOptions(margin=margin, margin_rate=0.0, margin_max=margin)
    # the margin, or (for an arm already closer) never closer than it is now
    assert departures_clear(sphere_world(qs), ts, np.zeros(1), obs, opts, start_caps(Q_READY, obs, opts))[0]
    for t, q in zip(ts[::5], qs[::5]):
        world.set_q(q)
        assert world.sphere_distance(obs.centres[0] + t * obs.velocities[0], 0.05) > 0
