"""Planning queries over a latent graph for `dvi plan`: one query, or every static task of a scenarios file."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dvi.data.collect import free_configurations
from dvi.data.schema import PlanRecord, Scenarios
from dvi.errors import InputError, PlanningError
from dvi.planners.base import Goal, PlanResult
from dvi.planners.latent import LatentGraphPlanner
from dvi.world.checker import CollisionChecker
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_MAX, Q_MIN, within_limits
from dvi.world.obstacles import Obstacles
from dvi.world.workspace import MAX_REACH, SHOULDER


@dataclass(frozen=True)
class Query:
    """One query: start q (7,) rad, target (3,) m, obstacle spheres (M, 4) rows x, y, z, r (m)."""

    start_q: np.ndarray
    target: np.ndarray
    obstacles: np.ndarray


def check_query(planner: LatentGraphPlanner, query: Query) -> tuple[Goal, Obstacles]:
    """Refuse bad input with an `InputError` naming it; return the goal and obstacles."""
    q = np.asarray(query.start_q, float)
    if not within_limits(q):
        bad = int(np.flatnonzero((q < Q_MIN) | (q > Q_MAX))[0])
        raise InputError(
            f"--start-q joint {bad + 1} = {q[bad]:.4f} rad is outside its limits [{Q_MIN[bad]:.4f}, {Q_MAX[bad]:.4f}]"
        )
    obs = np.asarray(query.obstacles, float).reshape(-1, 4)
    if np.any(obs[:, 3] <= 0):
        raise InputError("--obstacle radius must be > 0 m")
    target = np.asarray(query.target, float)
    if np.linalg.norm(target - SHOULDER) > MAX_REACH or not len(planner.goal_nodes(target)[0]):
        raise PlanningError(
            f"--target {','.join(f'{v:g}' for v in target)} is out of reach: no graph node's catch point lies "
            f"within {planner.options.goal_radius_max:g} m of it"
        )
    obstacles = Obstacles(obs[:, :3], obs[:, 3], np.zeros((len(obs), 3)))
    checker = planner.checker(Obstacles(obs[:, :3], obs[:, 3]))
    if not checker.config_free(q):
        what = (
            "an obstacle covers the start configuration" if len(obs) else "the start configuration collides with itself"
        )
        raise InputError(f"{what} (clearance margin {planner.options.margin} m)")
    return Goal(target, tolerance=0.01), obstacles


def plan_query(planner: LatentGraphPlanner, query: Query) -> PlanResult:
    goal, obstacles = check_query(planner, query)
    return planner.plan(np.asarray(query.start_q, float), goal, obstacles)


def plan_static_tasks(
    planner: LatentGraphPlanner, sc: Scenarios, progress=None
) -> tuple[dict[int, PlanRecord], dict[int, str]]:
    """Plan every static task of `sc` with its obstacles frozen at t = 0: ({i: plan}, {i: failure reason})."""
    plans, reasons = {}, {}
    for i in np.flatnonzero(sc.kind == 0):
        i = int(i)
        goal = Goal(np.asarray(sc.target[i], float), tolerance=min(0.01, float(sc.catch_radius)))
        res = planner.plan(np.asarray(sc.start_q[i], float), goal, sc.obstacles(i))
        plans[i] = PlanRecord(res.q, res.t, bool(res.success), float(res.plan_ms))
        if not res.success:
            reasons[i] = res.reason
        if progress:
            progress(1)
    return plans, reasons


def random_static_tasks(count: int, seed: int, n_obstacles: int = 2, clearance: float = 0.02) -> Scenarios:
    """Static tasks for tests and benchmarks: a free start, the catch point of another free configuration
    as target, and sphere obstacles (r 4-10 cm) keeping `clearance` m from both (not from the way between)."""
    rng = np.random.default_rng(seed)
    starts = free_configurations(rng, count)
    ends = free_configurations(rng, count)
    p0 = np.full((count, n_obstacles, 3), np.nan)
    rad = np.full((count, n_obstacles), np.nan)
    for i in range(count):
        for j in range(n_obstacles):
            for _ in range(100):
                c = rng.uniform([-0.7, -0.7, 0.05], [0.7, 0.7, 1.0])
                r = rng.uniform(0.04, 0.1)
                ch = CollisionChecker(c[None], np.array([r]), margin=clearance)
                if ch.config_free(starts[i]) and ch.config_free(ends[i]):
                    p0[i, j], rad[i, j] = c, r
                    break
    return Scenarios(
        kind=np.zeros(count, np.int8),
        start_q=starts,
        target=catch_point(ends),
        ball_p0=np.full((count, 3), np.nan),
        ball_v0=np.full((count, 3), np.nan),
        obstacle_p0=p0,
        obstacle_v=np.zeros((count, n_obstacles, 3)),
        obstacle_radius=rad,
        time_limit=np.full(count, 5.0),
        seed=np.arange(count, dtype=np.int64),
    )
