"""Where the episodes of an evaluation ran: per-episode host arrays, and the report's lines about them.

Planning time is real wall time, so every wall-time figure belongs to a machine. Each episode records the
host name, the CPU model and the CPUs its worker could use (`dvi.executor.host_info`); the evaluation file
stores them per task as `episode_host`, `episode_cpu` and `episode_cpus` under every method.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

HOST_FIELDS = ("episode_host", "episode_cpu", "episode_cpus")


def episode_hosts(records, n_tasks: int) -> dict[str, np.ndarray]:
    """Per-task host arrays (S,) from the episodes ("" and 0 for tasks not run)."""
    host = np.array([""] * n_tasks, dtype=object)
    cpu = np.array([""] * n_tasks, dtype=object)
    cpus = np.zeros(n_tasks, np.int64)
    for r in records:
        host[r.task], cpu[r.task], cpus[r.task] = r.host, r.cpu, r.cpus
    return {"episode_host": host.astype(str), "episode_cpu": cpu.astype(str), "episode_cpus": cpus}


def machines_lines(results: dict) -> list[str]:
    """Markdown lines for the report: how many machines ran the episodes, which CPUs, how many episodes each.

    `results` is {method: MethodResult} as `read_evaluation` returns it; files made before hosts were
    recorded give one line saying so."""
    counts: Counter = Counter()
    for r in results.values():
        if any(getattr(r, k) is None for k in HOST_FIELDS):
            continue
        ran = np.asarray(r.ran, bool)
        for h, c, n in zip(
            np.asarray(r.episode_host)[ran], np.asarray(r.episode_cpu)[ran], np.asarray(r.episode_cpus)[ran]
        ):
            if str(h):
                counts[(str(h), str(c), int(n))] += 1
    if not counts:
        return ["Where the episodes ran was not recorded in this evaluation."]
    hosts = sorted({h for h, _, _ in counts})
    cpus = sorted({c for _, c, _ in counts})
    total = sum(counts.values())
    machines = "1 machine" if len(hosts) == 1 else f"{len(hosts)} machines"
    lines = [
        f"The {total} episodes ran on {machines} ({', '.join(f'`{c}`' for c in cpus)}); planning times are "
        "wall times on these CPUs.",
        "",
        "| host | CPU | CPUs per worker | episodes |",
        "| --- | --- | ---: | ---: |",
    ]
    for (h, c, n), k in sorted(counts.items()):
        lines.append(f"| {h} | {c} | {n} | {k} |")
    return lines
