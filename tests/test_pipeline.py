"""The whole DAG on a tiny preset (slow: `pytest -m slow`)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from dvi.data.schema import read_evaluation, read_scenarios
from dvi.evaluation.recheck import recheck

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_make_all_on_a_tiny_preset(tmp_path):
    d, a = tmp_path / "data", tmp_path / "artifacts"
    env = {**os.environ, "DVI_NO_PROGRESS": "1"}
    cmd = [
        "make",
        "-C",
        str(ROOT),
        "all",
        f"D={d}",
        f"A={a}",
        "SAMPLES=3000",
        "EPOCHS=2",
        "TASKS=4",
        "METHODS=dvae,rrtconnect",
        "WORKERS=1",
        "OMPL_BUDGET=0.2",
        f"PYTHON={sys.executable}",
    ]
    subprocess.run(cmd, check=True, env=env, timeout=1800)
    for name in ("samples.h5", "scenarios-eval.h5"):
        assert (d / name).is_file()
    for name in (
        "dvae.h5",
        "embedding.h5",
        "graph.h5",
        "graph-vae.h5",
        "graph-ambient.h5",
        "tracks.h5",
        "plan.h5",
        "evaluation.h5",
        "report/report.md",
    ):
        assert (a / name).is_file(), name
    _attrs, methods = read_evaluation(a / "evaluation.h5")
    sc = read_scenarios(d / "scenarios-eval.h5")
    for result in methods.values():
        for i, (t, q) in result.episodes.items():
            if result.success[i]:
                assert recheck(sc, i, t, q)[0]
