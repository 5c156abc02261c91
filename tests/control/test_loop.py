"""Scripted episodes of the unified control loop with the stand-in DirectPlanner: known outcomes, the
replan triggers, planning latency paid in simulated time."""

from __future__ import annotations

import time

import numpy as np

from dvi.control.controller import NO_CHOICE, planner_obstacles
from dvi.control.loop import ControlOptions, run_episode
from dvi.control.truth import judge, limit_violation
from dvi.evaluation.recheck import recheck
from dvi.planners.direct import DirectPlanner
from dvi.tracking.camera import Frame
from dvi.world.kinematics import catch_point
from dvi.world.limits import Q_READY
from dvi.world.timing import reach_time_bound
from tests.control.helpers import (
    Q_GOAL,
    FakeClock,
    ScriptedEstimator,
    SlowDirect,
    flying_task,
    flying_task_with,
    frames,
    static_task,
)


def _choose(c, cands, q_start, t_start, obstacles, deadline=np.inf):
    """The candidate `c`'s interception choice takes (None: none), with the controller's held goal and plan."""
    choice = c.interception.choose(cands, q_start, t_start, obstacles, c.plan.goal, c.plan.have_plan, deadline)
    return None if choice is None else choice.candidate


def _midpoint_obstacle():
    """A sphere on the straight joint-space line's catch-point path, halfway."""
    mid = catch_point((0.5 * (Q_READY + Q_GOAL))[None])[0]
    return mid


def test_free_static_task_succeeds_and_rechecks():
    sc = static_task()
    ep = run_episode(sc, 0, DirectPlanner())
    v = judge(sc, 0, ep.t, ep.q)
    assert v.success and v.caught and not v.collided and v.reason == ""
    assert len(ep.calls) == 1 and ep.calls[0].reason == "start"
    assert np.allclose(np.diff(ep.t), 1 / 240)
    assert recheck(sc, 0, ep.t, ep.q) == (True, "")
    assert limit_violation(ep.t, ep.q) == ""
    # it ends at the catch: within catch_radius at the last step only
    d = np.linalg.norm(catch_point(ep.q) - sc.target[0], axis=1)
    assert d[-1] <= sc.catch_radius < d[-2]


def test_blind_planner_through_an_obstacle_collides():
    sc = static_task(obstacles=[(_midpoint_obstacle(), np.zeros(3), 0.06)])
    ep = run_episode(
        sc,
        0,
        DirectPlanner(),
        options=ControlOptions().with_values({"replan.lambda_obs": 0.0, "safety.evasion": False}),
    )
    v = judge(sc, 0, ep.t, ep.q)
    assert v.collided and not v.success and v.min_clearance < 0
    assert v.reason.startswith("collision with obstacle 0 at t=")
    ok, why = recheck(sc, 0, ep.t, ep.q)
    assert not ok and "obstacle 0" in why


def test_obstacle_near_and_blocked_trigger_replans():
    # Approaching obstacle: it sits off the path and drives onto it.
    mid = _midpoint_obstacle()
    sc = static_task(obstacles=[(mid + np.array([0.0, 0.0, 0.5]), np.array([0.0, 0.0, -0.5]), 0.05)])
    frozen = FakeClock(0.0)  # planning takes no time: one answer
    ep = run_episode(sc, 0, DirectPlanner(frozen), clock=frozen)
    # threatened where its short motion ends (every retry_s), then within lambda_obs of the arm
    assert [(round(c.t, 3), c.reason) for c in ep.calls] == [
        (0.0, "start"),
        (0.1, "obstacle approaching"),
        (0.2, "obstacle approaching"),
        (0.221, "obstacle near"),
    ]
    assert judge(sc, 0, ep.t, ep.q).success
    # And a static obstacle right beside the path start triggers lambda_obs.
    q0_point = catch_point(Q_READY[None])[0]
    sc2 = static_task(obstacles=[(q0_point + np.array([0.0, 0.0, 0.11]), np.zeros(3), 0.05)])
    ep2 = run_episode(sc2, 0, DirectPlanner(), options=ControlOptions().with_values({"replan.lambda_obs": 0.5}))
    assert "obstacle near" in [c.reason for c in ep2.calls]


def test_planning_latency_is_paid_in_simulated_time():
    sc = static_task()
    slow = SlowDirect(0.2)  # every plan() call takes 200 ms of the loop's clock
    ep = run_episode(sc, 0, slow, clock=slow.clock)
    assert ep.calls[0].wall_ms == 200.0
    still = np.abs(ep.q - Q_READY).max(axis=1) < 1e-12
    first_move = int(np.argmin(still))
    assert first_move >= 48  # ceil(0.2 / (1/240)) steps at rest while the first plan was computed
    quick = SlowDirect(0.0)
    fast = run_episode(sc, 0, quick, clock=quick.clock)
    assert ep.t[-1] > fast.t[-1] + 0.15  # the catch came later (the blend catches up part of it)


def test_target_move_triggers_a_replan_and_the_ball_is_caught():
    # A slow ball (no gravity) crossing the catch region; the estimator's prediction jumps 8 cm at t = 0.5 s.
    goal = catch_point(Q_GOAL[None])[0]
    v = np.array([-0.4, 0.0, 0.0])
    p0 = goal - 0.9 * v  # at the goal point at t = 0.9 s
    sc = flying_task(p0, v)
    est = ScriptedEstimator(p0, v, jump_at=0.5, jump=np.array([0.0, 0.0, 0.08]))
    ep = run_episode(sc, 0, DirectPlanner(), est, frames())
    reasons = [c.reason for c in ep.calls]
    # the arm turns to the throw at each frame before the estimator answers (at 0.05 s)
    assert reasons[0] == "ball seen" and reasons[reasons.index("first estimate") - 1] == "ball seen"
    assert "target moved" in reasons
    moved = ep.calls[reasons.index("target moved")]
    assert 0.5 <= moved.t <= 0.55
    # the jumped estimate is wrong by 8 cm: the loop follows it (every later goal lies 8 cm above the true
    # line), and the truth judges a miss; a choice that found no point has no goal
    moved_goals = [c.goal for c in ep.calls if c.reason == "target moved" and c.route != NO_CHOICE]
    assert moved_goals and all(abs(g[2] - (goal[2] + 0.08)) < 1e-6 for g in moved_goals)
    v_ = judge(sc, 0, ep.t, ep.q)
    assert not v_.caught and v_.closest > sc.catch_radius
    # without the jump the same ball is caught
    ep2 = run_episode(sc, 0, DirectPlanner(), ScriptedEstimator(p0, v), frames())
    v2 = judge(sc, 0, ep2.t, ep2.q)
    assert v2.success and "target moved" not in [c.reason for c in ep2.calls]
    assert recheck(sc, 0, ep2.t, ep2.q) == (True, "")


def test_the_arm_turns_to_a_throw_at_each_frame_before_the_estimator_answers():
    """At each valid frame before the estimator answers, the arm heads for the point of the catch region
    nearest the ball as seen; with face_throw off it stands still until the estimator answers."""
    from dvi.tracking.camera import Camera
    from dvi.world.workspace import into_reach

    goal = catch_point(Q_GOAL[None])[0]
    v = np.array([-0.4, 0.0, 0.0])
    sc = flying_task(goal - 0.9 * v, v)
    sight = frames()
    ep = run_episode(sc, 0, DirectPlanner(), ScriptedEstimator(goal - 0.9 * v, v, ready_at=0.2), sight)
    seen = [c for c in ep.calls if c.reason == "ball seen"]
    assert ep.calls[0] is seen[0] and seen[0].success
    assert sight[0].t_available - 1e-9 <= seen[0].t and all(c.t < 0.2 + 0.02 for c in seen)
    assert len(seen) >= 3  # a frame every 1/60 s until the estimator answers at 0.2 s
    expected = into_reach(Camera.of(sc).back_project(sight[0].z)[None])[0]  # every frame sees the same
    for c in seen:
        np.testing.assert_allclose(c.goal, expected)
    assert np.abs(ep.q[np.searchsorted(ep.t, 0.19)] - Q_READY).max() > 0.01  # moving before the answer
    off = ControlOptions().with_values({"interception.face_throw": False})
    ep2 = run_episode(sc, 0, DirectPlanner(), ScriptedEstimator(goal - 0.9 * v, v, ready_at=0.2), sight, off)
    assert ep2.calls[0].reason == "first estimate" and ep2.calls[0].t >= 0.2
    assert np.abs(ep2.q[ep2.t < 0.2] - Q_READY).max() < 1e-12


def test_ball_seen_only_after_its_frames_arrive():
    goal = catch_point(Q_GOAL[None])[0]
    v = np.array([-0.4, 0.0, 0.0])
    sc = flying_task(goal - 0.9 * v, v)
    late = [Frame(k / 60, k / 60 + 0.3, 0.0, 0.0, 1.0, True) for k in range(90)]  # 300 ms latency
    ep = run_episode(sc, 0, DirectPlanner(), ScriptedEstimator(goal - 0.9 * v, v, ready_at=0.0), late)
    assert ep.calls[0].t >= 0.3 - 1e-9
    assert np.abs(ep.q[ep.t < 0.3] - Q_READY).max() < 1e-12


def test_closest_approach_is_the_distance_to_the_predicted_path():
    from dvi.control.loop import Controller

    goal = catch_point(Q_GOAL[None])[0]
    v = np.array([-0.4, 0.0, 0.0])
    sc = flying_task(goal - 0.9 * v, v)
    c = Controller(sc, 0, DirectPlanner(), ScriptedEstimator(goal - 0.9 * v, v, ready_at=0.0), frames())
    c.sim.estimator.update(Frame(0.0, 0.02, 0.0, 0.0, 1.0, True))
    gap, when = c.interception.closest_approach(
        goal + np.array([0.0, 0.0, 0.05])
    )  # 5 cm off the line, beside t = 0.9 s
    assert abs(gap - 0.05) < 1e-9 and abs(when - 0.9) < 1e-9
    gap, when = c.interception.closest_approach(goal + np.array([0.0031, 0.0, 0.0]))  # on the line between two samples
    assert gap < 1e-9 and abs(when - (0.9 - 0.0031 / 0.4)) < 1e-9


def test_selection_takes_a_candidate_whose_straight_segment_is_free():
    from dvi.control.loop import Candidate, Controller
    from dvi.world.checker import CollisionChecker
    from dvi.world.obstacles import Obstacles

    goal = catch_point(Q_GOAL[None])[0]
    v = np.array([-0.4, 0.0, 0.0])
    sc = flying_task(goal - 0.9 * v, v)
    c = Controller(sc, 0, DirectPlanner(), ScriptedEstimator(goal - 0.9 * v, v, ready_at=0.0), frames())
    q_free = Q_READY + np.array([-0.4, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    on_line = catch_point((Q_READY + 0.75 * (Q_GOAL - Q_READY))[None])  # on the way to Q_GOAL, clear of Q_READY
    obstacles = Obstacles(on_line, np.array([0.05]), np.zeros((1, 3)))
    check = CollisionChecker(obstacles.centres, obstacles.radii)
    assert not check.segment_free(Q_READY, Q_GOAL) and check.segment_free(Q_READY, q_free)
    blocked = Candidate(1.0, goal, Q_GOAL.copy(), 0.1)  # ranked first: the quickest to reach
    free = Candidate(1.2, catch_point(q_free[None])[0], q_free, 0.5)
    assert _choose(c, [blocked, free], Q_READY, 0.0, Obstacles.none()) is blocked
    assert _choose(c, [blocked, free], Q_READY, 0.0, obstacles) is free
    # with no free line and no plan yet, the best one goes to the planner (the graph) all the same
    c2 = Controller(sc, 0, DirectPlanner(), ScriptedEstimator(goal - 0.9 * v, v, ready_at=0.0), frames())
    assert _choose(c2, [blocked], Q_READY, 0.0, obstacles) is blocked
    c2.plan.have_plan = True  # following a plan: keep it rather than take a detour
    assert _choose(c2, [blocked], Q_READY, 0.0, obstacles) is None


def test_spacetime_screen_takes_a_line_a_moving_obstacle_leaves_and_refuses_one_it_enters():
    from dvi.control.loop import Candidate, Controller
    from dvi.world.obstacles import Obstacles

    goal = catch_point(Q_GOAL[None])[0]
    v = np.array([-0.4, 0.0, 0.0])
    p0 = goal - 0.9 * v
    on_line = catch_point((Q_READY + 0.75 * (Q_GOAL - Q_READY))[None])[0]  # on the way, 26 mm clear of Q_READY
    cand = Candidate(0.9, goal, Q_GOAL.copy(), 0.3)
    away = np.array([1.0, 0.0, 0.0])  # m/s
    # On the line now and leaving at 1 m/s: frozen (as the planner sees it) it blocks the line.
    leaving = flying_task_with([(on_line, away, 0.025)], p0, v)
    c = Controller(leaving, 0, DirectPlanner(), ScriptedEstimator(p0, v, ready_at=0.0), frames())
    frozen = planner_obstacles(c.sim.obstacles_now(0.0), Q_READY, c.sim.world, c.options.planning)
    c.plan.have_plan = True  # else the blocked candidate would go to the planner anyway
    taken = _choose(c, [cand], Q_READY, 0.0, frozen)
    assert taken is not None and taken.time == cand.time and taken.plan is not None and cand.plan is None
    q, t = taken.plan
    assert np.allclose(q[0], Q_READY) and np.allclose(q[-1], Q_GOAL) and t[0] == 0.0
    off = Controller(
        leaving,
        0,
        DirectPlanner(),
        ScriptedEstimator(p0, v, ready_at=0.0),
        frames(),
        ControlOptions().with_values({"interception.spacetime_screen": False}),
    )
    off.plan.have_plan = True
    assert _choose(off, [cand], Q_READY, 0.0, frozen) is None
    # The same obstacle time-reversed: it reaches that point of the line just when the arm does. Refused.
    s_line = np.linalg.norm(q - Q_READY, axis=1) / np.linalg.norm(Q_GOAL - Q_READY)
    t_pass = float(np.interp(0.75, s_line, t))
    entering = flying_task_with([(on_line + t_pass * away, -away, 0.025)], p0, v)
    c2 = Controller(entering, 0, DirectPlanner(), ScriptedEstimator(p0, v, ready_at=0.0), frames())
    c2.plan.have_plan = True
    assert c2.sim.timed_segment(Q_READY, 0.0, Q_GOAL, 0.9) is None
    assert _choose(c2, [cand], Q_READY, 0.0, Obstacles(on_line[None], np.array([0.025]), np.zeros((1, 3)))) is None


class _SlowPlanner:
    """DirectPlanner whose paths run `factor` times slower than the selection assumes (a detour)."""

    name = "slow"
    spacetime = False
    clock = staticmethod(time.perf_counter)

    def __init__(self, factor: float) -> None:
        self.inner, self.factor = DirectPlanner(), factor

    def plan(self, q_start, goal, obstacles):
        res = DirectPlanner.plan(self.inner, q_start, goal, obstacles)
        res.t = res.t * self.factor
        return res


def test_a_late_plan_is_retried_only_when_slower_than_assumed():
    # From rest at the first estimate (the arm does not turn to the throw first), as the selection assumes.
    still = ControlOptions().with_values({"interception.face_throw": False})
    goal = catch_point(Q_GOAL[None])[0]
    v = np.array([-0.4, 0.0, 0.0])
    p0 = goal - 0.9 * v  # at the goal point at t = 0.9 s: in time for the straight move
    sc = flying_task(p0, v)
    ep = run_episode(sc, 0, DirectPlanner(), ScriptedEstimator(p0, v), frames(), still)
    assert judge(sc, 0, ep.t, ep.q).success and "later interception" not in [c.reason for c in ep.calls]
    # The same plans eight times slower than the ruckig time the selection ranked by: try a later point.
    slow = run_episode(sc, 0, _SlowPlanner(8.0), ScriptedEstimator(p0, v), frames(), still)
    reasons = [c.reason for c in slow.calls]
    assert reasons[:2] == ["first estimate", "later interception"]
    # A fast ball: every point is late by the selection's own account, so the first plan is kept, not
    # retried (a plan from the moving arm later may come out slower than assumed, and be retried).
    fast_v = np.array([-4.0, 0.0, 0.0])
    fast = flying_task(goal - 0.2 * fast_v, fast_v)
    clock = FakeClock(0.005)
    ep = run_episode(
        fast, 0, DirectPlanner(clock), ScriptedEstimator(goal - 0.2 * fast_v, fast_v), frames(), still, clock=clock
    )
    reasons = [c.reason for c in ep.calls]
    assert len(reasons) >= 2 and reasons[0] == "first estimate" and reasons[1] != "later interception"
    assert ep.calls[0].arrival > 0.2  # it was late


def test_blend_free_checks_the_blend_against_the_moving_obstacles():
    from dvi.control.loop import Controller

    on_line = catch_point((Q_READY + 0.75 * (Q_GOAL - Q_READY))[None])[0]
    c = Controller(static_task(obstacles=[(on_line, np.zeros(3), 0.025)]), 0, DirectPlanner())
    traj = c.sim.motion.ruckig.to_state(Q_READY, np.zeros(7), np.zeros(7), Q_GOAL, np.zeros(7), None)
    assert not c.sim.blend_free(traj, 0.0)
    gone = Controller(static_task(obstacles=[(on_line, np.array([2.0, 0.0, 0.0]), 0.025)]), 0, DirectPlanner())
    assert gone.sim.blend_free(traj, 0.0)  # it has left by the time the blend gets there


def test_loops_own_checks_refuse_self_collision():
    from dvi.control.loop import Controller

    folded = np.array([0.0, 1.403, 0.0, -2.993, 0.0, 3.569, 0.785])  # within the limits, hand in the forearm
    far = (np.array([2.0, 2.0, 2.0]), np.zeros(3), 0.05)  # an obstacle nowhere near: only the arm itself blocks
    c = Controller(static_task(obstacles=[far]), 0, DirectPlanner())
    assert c.sim.itself.segment_free(Q_READY, Q_GOAL) and not c.sim.itself.config_free(folded)
    assert c.sim.timed_segment(Q_READY, 0.0, Q_GOAL, 0.5) is not None
    assert c.sim.timed_segment(Q_READY, 0.0, folded, 0.5) is None
    to_goal = c.sim.motion.ruckig.to_state(Q_READY, np.zeros(7), np.zeros(7), Q_GOAL, np.zeros(7), None)
    to_folded = c.sim.motion.ruckig.to_state(Q_READY, np.zeros(7), np.zeros(7), folded, np.zeros(7), None)
    assert c.sim.blend_free(to_goal, 0.0) and not c.sim.blend_free(to_folded, 0.0)


def test_graph_planner_gets_past_an_obstacle_crossing_the_straight_path(graph_q):
    from dvi.planners.latent import LatentGraphOptions, LatentGraphPlanner
    from dvi.planners.spacetime import SpaceTimeGraphPlanner
    from tests.planners.test_spacetime import Q_GOAL as Q_FAR
    from tests.planners.test_spacetime import _crossing

    obs = _crossing()
    sc = static_task(
        obstacles=[(obs.centres[0], obs.velocities[0], float(obs.radii[0]))], target=catch_point(Q_FAR[None])[0]
    )
    planner = SpaceTimeGraphPlanner(LatentGraphPlanner(graph_q(), LatentGraphOptions(margin=0.0)))
    # (going straight at once runs into it: tests/planners/test_spacetime.py)
    ep = run_episode(sc, 0, planner)
    v = judge(sc, 0, ep.t, ep.q)
    assert v.success and not v.collided and v.min_clearance > 0.005
    assert {c.route for c in ep.calls if c.success} & {"wait, then straight", "space-time search"}


def test_selection_passes_a_blocked_candidate_by_another_ik_solution(graph_q):
    """A space-time planner's selection: the one candidate's straight segment is blocked by an obstacle that
    stands on the way, and the straight segment to another configuration with the same catch point is taken."""
    from dvi.control.loop import Candidate, Controller
    from dvi.planners.base import Route
    from dvi.planners.latent import LatentGraphOptions, LatentGraphPlanner
    from dvi.planners.spacetime import SpaceTimeGraphPlanner
    from dvi.world.checker import CollisionChecker
    from dvi.world.fast import sphere_world
    from dvi.world.obstacles import Obstacles
    from tests.planners.test_spacetime import Q_GOAL as Q_FAR

    goal = catch_point(Q_FAR[None])[0]
    v = np.array([-0.4, 0.0, 0.0])
    planner = SpaceTimeGraphPlanner(LatentGraphPlanner(graph_q(), LatentGraphOptions(margin=0.0)))
    slow_machine = ControlOptions().with_values(
        {"interception.alternative_budget_s": 10.0}
    )  # the answer, not the wall-clock deadline, is tested
    c = Controller(
        flying_task(goal - 2.0 * v, v, 3.0),
        0,
        planner,
        ScriptedEstimator(goal - 2.0 * v, v, ready_at=0.0),
        frames(),
        slow_machine,
    )
    # On the arm halfway along the straight motion, where neither end configuration comes near it.
    mid = sphere_world((0.5 * (Q_READY + Q_FAR))[None])[0]
    ends = np.vstack([sphere_world(Q_READY[None])[0], sphere_world(Q_FAR[None])[0]])
    far = np.linalg.norm(mid[:, None] - ends[None], axis=2).min(axis=1)
    obstacles = Obstacles(mid[int(np.argmax(far))][None], np.array([0.05]), np.zeros((1, 3)))
    blocked = Candidate(2.0, goal, Q_FAR.copy(), 0.1)
    assert not CollisionChecker(obstacles.centres, obstacles.radii).segment_free(Q_READY, Q_FAR)
    chosen = _choose(c, [blocked], Q_READY, 0.0, obstacles)
    assert chosen is not None and chosen.route == Route.OTHER_IK
    assert np.abs(chosen.q - Q_FAR).max() > 0.05 and np.allclose(chosen.plan[0][-1], chosen.q)
    assert np.linalg.norm(catch_point(chosen.q[None])[0] - goal) <= 0.005
    assert chosen.plan[1][-1] <= 2.0  # in time for the ball
    assert CollisionChecker(obstacles.centres, obstacles.radii).path_free(chosen.plan[0], 0.01)
    # the choice's budget (selection_budget_s) spent: no further stage is begun
    late = _choose(c, [blocked], Q_READY, 0.0, obstacles, deadline=0.0)
    assert late is not None and late.plan is None  # the candidate, to be planned for by the planner's own call


def test_a_timed_path_is_checked_against_the_obstacles_motion_to_any_look_ahead():
    """An obstacle crosses the goal 0.6 s from now and is long gone when a timed path (a 1 s wait, then the
    straight motion) gets there: clear for a timed path, whose planner saw the obstacle's whole motion;
    blocked for an untimed one, where the extrapolation stops at block_horizon_s (the obstacle then stays
    where it was at 0.6 s, on the goal)."""
    from dvi.control.loop import Controller
    from dvi.control.motion import SampledPath
    from dvi.world.timing import time_parameterize

    q, t = time_parameterize(np.vstack([Q_READY, Q_GOAL]))
    q, t = np.vstack([Q_READY, q]), np.concatenate([[0.0], t + 1.0])
    goal = catch_point(Q_GOAL[None])[0]
    v = np.array([0.5, 0.0, 0.0])
    blocked = {}
    for timed in (False, True):
        c = Controller(static_task(obstacles=[(goal - 0.6 * v, v, 0.04)]), 0, DirectPlanner())
        assert c.options.replan.block_horizon_s == 0.6
        c.sim.motion.path, c.sim.motion.blend = SampledPath(q, t, 0.0, timed=timed), None
        blocked[timed] = c.sim.path_blocked()
    assert blocked[True] is None
    assert blocked[False] is not None and blocked[False] > 1.0  # on the motion, after the wait


class _NoPlan:
    """A planner that never finds a plan."""

    name = "no plan"
    spacetime = False
    clock = staticmethod(time.perf_counter)

    def plan(self, q_start, goal, obstacles):
        from dvi.planners.base import PlanResult

        return PlanResult(False, np.zeros((0, 7)), np.zeros(0), 0.0, reason="no path")


def test_a_failed_replan_brakes_off_a_path_about_to_be_blocked_whatever_fired():
    """The arm is on a slow straight path (1.3 s) and an obstacle sits on it. A replan for a reason other
    than the blocked path fails: with the blockage 0.09 s ahead the arm brakes (and holds) instead of
    running on into it; 0.5 s ahead it keeps its motion, and the path-blocked trigger decides later."""
    from dvi.control.loop import Controller
    from dvi.control.motion import SampledPath
    from dvi.control.triggers import Reason
    from dvi.planners.base import Goal
    from dvi.world.timing import time_parameterize

    q, t = time_parameterize(np.vstack([Q_READY, Q_GOAL]))
    for ahead, brakes in ((0.78, True), (1.1, False)):
        path = SampledPath(q, 3 * t, 0.0)
        on_path = catch_point(path.at(ahead)[None])[0]
        c = Controller(
            static_task(obstacles=[(on_path, np.zeros(3), 0.03)]),
            0,
            _NoPlan(),
            options=ControlOptions().with_values({"safety.evasion": False}),
        )
        c.plan.goal = Goal(catch_point(Q_GOAL[None])[0], 0.01)
        c.sim.motion.path, c.sim.motion.blend, c.plan.have_plan = path, None, True
        assert 0.0 < c.sim.path_blocked() < 0.6
        c.replan(Reason.OBSTACLE_NEAR)
        assert c.calls[-1].success is False
        assert (c.sim.motion.path is None) == brakes


def test_the_loops_checks_sample_a_wait_among_moving_obstacles():
    """A timed path waits 1 s at the start (two samples, 0 and 1 s) while an obstacle passes through the
    hand at 0.5 s: the loop's check samples the wait every check_step_s and calls the path blocked there."""
    from dvi.control.loop import Controller
    from dvi.control.motion import SampledPath
    from dvi.world.clearance import first_contact as world_first_contact
    from dvi.world.timing import time_parameterize

    q, t = time_parameterize(np.vstack([Q_READY, Q_GOAL]))
    q, t = np.vstack([Q_READY, q]), np.concatenate([[0.0], t + 1.0])
    hand = catch_point(Q_READY[None])[0]
    v = np.array([0.0, 0.3, 0.0])
    c = Controller(static_task(obstacles=[(hand - 0.5 * v, v, 0.03)]), 0, DirectPlanner())
    c.sim.motion.path, c.sim.motion.blend = SampledPath(q, t, 0.0, timed=True), None
    ends = c.sim.obstacles_now(0.0).centres_at(np.array([0.0, 1.0]))
    assert (
        world_first_contact(q[:2], ends, c.sim.obstacles.radii + c.options.safety.contact_margin) is None
    )  # the samples
    blocked = c.sim.path_blocked()
    assert blocked is not None and 0.1 < blocked < 0.5


def test_candidates_of_a_held_goal_include_its_correction():
    """With a goal held, each point also gets the IK solution seeded from the held goal configuration (the
    correction the way already planned leads to) beside the one seeded from the arm's state."""
    from dvi.control.loop import interception_candidates
    from dvi.world.ik import solve_ik

    goal = catch_point(Q_GOAL[None])[0]
    v = np.array([-0.4, 0.0, 0.0])
    est = ScriptedEstimator(goal - 0.9 * v, v, ready_at=0.0)
    est.update(frames()[0])
    o = ControlOptions().interception
    plain = interception_candidates(est, 0.8, 1.0, Q_READY, o)
    # Another solution of the goal point, on the far side of the elbow: where a held plan would lead.
    seeds = Q_GOAL[None] + np.array([[0.0, 0.0, 1.2, 0.0, -1.2, 0.4, 0.5]])
    q_other, err = solve_ik(seeds, goal[None], iterations=200)
    assert err[0] <= o.ik_tolerance and np.abs(q_other[0] - Q_GOAL).max() > 0.3
    held = interception_candidates(est, 0.8, 1.0, Q_READY, o, q_held=q_other[0])
    assert len(plain) == len({c.time for c in plain}) == len({c.time for c in held})  # one IK solution each
    at = min(held, key=lambda c: abs(c.time - 0.9))
    same = [c for c in held if c.time == at.time]
    assert len(same) == 2  # the correction first, then the one from the arm's state
    assert np.abs(same[0].q - q_other[0]).max() < 0.1
    near_start = next(c for c in plain if c.time == at.time)
    np.testing.assert_allclose(same[1].q, near_start.q)
    for c in same:
        assert np.linalg.norm(catch_point(c.q[None])[0] - c.point) <= o.ik_tolerance
        np.testing.assert_allclose(c.lower_bound, reach_time_bound(Q_READY, c.q[None])[0])


def test_a_flight_predicted_to_miss_the_catch_region_is_met_where_it_passes_nearest():
    """When no predicted point lies in the catch region, the candidates are the predicted points moved into it
    (`into_reach`), those moved at most hedge_m: the arm heads where the ball is likeliest to come within reach."""
    import dataclasses

    from dvi.control.loop import interception_candidates
    from dvi.world.workspace import SHOULDER, in_reach

    # A flight 0.2 m beyond the edge of the region (0.8 m from the shoulder), crossing in front of the arm.
    v = np.array([0.0, 1.0, 0.0])
    est = ScriptedEstimator(SHOULDER + np.array([1.0, -0.5, 0.0]), v, ready_at=0.0)
    est.update(frames()[0])
    o = ControlOptions().interception
    taus = np.arange(0.0, 1.0, o.candidate_step_s)
    assert not in_reach(est.predict(taus)).any()
    assert interception_candidates(est, 0.0, 1.0, Q_READY, dataclasses.replace(o, hedge_m=0.0)) == []
    assert interception_candidates(est, 0.0, 1.0, Q_READY, dataclasses.replace(o, hedge_m=0.15)) == []
    cands = interception_candidates(est, 0.0, 1.0, Q_READY, o)
    assert len(cands) > 10 and any(c.q is not None for c in cands)
    for c in cands:
        predicted = est.predict(np.array([c.time]))[0]
        assert in_reach(c.point) and 0.2 <= np.linalg.norm(c.point - predicted) <= o.hedge_m
        if c.q is not None:
            assert np.linalg.norm(catch_point(c.q[None])[0] - c.point) <= o.ik_tolerance


def test_a_choice_that_finds_nothing_is_a_recorded_call_and_its_failed_plan_is_not_repeated():
    """A space-time planner's choice that finds no plan for any candidate is a planning call of its own (its
    wall time is paid and recorded, with no goal); a candidate whose own plan failed before the choice's
    deadline is not planned for again (the same search, given more time, finds nothing more)."""
    from dvi.control.loop import Candidate, Controller
    from dvi.planners.base import PlanResult
    from dvi.world.obstacles import Obstacles

    class Refuses:
        name = "refuses"
        spacetime = True

        def __init__(self, clock=time.perf_counter):
            self.plans, self.clock = 0, clock

        def straight(self, *a, **k):
            return None

        def time_ahead(self, *a, **k):
            return None

        def alternatives(self, q_start, points):
            return [np.zeros((0, 7)) for _ in points]

        def soonest_straight(self, *a, **k):
            return None

        def plan(self, q_start, goal, obstacles, deadline=np.inf):
            self.plans += 1
            return PlanResult(False, np.zeros((0, 7)), np.zeros(0), 0.1, 0, "blocked")

    goal = catch_point(Q_GOAL[None])[0]
    v = np.array([-0.4, 0.0, 0.0])
    planner = Refuses()
    c = Controller(
        flying_task(goal - 0.9 * v, v), 0, planner, ScriptedEstimator(goal - 0.9 * v, v, ready_at=0.0), frames()
    )
    only = Candidate(1.0, goal, Q_GOAL.copy(), 0.1)
    obstacles = Obstacles(goal[None] + 0.3, np.array([0.05]), np.zeros((1, 3)))
    assert _choose(c, [only], Q_READY, 0.0, obstacles) is None and planner.plans == 1
    # In the loop: every choice is a call, the failed ones with their time and no goal.
    clock = FakeClock(0.004)
    ep = Controller(
        flying_task(goal - 0.9 * v, v),
        0,
        Refuses(clock),
        ScriptedEstimator(goal - 0.9 * v, v, ready_at=0.0),
        frames(),
        clock=clock,
    ).run()
    assert ep.calls and all(x.route in (NO_CHOICE, "blocked") for x in ep.calls)
    choices = [x for x in ep.calls if x.route == NO_CHOICE]
    assert choices and all(not x.success and np.isnan(x.goal).all() for x in choices)
    # each read of the clock is 4 ms later: a call's time is a whole number of reads, and it is paid (the next
    # call comes no sooner than that time after it)
    assert all(x.wall_ms >= 4.0 - 1e-9 and abs(x.wall_ms / 4.0 - round(x.wall_ms / 4.0)) < 1e-6 for x in choices)
    assert all(b.t >= a.t + a.wall_ms / 1e3 - 1e-9 for a, b in zip(ep.calls, ep.calls[1:]))

    # A choice that plans for nothing itself leaves its best candidate to the planner, within the choice's
    # budget: the whole call has one.
    class Records(Refuses):
        def plan(self, q_start, goal, obstacles, deadline=np.inf):
            self.deadlines.append(deadline - time.perf_counter())
            return super().plan(q_start, goal, obstacles, deadline)

    planner = Records()
    planner.deadlines = []
    ep = Controller(
        flying_task(goal - 0.9 * v, v),
        0,
        planner,
        ScriptedEstimator(goal - 0.9 * v, v, ready_at=0.0),
        frames(),
        ControlOptions().with_values({"interception.graph_candidates": 0}),
    ).run()
    assert planner.deadlines and all(
        0 < left <= ControlOptions().interception.selection_budget_s for left in planner.deadlines
    )
