"""Success against task difficulty: where each method breaks.

Three measures of a task, from the scenarios file alone: the throw speed |v0| (flying tasks),
the speed of its fastest obstacle (0 when every obstacle stands still) and its number of
obstacles. Tasks are put in bins of each measure (quantile bins, so each holds about as many
tasks; "still" obstacles are a bin of their own) and the success ratio of every method over
the tasks it ran in each bin is one line per method.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dvi.data.schema import MethodResult, Scenarios

#: A quantile bin holds at least this many tasks (fewer bins for a small evaluation).
MIN_PER_BIN = 5


@dataclass(frozen=True)
class DifficultyPanel:
    """One measure: bin labels, tasks per bin, and per method the success ratio in each bin (NaN: none run)."""

    title: str
    labels: list[str]
    counts: list[int]
    rates: dict[str, np.ndarray]


def task_measures(sc: Scenarios) -> dict[str, np.ndarray]:
    """Per task (S,): throw speed (m/s, NaN for static tasks), fastest obstacle speed (m/s), obstacle count."""
    used = sc.occupied
    speed = np.linalg.norm(np.nan_to_num(sc.obstacle_v), axis=-1)
    return {
        "throw": np.where(np.asarray(sc.kind) == 1, np.linalg.norm(sc.ball_v0, axis=1), np.nan),
        "obstacle_speed": np.where(used, speed, 0.0).max(axis=1) if used.size else np.zeros(len(sc)),
        "obstacles": used.sum(axis=1),
    }


def _quantile_bins(x: np.ndarray, n: int, unit: str, digits: int = 1) -> tuple[np.ndarray, list[str]]:
    """Bin index per value of x (-1 for NaN) in up to n quantile bins, and their labels 'a-b unit'."""
    idx = np.full(len(x), -1)
    ok = np.isfinite(x)
    if not ok.any():
        return idx, []
    n = max(1, min(n, int(ok.sum()) // MIN_PER_BIN))
    edges = np.unique(np.round(np.quantile(x[ok], np.linspace(0, 1, n + 1)), 6))
    if len(edges) < 2:
        idx[ok] = 0
        return idx, [f"{x[ok][0]:.{digits}f} {unit}"]
    idx[ok] = np.clip(np.searchsorted(edges, x[ok], side="right") - 1, 0, len(edges) - 2)
    labels = [f"{edges[k]:.{digits}f}-{edges[k + 1]:.{digits}f} {unit}" for k in range(len(edges) - 1)]
    used = [k for k in range(len(labels)) if np.any(idx == k)]  # drop empty bins (ties at an edge)
    remap = {k: n for n, k in enumerate(used)}
    idx[ok] = [remap[k] for k in idx[ok]]
    return idx, [labels[k] for k in used]


def _panel(title: str, idx: np.ndarray, labels: list[str], results: dict[str, MethodResult]) -> DifficultyPanel:
    counts = [int(np.sum(idx == k)) for k in range(len(labels))]
    rates = {}
    for name, r in results.items():
        run = np.asarray(r.ran, bool)
        vals = []
        for k in range(len(labels)):
            m = (idx == k) & run
            vals.append(float(np.asarray(r.success, bool)[m].mean()) if m.any() else np.nan)
        rates[name] = np.array(vals)
    return DifficultyPanel(title, labels, counts, rates)


def difficulty_panels(results: dict[str, MethodResult], sc: Scenarios, bins: int = 4) -> list[DifficultyPanel]:
    """The three panels: throw speed (flying tasks), fastest obstacle speed and number of obstacles (all tasks)."""
    m = task_measures(sc)
    panels = []
    idx, labels = _quantile_bins(m["throw"], bins, "m/s")
    if labels:
        panels.append(_panel("throw speed (flying tasks)", idx, labels, results))
    ov = m["obstacle_speed"]
    still = ov <= 1e-9
    idx = np.full(len(ov), -1)
    labels = []
    if still.any():
        idx[still] = 0
        labels.append("still")
    if (~still).any():
        moving = np.where(still, np.nan, ov)
        sub, sub_labels = _quantile_bins(moving, max(1, bins - 1), "m/s", 2)
        idx[~still] = sub[~still] + len(labels)
        labels += sub_labels
    panels.append(_panel("fastest obstacle speed (all tasks)", idx, labels, results))
    counts = m["obstacles"]
    values = sorted({int(c) for c in counts})
    idx = np.array([values.index(int(c)) for c in counts])
    panels.append(_panel("number of obstacles (all tasks)", idx, [str(v) for v in values], results))
    return panels


def make_difficulty_figure(results: dict[str, MethodResult], sc: Scenarios):
    """The success-vs-difficulty figure (one panel per measure, one line per method: x = bin index, y = success
    in %), still open, and its panels; the caller saves and closes it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = difficulty_panels(results, sc)
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4.3), squeeze=False)
    markers = "osD^v<>phX*"
    for ax, panel in zip(axes[0], panels):
        x = np.arange(len(panel.labels))
        for n, (name, rate) in enumerate(panel.rates.items()):
            ax.plot(x, 100 * rate, marker=markers[n % len(markers)], ms=4, lw=1.3, label=name)
        ax.set_xticks(x, [f"{lab}\n(n={c})" for lab, c in zip(panel.labels, panel.counts)], fontsize=7)
        ax.set_ylim(-3, 103)
        ax.set_title(panel.title, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("success (%)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    ncol = min(len(labels), 7)
    fig.legend(handles, labels, loc="lower center", ncol=max(ncol, 1), fontsize=7, frameon=False)
    rows = -(-len(labels) // max(ncol, 1))
    fig.tight_layout(rect=(0, 0.05 + 0.045 * rows, 1, 1))
    return fig, panels


def difficulty_figure(results: dict[str, MethodResult], sc: Scenarios, path, fmt: str = "png") -> list[DifficultyPanel]:
    """Write the success-vs-difficulty figure (see make_difficulty_figure) to `path`; returns its panels."""
    import matplotlib.pyplot as plt  # matplotlib: slow to import

    fig, panels = make_difficulty_figure(results, sc)
    fig.savefig(path, dpi=110, format=fmt)
    plt.close(fig)
    return panels
