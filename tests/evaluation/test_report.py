"""A tiny evaluation (stand-in planner, 2 generated tasks) written, read back, re-checked and reported."""

from __future__ import annotations

import numpy as np
import pytest

from dvi.data.schema import read_evaluation, write_scenarios
from dvi.evaluation.recheck import recheck
from dvi.evaluation.report import ROUTES, build_report
from dvi.evaluation.run import EvaluateConfig, evaluate
from dvi.data.schema import write_evaluation


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from dvi.tracking.scenarios import ScenarioConfig, generate

    d = tmp_path_factory.mktemp("eval")
    sc = generate(ScenarioConfig(kind="mixed", count=2, seed=4))
    write_scenarios(d / "sc.h5", sc)
    cfg = EvaluateConfig(scenarios=d / "sc.h5", methods=("direct", "direct+oracle"))
    results = evaluate(cfg)
    write_evaluation(d / "ev.h5", d / "sc.h5", results, config=cfg)
    return d, sc


def test_evaluation_layout_and_recheck(tiny):
    d, sc = tiny
    attrs, res = read_evaluation(d / "ev.h5")
    assert attrs["schema"] == "dvi.evaluation/1" and len(attrs["scenarios_sha256"]) == 64
    assert set(res) == {"direct", "direct+oracle"}
    for r in res.values():
        assert r.success.shape == (2,) and r.replans.sum() == len(r.plan_ms) == len(r.plan_episode)
        assert set(r.episodes) == {0, 1}
        for i, (t, q) in r.episodes.items():
            assert np.diff(t).max() <= 0.01 and q.shape == (len(t), 7)
            if r.success[i]:
                assert recheck(sc, i, t, q) == (True, "")
        assert r.extra["failure_reason"].shape == (2,)


def test_report_built_from_tiny_evaluation(tiny):
    d, _ = tiny
    path = build_report(d / "ev.h5", d / "report", gif=True)
    text = path.read_text()
    for heading in ("Success ratio per method", "Planning time", "Embedding dimension ablation",
                    "Estimator ablation", "Independent re-check", "Why episodes failed"):
        assert heading in text
    assert "98.6%" in text  # the paper's EKF number beside ours
    # Every planning call is counted once in "How the plans were found": the columns add up to the calls.
    _, res = read_evaluation(d / "ev.h5")
    header = "| method | calls | " + " | ".join(str(r) for r in ROUTES) + " | other | failed |"
    rows = text.split(header)[1].split("\n\n")[0].strip().splitlines()[1:]
    assert len(rows) == len(res)
    for row in rows:
        name, calls, *parts = [c.strip() for c in row.strip("|").split("|")]
        assert int(calls) == len(res[name].plan_ms) == sum(map(int, parts)) > 0
    for f in ("success.png", "planning_time.png", "interception.png", "episode.gif"):
        assert (d / "report" / f).stat().st_size > 1000
