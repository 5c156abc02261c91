"""The one obstacle type: spheres moving at constant velocity.

Scenario files store them as NaN-padded slots (`dvi.data.schema.Scenarios.obstacles(i)` turns a
task's slots into this type); planners, the control loop, the judge and the report all take it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Obstacles:
    """M spheres at one instant: centres (M, 3) m, radii (M,) m, velocities (M, 3) m/s (zero: static).

    `at(dt)` moves them on at their constant velocities; `centres_at(times)` gives their centres
    at several look-ahead times at once.
    """

    centres: np.ndarray
    radii: np.ndarray
    velocities: np.ndarray | None = None  # None is taken as zero

    def __post_init__(self) -> None:
        c = np.asarray(self.centres, dtype=float).reshape(-1, 3)
        r = np.asarray(self.radii, dtype=float).reshape(-1)
        v = np.zeros_like(c) if self.velocities is None else np.asarray(self.velocities, dtype=float).reshape(-1, 3)
        if not len(c) == len(r) == len(v):
            raise ValueError(f"obstacle centres {c.shape}, radii {r.shape} and velocities {v.shape} do not match")
        object.__setattr__(self, "centres", c)
        object.__setattr__(self, "radii", r)
        object.__setattr__(self, "velocities", v)

    @staticmethod
    def none() -> Obstacles:
        return Obstacles(np.zeros((0, 3)), np.zeros(0))

    @staticmethod
    def from_rows(rows: np.ndarray) -> Obstacles:
        """Static spheres from rows (M, 4) x, y, z, r in m (the `dvi plan --obstacle` form)."""
        rows = np.asarray(rows, dtype=float).reshape(-1, 4)
        return Obstacles(rows[:, :3], rows[:, 3])

    def __len__(self) -> int:
        return len(self.radii)

    @property
    def still(self) -> np.ndarray:
        """(M,) bool: the spheres that do not move (speed <= 1e-9 m/s)."""
        return np.linalg.norm(self.velocities, axis=1) <= 1e-9

    @property
    def moving(self) -> bool:
        return not self.still.all()

    def split(self) -> tuple[Obstacles, Obstacles]:
        """(the spheres that stand still, the ones that move)."""
        still = self.still
        return self.subset(still), self.subset(~still)

    def at(self, dt: float) -> Obstacles:
        """The obstacles moved on for dt seconds at their constant velocities."""
        if dt == 0 or not self.moving:
            return self
        return Obstacles(self.centres + dt * self.velocities, self.radii, self.velocities)

    def centres_at(self, times: np.ndarray) -> np.ndarray:
        """Centres (T, M, 3) m at look-ahead times (T,) s from now."""
        times = np.asarray(times, dtype=float).reshape(-1)
        return self.centres[None] + times[:, None, None] * self.velocities[None]

    def frozen(self) -> Obstacles:
        """The same spheres standing still where they are now."""
        return Obstacles(self.centres, self.radii)

    def inflated(self, margin: float) -> Obstacles:
        """Every radius grown by `margin` m."""
        return Obstacles(self.centres, self.radii + margin, self.velocities)

    def subset(self, keep: np.ndarray) -> Obstacles:
        """The obstacles selected by a boolean mask or index array."""
        return Obstacles(self.centres[keep], self.radii[keep], self.velocities[keep])

    def sweep_times(self, sweep_s: float, step: float | np.ndarray) -> list[np.ndarray]:
        """Per sphere, look-ahead times (n_m,) s from 0 to sweep_s at which its centre is sampled at most
        step m apart (step: one or (M,) m): 1 + ceil(speed sweep_s / step) times evenly spaced, or [0] for a
        sphere that does not move (or sweep_s = 0)."""
        steps = np.broadcast_to(np.asarray(step, dtype=float), self.radii.shape)
        out = []
        for v, h in zip(self.velocities, steps):
            speed = float(np.linalg.norm(v))
            n = 1 + (int(np.ceil(speed * sweep_s / h)) if sweep_s > 0 and speed > 0 else 0)
            out.append(np.linspace(0.0, sweep_s, n) if n > 1 else np.zeros(1))
        return out

    def swept(self, sweep_s: float, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Capsules covering each sphere from now to `sweep_s` s ahead, inflated by `margin` m:
        segment ends a (M, 3), b (M, 3) m and radii (M,) m (contiguous, for the compiled kernels)."""
        a = np.ascontiguousarray(self.centres)
        b = np.ascontiguousarray(a + max(sweep_s, 0.0) * self.velocities)
        return a, b, np.ascontiguousarray(self.radii + margin)
