"""Valid hand-built data for the data tests (and the command tests that need a samples file or tasks)."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from dvi.data import schema as S
from dvi.data.artifact import put
from dvi.world.limits import Q_MAX, Q_MIN, Q_READY

#: Task 0's box (half-extents, m) turned 90 degrees about z and task 1's cylinder ([r, r, half-length], m)
#: tilted 60 degrees about x, in `solid_scenarios`.
BOX_SIZE = np.array([0.1, 0.2, 0.05])
BOX_QUAT = np.array([0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
CYLINDER_SIZE = np.array([0.04, 0.04, 0.15])
CYLINDER_QUAT = np.array([np.sin(np.pi / 6), 0.0, 0.0, np.cos(np.pi / 6)])
GOAL_Q = Q_READY + np.array([0.3, -0.2, 0.1, 0.2, 0.0, 0.1, -0.3])


def valid_samples(n: int = 50, seed: int = 0) -> np.ndarray:
    """(n, 18) float32 rows a samples file may hold: joints inside the limits, flags 0 or 1."""
    rng = np.random.default_rng(seed)
    data = rng.normal(size=(n, 18)).astype(np.float32)
    data[:, :7] = Q_MIN + (Q_MAX - Q_MIN) * rng.random((n, 7))
    data[:, 17] = rng.random(n) < 0.5
    return data


def small_scenarios(s=3, m=2) -> S.Scenarios:
    """s (<= 3) tasks, static then flying, with m obstacle slots, some empty; seeded."""
    rng = np.random.default_rng(0)
    return S.Scenarios(
        kind=np.array([0, 1, 1], np.int8)[:s],
        start_q=Q_READY + 0.1 * rng.normal(size=(s, 7)),
        target=np.array([[0.5, 0, 0.5], [np.nan] * 3, [np.nan] * 3])[:s],
        ball_p0=np.array([[np.nan] * 3, [3, 0, 1], [3, 1, 1]])[:s],
        ball_v0=np.array([[np.nan] * 3, [-4, 0, 2], [-4, -1, 2]])[:s],
        obstacle_p0=rng.normal(size=(s, m, 3)),
        obstacle_v=rng.normal(size=(s, m, 3)),
        obstacle_radius=np.array([[0.1, np.nan], [0.05, 0.08], [np.nan, np.nan]])[:s],
        time_limit=np.array([5.0, 1.0, 1.1])[:s],
        seed=np.arange(s, dtype=np.int64),
        camera_pose=np.diag([1.0, -1.0, -1.0, 1.0]),
    )


def write_scenarios_v1(path: Path, sc: S.Scenarios) -> None:
    """Write spheres-only `sc` the way `dvi.scenarios/1` files were written: `obstacle_radius` (S, M), NaN = empty,
    no shapes, joint goals or task names (checksummed datasets, as `put` writes them)."""
    with h5py.File(path, "w") as f:
        f.attrs["schema"] = "dvi.scenarios/1"
        for name in S.SCENARIO_DATASETS_V1:
            put(f, name, getattr(sc, name))
        for name in S.SCENARIO_ATTRS_V1:
            f.attrs[name] = getattr(sc, name)


def solid_scenarios() -> S.Scenarios:
    """`small_scenarios()` with task 0's slot 1 a box, task 1's slot 1 a cylinder, task 2 a joint goal (no
    obstacles) and tasks 0 and 2 named."""
    sc = small_scenarios()
    shape = np.array([[0, 1], [0, 2], [-1, -1]], np.int8)
    size = np.full((3, 2, 3), np.nan)
    quat = np.full((3, 2, 4), np.nan)
    size[0, 0], size[1, 0] = [0.1] * 3, [0.05] * 3
    quat[0, 0] = quat[1, 0] = [0, 0, 0, 1]
    size[0, 1], quat[0, 1] = BOX_SIZE, BOX_QUAT
    size[1, 1], quat[1, 1] = CYLINDER_SIZE, CYLINDER_QUAT
    goal = np.full((3, 7), np.nan)
    goal[2] = GOAL_Q
    ball_p0, ball_v0 = sc.ball_p0.copy(), sc.ball_v0.copy()
    ball_p0[2] = ball_v0[2] = np.nan
    return S.Scenarios(
        kind=np.array([0, 1, 2], np.int8),
        start_q=sc.start_q,
        target=sc.target,
        ball_p0=ball_p0,
        ball_v0=ball_v0,
        obstacle_p0=sc.obstacle_p0,
        obstacle_v=sc.obstacle_v,
        obstacle_radius=None,
        time_limit=sc.time_limit,
        seed=sc.seed,
        goal_q=goal,
        obstacle_shape=shape,
        obstacle_size=size,
        obstacle_quat=quat,
        task_name=np.array(["bookshelf_small_panda/0041", "", "tâche/7"]),
        goal_tolerance=0.02,
        camera_pose=sc.camera_pose,
    )
