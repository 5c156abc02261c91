"""`benchmarks/variants.py`'s variant syntax (which option each key sets, the refusal of unknown keys) and the
throws of scenario files with their ceiling labels (`benchmarks/_common.py`)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from benchmarks._common import throws_of
from dvi.control.options import ControlOptions, leaf_keys

_SPEC = importlib.util.spec_from_file_location(
    "variants", Path(__file__).resolve().parents[2] / "benchmarks" / "variants.py"
)
variants = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(variants)


def test_base_overrides_nothing():
    assert variants.parse_variant("base") == ({}, {}, {})


def test_each_key_goes_to_its_layer_with_its_type():
    control, planner, estimator = variants.parse_variant(
        "alternative_candidates=8,arrival_margin_s=0.02,face_throw=false,goal_alternatives=32,"
        "alternative_spread=0.5/1.0,release_frames=3"
    )
    keys = leaf_keys()
    assert control == {keys["alternative_candidates"]: 8, keys["arrival_margin_s"]: 0.02, keys["face_throw"]: False}
    assert isinstance(control[keys["alternative_candidates"]], int)
    varied = ControlOptions().with_values(control).flat()
    assert (varied["alternative_candidates"], varied["arrival_margin_s"], varied["face_throw"]) == (8, 0.02, False)
    assert varied["alternative_budget_s"] == ControlOptions().flat()["alternative_budget_s"]
    assert planner == {"goal_alternatives": 32, "alternative_spread": (0.5, 1.0)}
    assert estimator == {"release_frames": 3}


def test_unknown_key_and_missing_value_are_refused():
    with pytest.raises(ValueError, match=r"unknown variant key 'alternatives'; valid: .*goal_alternatives"):
        variants.parse_variant("alternatives=8")
    with pytest.raises(ValueError, match=r"variant item 'face_throw' is not key=value"):
        variants.parse_variant("face_throw")
    with pytest.raises(ValueError):
        variants.parse_variant("alternative_candidates=eight")


def _ceiling_file(path: Path, scenarios: Path, solved: list[bool], sha256: str | None = None) -> Path:
    import json

    from dvi.data.artifact import sha256_file

    path.write_text(
        json.dumps(
            {"scenarios": str(scenarios), "solved": solved, "scenarios_sha256": sha256 or sha256_file(scenarios)}
        )
    )
    return path


def test_throws_of_lists_the_throws_of_every_file_with_the_ceiling_labels(tmp_path, tiny_scenarios):
    from dvi.data.schema import write_scenarios

    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    for path in (a, b):
        write_scenarios(path, tiny_scenarios())  # task 0 static, task 1 a throw
    throws, solved = throws_of([str(a), str(b)], [])
    assert throws == [(str(a), 1), (str(b), 1)] and solved is None
    ceilings = [
        str(_ceiling_file(tmp_path / "a.json", a, [True, False])),
        str(_ceiling_file(tmp_path / "b.json", b, [False, True])),
    ]
    throws, solved = throws_of([str(a), str(b)], ceilings)
    assert throws == [(str(a), 1), (str(b), 1)]
    assert solved.tolist() == [False, True]


def test_throws_of_refuses_a_ceiling_of_other_tasks_and_a_count_that_differs(tmp_path, tiny_scenarios):
    from dvi.data.schema import write_scenarios
    from dvi.errors import ArtifactError

    a = tmp_path / "a.h5"
    write_scenarios(a, tiny_scenarios())
    other = _ceiling_file(tmp_path / "other.json", a, [True, True], sha256="0" * 64)
    with pytest.raises(
        ArtifactError, match=r"^.*other\.json labels other tasks than this evaluation's \(scenario hash differs\)$"
    ):
        throws_of([str(a)], [str(other)])
    with pytest.raises(ValueError, match=r"^give one ceiling file per scenarios file, or none \(2 for 1\)$"):
        throws_of([str(a)], [str(other), str(other)])
