"""Failure classes of an episode, from its verdict, its executed motion and its planning calls."""

from __future__ import annotations

import math

import numpy as np

from dvi.control.loop import PlanCall
from dvi.control.truth import Verdict
from dvi.evaluation.records import failure_class


def _verdict(**kw) -> Verdict:
    base = {
        "success": False,
        "caught": False,
        "collided": False,
        "self_collided": False,
        "limits_ok": True,
        "catch_time": math.nan,
        "min_clearance": 0.1,
        "closest": 0.3,
        "reason": "no catch",
    }
    return Verdict(**{**base, **kw})


def _call(t, ok, route, arrival=math.nan):
    return PlanCall(t, 1.0, "start", ok, np.zeros(3), arrival, route, t)


T = np.arange(0, 1.0, 0.01)
STILL = np.zeros((len(T), 7))
MOVING = np.outer(T, np.ones(7))  # 1 rad/s


def test_hits_are_told_apart_by_speed_and_evasion():
    hit = _verdict(collided=True, min_clearance=-0.01, hit_time=0.5)
    assert failure_class(hit, T, STILL, [_call(0.0, True, "direct segment")]) == "hit while standing"
    assert failure_class(hit, T, MOVING, [_call(0.0, True, "direct segment")]) == "hit while moving"
    assert failure_class(hit, T, MOVING, [_call(0.4, True, "evasion", arrival=0.7)]) == "hit while evading"


def test_misses_are_told_apart_by_the_planning_calls():
    miss = _verdict()
    assert failure_class(miss, T, STILL, []) == "no path"
    assert failure_class(miss, T, STILL, [_call(0.0, True, "evasion", 0.3)]) == "no path"
    occupied = "the goal configuration is occupied by a moving obstacle whenever the arm could be there"
    assert failure_class(miss, T, STILL, [_call(0.0, True, "search"), _call(0.5, False, occupied)]) == "goal occupied"
    assert failure_class(miss, T, MOVING, [_call(0.0, True, "search")]) == "too slow"
    assert failure_class(_verdict(success=True, caught=True), T, MOVING, []) == ""
