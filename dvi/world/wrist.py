"""A certified table of wrist self-distances, so most configurations need no mesh query.

link5 (pybullet link 4) and the links beyond the next joint (link7, the hand and
the fingers: 6, 8, 9, 10) are one short link apart, so their bounding spheres overlap
at almost every configuration. Their relative pose depends on q6 and q7 only, so the
exact pybullet distance is tabulated once on a grid of step h over (q6, q7). A point
of the moving links at distance r6 (r7) from the joint-6 (joint-7) axis moves at most
r6 |dq6| + r7 |dq7|, so d(q) >= d(grid) - (r6 + r7) h / 2 at the nearest grid node: when
that bound is positive the pair is certainly apart; otherwise the exact check decides.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import numpy as np

from dvi.world.kinematics import link_frames
from dvi.world.limits import Q_MAX, Q_MIN, Q_READY
from dvi.world.meshes import link_hull
from dvi.world.panda import shared_world

WRIST_BASE = 4
WRIST_LINKS = (6, 8, 9, 10)
STEP = 0.02  # rad, grid step over q6 and q7
_CACHE_VERSION = "1"


def _axis_radii() -> tuple[float, float]:
    """Largest distance (m) of any hull vertex of the wrist links from the joint-6 and joint-7 axes."""
    r6 = r7 = 0.0
    for q7 in np.linspace(Q_MIN[6], Q_MAX[6], 60):
        q = Q_READY.copy()
        q[6] = q7
        f = link_frames(q[None])[0]
        for link in WRIST_LINKS:
            v = link_hull(link)[0]
            p = v @ f[link, :3, :3].T + f[link, :3, 3]
            for joint, acc in ((5, 0), (6, 1)):
                axis, origin = f[joint, :3, 2], f[joint, :3, 3]
                rel = p - origin
                d = np.linalg.norm(rel - (rel @ axis)[:, None] * axis, axis=1).max()
                if acc == 0:
                    r6 = max(r6, d)
                else:
                    r7 = max(r7, d)
    return r6, r7


def _grid() -> tuple[np.ndarray, np.ndarray]:
    g6 = np.arange(Q_MIN[5] - STEP, Q_MAX[5] + 2 * STEP, STEP)
    g7 = np.arange(Q_MIN[6] - STEP, Q_MAX[6] + 2 * STEP, STEP)
    return g6, g7


def _compute_table() -> np.ndarray:
    world = shared_world()
    g6, g7 = _grid()
    table = np.empty((len(g6), len(g7)), dtype=np.float32)
    q = Q_READY.copy()
    for i, a in enumerate(g6):
        for j, b in enumerate(g7):
            q[5], q[6] = a, b
            world.set_q(q)
            best = 1.0
            for link in WRIST_LINKS:
                for c in world.client.getClosestPoints(
                    world.robot, world.robot, 1.0, linkIndexA=WRIST_BASE, linkIndexB=link
                ):
                    best = min(best, c[8])
            table[i, j] = best
    return table


def _cache_path() -> Path:
    key = hashlib.sha256(f"{_CACHE_VERSION}{STEP}{Q_MIN.tolist()}{Q_MAX.tolist()}".encode()).hexdigest()[:12]
    return Path.home() / ".cache" / "dvi" / f"wrist-{key}.npy"


@functools.cache
def wrist_table() -> tuple[np.ndarray, float]:
    """(table (G6, G7) m, slack m): exact wrist distances on the grid and the certified slack (r6 + r7) h / 2."""
    path = _cache_path()
    table = None
    if path.is_file():
        try:
            table = np.load(path)
        except (OSError, ValueError):
            table = None
    g6, g7 = _grid()
    if table is None or table.shape != (len(g6), len(g7)):
        table = _compute_table()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".tmp{np.random.randint(1 << 30)}.npy")
            np.save(tmp, table)
            tmp.replace(path)
        except OSError:
            pass
    r6, r7 = _axis_radii()
    return table, (r6 + r7) * STEP / 2


def wrist_clear(q: np.ndarray) -> np.ndarray:
    """(N, 7) rad -> (N,) bool: certainly no contact between link5 and link7 / hand / fingers."""
    table, slack = wrist_table()
    g6, g7 = _grid()
    q = np.atleast_2d(q)
    i = np.clip(np.rint((q[:, 5] - g6[0]) / STEP).astype(int), 0, len(g6) - 1)
    j = np.clip(np.rint((q[:, 6] - g7[0]) / STEP).astype(int), 0, len(g7) - 1)
    return table[i, j] - slack > 0
