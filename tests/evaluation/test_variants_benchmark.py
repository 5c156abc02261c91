"""`benchmarks/variants.py`'s variant syntax: which option each key sets, and the refusal of unknown keys."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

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
        "alternative_spread=0.5/1.0,release_frames=3")
    assert control == {"alternative_candidates": 8, "arrival_margin_s": 0.02, "face_throw": False}
    assert isinstance(control["alternative_candidates"], int)
    assert planner == {"goal_alternatives": 32, "alternative_spread": (0.5, 1.0)}
    assert estimator == {"release_frames": 3}


def test_unknown_key_and_missing_value_are_refused():
    with pytest.raises(ValueError, match=r"unknown variant key 'alternatives'; valid: .*goal_alternatives"):
        variants.parse_variant("alternatives=8")
    with pytest.raises(ValueError, match=r"variant item 'face_throw' is not key=value"):
        variants.parse_variant("face_throw")
    with pytest.raises(ValueError):
        variants.parse_variant("alternative_candidates=eight")
