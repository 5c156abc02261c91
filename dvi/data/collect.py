"""`dvi collect`: the paper's 18-column samples from PyBullet.

Each sample is a configuration drawn uniformly inside the datasheet limits (less a
margin) and free of self-collision, its catch point and hand quaternion, a point
obstacle, and a flag from an exact mesh check: 1.0 when the arm comes within
`obstacle_radius` of the point. Half the points are aimed inside the arm's sphere
model and half anywhere in the workspace box, and each is redrawn (up to
`max_tries` times) until its exact label matches the label it was aimed at, which
keeps the colliding fraction near one half.

Work is split into fixed chunks, each seeded from (seed, chunk index), so the
output is the same whatever the executor (`local` process pool or `ray`, `dvi.executor`)
and the number of workers.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dvi.data.schema import Samples
from dvi.data.validate import MAX_ROWS, MAX_WORKERS, check_count, check_seed
from dvi.errors import InputError
from dvi.executor import ExecutorConfig, check_executor, open_executor
from dvi.world.checker import self_collision_candidates
from dvi.world.kinematics import catch_point, hand_quaternion
from dvi.world.limits import SAMPLING_MARGIN, sample_uniform
from dvi.world.panda import shared_world
from dvi.world.spheres import panda_spheres

#: Axis-aligned box (m) from which "free" obstacle points are drawn: the arm's reach and more.
WORKSPACE_LO = np.array([-1.0, -1.0, -0.2])
WORKSPACE_HI = np.array([1.0, 1.0, 1.4])


@dataclass(frozen=True)
class CollectConfig:
    samples: int
    seed: int = 0
    workers: int = 0  # 0 = every core
    obstacle_radius: float = 0.05  # m
    margin: float = SAMPLING_MARGIN  # rad kept from each joint limit
    chunk: int = 2000  # samples per independently seeded chunk
    max_tries: int = 8  # redraws of an obstacle point to match its aimed label
    executor: str = "local"  # local | ray (dvi.executor); the samples are the same either way
    ray_address: str | None = None  # a running Ray cluster (None: RAY_ADDRESS, else a local instance)

    def __post_init__(self) -> None:
        if self.samples <= 0:
            raise InputError(f"--samples must be a positive whole number, got {self.samples}")
        check_count(self.samples, "--samples", MAX_ROWS, "the most rows a dvi samples file may hold")
        check_seed(self.seed)
        if not 0 < self.obstacle_radius <= 1.0:
            raise InputError(f"--obstacle-radius must be > 0 m and <= 1 m, got {self.obstacle_radius}")
        if not 0 <= self.workers <= MAX_WORKERS:
            raise InputError(f"--workers must be from 0 (all cores) to {MAX_WORKERS}, got {self.workers}")
        check_executor(self.executor)


def free_configurations(rng: np.random.Generator, n: int, margin: float = SAMPLING_MARGIN) -> np.ndarray:
    """(n, 7) rad: uniform configurations inside the limits with no self-collision."""
    world = shared_world()
    kept: list[np.ndarray] = []
    while len(kept) < n:
        batch = sample_uniform(rng, max(16, int((n - len(kept)) * 1.25)), margin)
        for q, pairs in zip(batch, self_collision_candidates(batch)):
            world.set_q(q)
            if not world.self_collision_pairs(pairs):
                kept.append(q)
    return np.asarray(kept[:n])


def collect_chunk(seed: int, index: int, n: int, config: CollectConfig) -> np.ndarray:
    """(n, 18) float64 samples of chunk `index`, seeded from (seed, index)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, index]))
    world = shared_world()
    model = panda_spheres()
    q = free_configurations(rng, n, config.margin)
    ee = catch_point(q)
    quat = hand_quaternion(q)
    centres = model.world_centres(q)  # (n, S, 3)
    r = config.obstacle_radius
    aim = rng.random(n) < 0.5  # True: aim the point at the arm
    obstacle = np.empty((n, 3))
    flag = np.empty(n)
    for i in range(n):
        world.set_q(q[i])
        for _ in range(config.max_tries):
            if aim[i]:
                s = rng.integers(len(model.radius))
                d = rng.normal(size=3)
                d *= model.radius[s] * rng.random() ** (1 / 3) / np.linalg.norm(d)
                p = centres[i, s] + d
            else:
                p = WORKSPACE_LO + (WORKSPACE_HI - WORKSPACE_LO) * rng.random(3)
            hit = world.sphere_collides(p, r)
            if hit == aim[i]:
                break
        obstacle[i], flag[i] = p, float(hit)
    return np.hstack([q, ee, quat, obstacle, flag[:, None]])


def _chunks(config: CollectConfig) -> list[tuple[int, int]]:
    sizes = []
    left = config.samples
    while left > 0:
        sizes.append(min(config.chunk, left))
        left -= sizes[-1]
    return list(enumerate(sizes))


def collect(config: CollectConfig, progress: Callable[[int], None] | None = None) -> Samples:
    """Draw `config.samples` samples; `progress(k)` is called as each k samples are done."""
    chunks = _chunks(config)
    workers = config.workers or os.cpu_count() or 1
    if config.executor == "local":
        workers = min(workers, len(chunks))
    results: dict[int, np.ndarray] = {}
    # an error, Ctrl-C or SIGTERM stops every worker at once: none outlives the command
    with open_executor(ExecutorConfig(config.executor, workers, config.ray_address), "fork") as ex:
        items = [(config.seed, i, n, config) for i, n in chunks]
        for k, data in ex.run(collect_chunk, items):
            index, n = chunks[k]
            results[index] = data
            if progress:
                progress(n)
    data = np.vstack([results[i] for i, _ in chunks]).astype(np.float32)
    return Samples(data, config.obstacle_radius, config.seed)
