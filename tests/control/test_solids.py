"""A box in a task: the judge, the independent re-check and the loop's foresight measure the box itself,
not its bounding sphere; joint-goal tasks are refused by the loop in one line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dvi.control.loop import ControlOptions, run_episode
from dvi.control.motion import SampledPath
from dvi.control.simulation import Simulation
from dvi.control.truth import judge
from dvi.data.schema import Scenarios
from dvi.evaluation.recheck import recheck
from dvi.planners.direct import DirectPlanner
from dvi.world.fast import sphere_world
from dvi.world.limits import Q_READY
from dvi.world.obstacles import BOX
from dvi.world.timing import time_parameterize
from tests.control.helpers import Q_GOAL, static_task

#: A thin plate (half-extents 2 x 20 x 20 cm) whose near face stands `gap` m off a sphere of the arm's model
#: halfway along the straight motion: its bounding sphere (r = 28 cm) swallows the arm there.
HALF = np.array([0.02, 0.2, 0.2])


def _box_task(gap: float) -> tuple[Scenarios, np.ndarray, np.ndarray]:
    q, t = time_parameterize(np.vstack([Q_READY, Q_GOAL]))
    mid = sphere_world((0.5 * (Q_READY + Q_GOAL))[None])[0]
    hand = mid[-3]
    centre = hand + np.array([HALF[0] + 0.13 + gap, 0.0, 0.0])
    sc = static_task()
    box = Scenarios(
        **{
            **{f.name: getattr(sc, f.name) for f in dataclasses.fields(sc)},
            "obstacle_p0": centre[None, None],
            "obstacle_v": np.zeros((1, 1, 3)),
            "obstacle_radius": None,
            "obstacle_shape": np.array([[BOX]], np.int8),
            "obstacle_size": HALF[None, None],
            "obstacle_quat": np.array([[[0.0, 0.0, 0.0, 1.0]]]),
        }
    )
    return box, q, t


#: The loop blind to the box (the planner is too): no lambda_obs trigger, no path check, no evasion.
BLIND = ControlOptions().with_values(
    {"replan.lambda_obs": 0.0, "replan.block_check_every": 10**9, "safety.evasion": False}
)


def test_the_judge_and_the_recheck_measure_the_box_not_its_bounding_sphere():
    sc, _, _ = _box_task(0.05)
    obs = sc.obstacles(0)
    assert obs.radii[0] == pytest.approx(np.linalg.norm(HALF)) and not obs.all_spheres
    ep = run_episode(sc, 0, DirectPlanner(), options=BLIND)
    ts, qs = ep.t, ep.q
    verdict = judge(sc, 0, ts, qs)
    # the motion ends on the target: caught, and clear of the box, though inside its bounding sphere
    assert verdict.success and not verdict.collided and verdict.min_clearance > 0.0
    assert recheck(sc, 0, ts, qs) == (True, "")
    centres = sphere_world(qs)
    assert (np.linalg.norm(centres - obs.centres[0], axis=2) < obs.radii[0]).any()  # the bounding sphere is hit


def test_a_box_on_the_way_is_a_contact_for_both():
    sc, _, _ = _box_task(-0.2)  # moved 20 cm into the arm's way
    ep = run_episode(sc, 0, DirectPlanner(), options=BLIND)
    ts, qs = ep.t, ep.q
    verdict = judge(sc, 0, ts, qs)
    assert verdict.collided and verdict.reason.startswith("collision with obstacle 0 at t=")
    ok, why = recheck(sc, 0, ts, qs)
    assert not ok and why.startswith("touches obstacle 0 at t=")


def test_the_loops_foresight_sees_the_box():
    for gap, blocked in ((0.05, False), (-0.2, True)):
        sc, q, t = _box_task(gap)
        sim = Simulation(sc, 0)
        sim.motion.path = SampledPath(q, t, 0.0)
        assert (sim.path_blocked() is not None) == blocked


def test_the_loop_refuses_a_joint_goal_task():
    sc = static_task()
    joint = Scenarios(
        **{
            **{f.name: getattr(sc, f.name) for f in dataclasses.fields(sc)},
            "kind": np.array([2], np.int8),
            "target": np.full((1, 3), np.nan),
            "goal_q": Q_GOAL[None],
        }
    )
    with pytest.raises(ValueError, match=r"^task 0 is a joint-goal task \(kind 2\), which the control loop does not"):
        Simulation(joint, 0)
