"""The region where the Panda can catch: a shell around the shoulder, above the floor.

The catch point reaches at most ~0.95 m from the shoulder (joint 2, at z = 0.333 m), and that
only with the arm stretched; the region keeps within 0.80 m, where the arm still has room to
turn the hand, 0.25 m clear of the base column's axis, and above z = 0.05 m. `MAX_REACH` is the
bound past which no configuration reaches at all (`dvi plan` refuses such targets).
"""

from __future__ import annotations

import numpy as np

SHOULDER = np.array([0.0, 0.0, 0.333])
MAX_REACH = 0.96  # m from the shoulder: no catch point lies farther (0.949 m over 200k uniform configurations)
REACH = 0.80  # m from the shoulder, the edge of the catch region
COLUMN = 0.25  # m from the z axis the catch point keeps
FLOOR = 0.05  # m, lowest ball centre that counts


def in_reach(p: np.ndarray) -> np.ndarray:
    """(..., 3) m -> (...) bool: inside the catch region."""
    p = np.asarray(p, dtype=float)
    return (
        (np.linalg.norm(p - SHOULDER, axis=-1) <= REACH)
        & (np.linalg.norm(p[..., :2], axis=-1) >= COLUMN)
        & (p[..., 2] >= FLOOR)
    )


def into_reach(p: np.ndarray, inset: float = 0.02, passes: int = 3) -> np.ndarray:
    """(..., 3) m -> (..., 3) m: each point moved into the catch region, `inset` m inside its edges, by
    `passes` rounds of three moves (towards the shoulder, out of the column, above the floor); points at least
    `inset` inside stay. A point the moves leave outside (on the column's axis, say) stays where they put it:
    check `in_reach`."""
    p = np.array(p, dtype=float)
    for _ in range(passes):
        d = p - SHOULDER
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        p = np.where(n > REACH - inset, SHOULDER + d * (REACH - inset) / np.maximum(n, 1e-9), p)
        r = np.linalg.norm(p[..., :2], axis=-1, keepdims=True)
        p[..., :2] *= np.where(r < COLUMN + inset, (COLUMN + inset) / np.maximum(r, 1e-9), 1.0)
        p[..., 2] = np.maximum(p[..., 2], FLOOR + inset)
    return p


def crossing(times: np.ndarray, points: np.ndarray) -> tuple[float, float] | None:
    """First entry and the following exit time (s) of a sampled path (T,), (T, 3) in the region.

    None when the path never enters; the exit is the last sample inside the first stay.
    """
    inside = in_reach(points)
    if not inside.any():
        return None
    j = int(np.argmax(inside))
    out = np.flatnonzero(~inside[j:])
    last = j + (int(out[0]) - 1 if out.size else len(inside) - 1 - j)
    return float(times[j]), float(times[last])
