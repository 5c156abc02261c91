"""Imports run one way (docs/design.md, "How the packages depend on each other"): every import inside `dvi/`,
at module level or inside a function, points to a lower layer, so there is no cycle."""

import ast
from pathlib import Path

import dvi

#: Rank of each top-level package or module of dvi; imports go from higher to lower ranks only.
RANK = {
    "__init__": 0,
    "errors": 0,
    "pool": 0.1,
    "executor": 0.2,
    "world": 1,
    "data": 2,
    "model": 3,
    "graph": 3,
    "tracking": 3,
    "tasks": 3,
    "tuning": 4,
    "planners": 5,
    "control": 6,
    "evaluation": 7,
    "commands": 8,
    "cli": 9,
}
#: Imports allowed inside one rank (one way only).
SIDEWAYS = {("tasks", "tracking")}


def _edges():
    root = Path(dvi.__file__).parent
    for path in root.rglob("*.py"):
        src = path.relative_to(root).with_suffix("").parts[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("dvi."):
                yield src, node.module.split(".")[1], f"{path.relative_to(root)}:{node.lineno}"
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.startswith("dvi."):
                        yield src, alias.name.split(".")[1], f"{path.relative_to(root)}:{node.lineno}"


def test_every_package_has_a_rank():
    root = Path(dvi.__file__).parent
    names = {
        p.stem if p.is_file() else p.name for p in root.iterdir() if p.suffix == ".py" or (p / "__init__.py").exists()
    }
    assert names <= set(RANK), sorted(names - set(RANK))


def test_imports_point_down():
    wrong = [
        f"{where}: {src} imports {dst}"
        for src, dst, where in _edges()
        if src != dst and not (RANK[dst] < RANK[src] or (src, dst) in SIDEWAYS)
    ]
    assert not wrong, "\n".join(wrong)
