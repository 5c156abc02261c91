"""Joint-space paths made of straight segments: the one resampler.

A path (K, 7) rad of waypoints is checked, drawn and extrapolated at intermediate
configurations; `densify` places them so that no joint moves more than a given step between
two, and carries the times along when the path is timed (linear in time along each segment).
"""

from __future__ import annotations

import numpy as np


def densify(qs: np.ndarray, resolution: float, ts: np.ndarray | None = None, time_step: float = np.inf):
    """Configurations (N, 7) rad along the straight segments of qs (K, 7), both ends and every waypoint
    included, no joint moving more than `resolution` rad between neighbours.

    With times ts (K,) s returns (times (N,), configurations (N, 7)), the times interpolated linearly and
    no two neighbours more than `time_step` s apart (a wait among moving obstacles is sampled too).
    """
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    if resolution <= 0 or time_step <= 0:
        raise ValueError(f"resolution must be > 0 rad and time_step > 0 s, got {resolution}, {time_step}")
    if ts is not None:
        ts = np.asarray(ts, dtype=float).reshape(-1)
        if len(ts) != len(qs):
            raise ValueError(f"times {ts.shape} and configurations {qs.shape} do not match")
    steps = np.maximum(1, np.ceil(np.abs(np.diff(qs, axis=0)).max(axis=1, initial=0.0) / resolution))
    if ts is not None and np.isfinite(time_step):
        steps = np.maximum(steps, np.ceil(np.diff(ts) / time_step - 1e-9))
    steps = steps.astype(int) if len(qs) > 1 else np.zeros(0, int)
    seg = np.repeat(np.arange(len(steps)), steps)
    first = np.concatenate([[0], np.cumsum(steps)[:-1]]) if len(steps) else np.zeros(0, int)
    s = (np.arange(len(seg)) - first[seg] + 1) / steps[seg]  # (0, 1] along each segment
    out_q = np.vstack([qs[:1], qs[seg] + s[:, None] * (qs[seg + 1] - qs[seg])])
    if ts is None:
        return out_q
    return np.concatenate([ts[:1], ts[seg] + s * (ts[seg + 1] - ts[seg])]), out_q


def held(ts: np.ndarray, qs: np.ndarray, until: float) -> tuple[np.ndarray, np.ndarray]:
    """A timed motion (times ts (N,) s, configurations qs (N, 7)) with its last configuration held to
    `until` s: one more sample when that is later; `densify(..., time_step=)` samples the hold."""
    ts, qs = np.asarray(ts, dtype=float).reshape(-1), np.asarray(qs, dtype=float).reshape(-1, 7)
    if not until > ts[-1]:
        return ts, qs
    return np.append(ts, until), np.vstack([qs, qs[-1:]])


def interpolate(q0: np.ndarray, q1: np.ndarray, resolution: float) -> np.ndarray:
    """(K, 7) configurations from q0 to q1 inclusive, no joint moving more than `resolution` rad a step:
    `densify` of one segment, written out because every segment check of every planner runs it."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    steps = max(1, int(np.ceil(np.abs(q1 - q0).max() / resolution)))
    return q0 + np.linspace(0.0, 1.0, steps + 1)[:, None] * (q1 - q0)
