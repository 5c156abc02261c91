"""ControlOptions: groups addressed as group.name, set from text, validated with one-line errors."""

from __future__ import annotations

import dataclasses

import pytest

from dvi.control.options import GROUPS, ControlOptions, option_keys, options_help, parse_settings
from dvi.errors import InputError


def test_every_key_sets_its_option_and_leaf_names_are_unique():
    keys = option_keys()
    leaves = [k.rsplit(".", 1)[-1] for k in keys]
    assert len(leaves) == len(set(leaves)) == len(ControlOptions().flat())
    assert keys[0] == "dt" and {k.split(".")[0] for k in keys[1:]} == set(GROUPS)
    o = ControlOptions().with_values({"replan.lambda_obs": "0.07", "interception.attempts": "5"})
    assert o.replan.lambda_obs == 0.07 and o.interception.attempts == 5 and isinstance(o.interception.attempts, int)
    assert o.flat()["lambda_obs"] == 0.07 and o.replan.lambda_obj == ControlOptions().replan.lambda_obj
    off = ControlOptions().with_values({"safety.evasion": "false", "interception.face_throw": False})
    assert off.safety.evasion is False and off.interception.face_throw is False
    assert ControlOptions().with_values({}) == ControlOptions()
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.replan.lambda_obs = 1.0


def test_bad_keys_and_values_are_one_line_errors_naming_the_choices():
    with pytest.raises(InputError, match=r"^unknown control option 'replan\.lambda'; valid: dt, replan\.lambda_obs,"):
        ControlOptions().with_values({"replan.lambda": 1})
    with pytest.raises(InputError, match=r"^unknown control option 'lambda_obs'; valid: dt, "):
        ControlOptions().with_values({"lambda_obs": 1})
    with pytest.raises(InputError, match=r"^control option interception\.attempts takes an integer, got '2\.5'$"):
        ControlOptions().with_values({"interception.attempts": "2.5"})
    with pytest.raises(InputError, match=r"^control option safety\.evasion takes true or false, got 'maybe'$"):
        ControlOptions().with_values({"safety.evasion": "maybe"})
    with pytest.raises(InputError, match=r"^control option replan\.lambda_obs must be finite and >= 0, got -1\.0$"):
        ControlOptions().with_values({"replan.lambda_obs": -1})
    with pytest.raises(InputError, match=r"^--set takes group\.name=value, got 'replan\.retry_s'$"):
        parse_settings(["replan.retry_s"])
    assert parse_settings(["replan.retry_s = 0.2", "dt=0.005"]) == {"replan.retry_s": "0.2", "dt": "0.005"}


def test_the_help_lists_every_key_with_its_default():
    text = options_help()
    assert text.startswith("dt (0.00416667), replan.lambda_obs (0.05), ")
    assert "safety.evasion (true)" in text and text.count(", ") == len(option_keys()) - 1
