"""A tiny evaluation (stand-in planner, 2 generated tasks) written, read back, re-checked and reported."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from dvi.data.schema import read_evaluation, write_evaluation, write_scenarios
from dvi.evaluation.recheck import recheck
from dvi.evaluation.report import ROUTES, ReportConfig, build_report
from dvi.evaluation.run import EvaluateConfig, evaluate


def _row(section: str, name: str) -> str:
    return next(line for line in section.splitlines() if line.startswith(f"| {name} |"))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from dvi.tasks.scenarios import ScenarioConfig, generate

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
        assert r.failure_reason.shape == (2,) and r.ran.tolist() == [True, True]


def test_report_built_from_tiny_evaluation(tiny):
    d, _ = tiny
    path = build_report(d / "ev.h5", d / "report", ReportConfig(gif=True))
    text = path.read_text()
    for heading in (
        "Success ratio per method",
        "Planning time",
        "Embedding dimension ablation",
        "Estimator ablation",
        "Independent re-check",
        "Why episodes failed",
    ):
        assert heading in text
    # The measured figures are those of episodes.csv / calls.csv, which a reader can load in one line each.
    episodes = pd.read_csv(d / "report" / "episodes.csv")
    calls = pd.read_csv(d / "report" / "calls.csv")
    success = text.split("## Success ratio per method")[1].split("\n## ")[0]
    timing = text.split("## Planning time")[1].split("\n## ")[0]
    for (name, kind), g in episodes[episodes["run"]].groupby(["method", "kind"]):
        cells = [c.strip() for c in _row(success, name).strip("|").split("|")]
        assert cells[1 if kind == "static" else 3] == f"{100 * g['success'].mean():.1f}% (n={len(g)})"
    for name, g in calls.groupby("method"):
        cells = [c.strip() for c in _row(timing, name).strip("|").split("|")]
        assert cells[1:3] == [str(len(g)), f"{g['plan_ms'].median():.2f}"]
    # Every planning call is counted once in "How the plans were found": the columns add up to the calls.
    _, res = read_evaluation(d / "ev.h5")
    header = "| method | calls | " + " | ".join(str(r) for r in ROUTES) + " | other | no point to plan for | failed |"
    rows = text.split(header)[1].split("\n\n")[0].strip().splitlines()[1:]
    assert len(rows) == len(res)
    for row in rows:
        name, calls, *parts = [c.strip() for c in row.strip("|").split("|")]
        assert int(calls) == len(res[name].plan_ms) == sum(map(int, parts)) > 0
    for f in ("success.png", "planning_time.png", "interception.png", "episode.gif"):
        assert (d / "report" / f).stat().st_size > 1000


def test_report_sets_easy_beside_blocking_and_against_the_ceiling(tiny, tmp_path):
    import json

    from dvi.errors import ArtifactError

    d, sc = tiny
    attrs, res = read_evaluation(d / "ev.h5", with_episodes=False)
    ceiling = tmp_path / "ceiling.json"
    solved = (np.asarray(sc.kind) == 0).tolist()  # the static task is solvable, the throw is not
    ceiling.write_text(json.dumps({"scenarios_sha256": attrs["scenarios_sha256"], "solved": solved}))
    text = build_report(
        d / "ev.h5",
        tmp_path / "r",
        ReportConfig(gif=False, beside=d / "ev.h5", label="blocking", beside_label="easy", ceiling=ceiling),
    ).read_text()
    assert "## Blocking and easy tasks side by side" in text
    assert "| method | static (blocking) | flying (blocking) | static (easy) | flying (easy) |" in text
    section = text.split("## Against what is possible")[1].split("\n## ")[0]
    assert "solves 1 of 1 static and 0 of 1 flying tasks" in section
    for name, _r in res.items():
        row = next(line for line in section.splitlines() if line.startswith(f"| {name} |"))
        assert row.count("(n=1)") == 3  # static all, static solved, flying all; flying solved: none
    ceiling.write_text(json.dumps({"scenarios_sha256": "0" * 64, "solved": [True, True]}))
    with pytest.raises(ArtifactError, match="labels other tasks than this evaluation's"):
        build_report(d / "ev.h5", tmp_path / "r2", ReportConfig(gif=False, ceiling=ceiling))


def test_throws_from_the_front_and_the_side_are_reported_apart():
    from dvi.evaluation.report import direction_section

    # Tasks: a static one, three throws from the front and two from the side; two methods.
    directions = np.array(["", "front", "front", "front", "side", "side"])
    success = {"a": [True, True, False, True, False, True], "b": [True, False, False, False, True, True]}
    episodes = pd.DataFrame(
        [
            {"method": m, "task": i, "kind": "static" if i == 0 else "flying", "run": True, "success": ok}
            for m, oks in success.items()
            for i, ok in enumerate(oks)
        ]
    )
    episodes["method"] = episodes["method"].astype(pd.CategoricalDtype(["a", "b"]))
    episodes["kind"] = episodes["kind"].astype(pd.CategoricalDtype(["static", "flying"], ordered=True))
    solved = np.array([True, True, True, False, True, False])
    text = "\n".join(direction_section(episodes, directions, solved))
    assert "| method | front (all) | side (all) | front (ceiling solves) | side (ceiling solves) |" in text
    assert _row(text, "a") == "| a | 66.7% (n=3) | 50.0% (n=2) | 50.0% (n=2) | 0.0% (n=1) |"
    assert _row(text, "b") == "| b | 0.0% (n=3) | 100.0% (n=2) | 0.0% (n=2) | 100.0% (n=1) |"
    assert "ceiling" not in "\n".join(direction_section(episodes, directions, None))
    assert direction_section(episodes, np.array(["", "front", "front", "front", "front", "front"]), solved) == []
