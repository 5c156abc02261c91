"""The control loop's thresholds and rates (one frozen dataclass, recorded on every evaluation)."""

from __future__ import annotations

from dataclasses import dataclass

from dvi.control.motion import DT


@dataclass(frozen=True)
class ControlOptions:
    """Thresholds and rates of the control loop (units: m, s, rad). How they were chosen: docs/evaluation.md.

    lambda_obs: GJK robot-obstacle distance below which the loop replans (the paper's lambda_obs), at most
    every obstacle_cooldown_s. lambda_obj: move of the interception point (its distance to the predicted
    path) that triggers a replan, raised to lambda_obj_rate x (time to the interception) while the ball is
    far off; path_step_s: sampling of that path. block_check_every / block_resolution / block_horizon_s:
    the rest of the path is checked every that many steps, at that joint step, against the obstacles
    extrapolated at most that far ahead (a space-time planner's timed path: to any look-ahead, as it was
    planned); brake_horizon_s: a blockage closer than latency + this makes the arm brake first.
    contact_margin: clearance the rest of the path and every blend must keep. check_step_s: the loop's checks
    against moving obstacles sample a motion (its waits too) at least this often.
    candidate_step_s: grid of interception times; arrival_margin_s: the arm must be there this long before
    the ball; preferred_slack_s / correction_slack_s: spare time wanted of a first choice / of a correction
    of a held goal; lower_bound_factor: slack on the straight-line time where ruckig refuses.
    hedge_m: when no predicted point lies in the catch region, the predicted points moved into it by at
    most this much are the candidates (a young estimate's flight may miss the region that the ball enters).
    face_throw: at each valid frame of a throw before the estimator answers, the arm heads for the point of
    the catch region nearest the ball as seen (`Controller.face_throw`).
    goal_tolerance: Goal.tolerance given to the planner; ik_tolerance: IK error a candidate may have.
    plan_margin / sweep_s / sweep_step: the planner sees every obstacle inflated by plan_margin and (unless
    it plans in space-time) its motion over sweep_s as extra spheres every sweep_step m; plan_margin is also
    the clearance of the loop's own timed checks. latency_init_s / latency_max_s: first and largest expected
    planning latency. attempts: plan calls per interception decision (a later point only when a plan came
    out more than retry_slower_s slower than the selection assumed); retry_s: wait before trying again
    after a failure. screen_max: candidates screened per decision; spacetime_screen: check a segment the
    frozen obstacles block in time (for planners that do not plan in space-time). graph_candidates:
    candidates a space-time planner plans for when no straight one is in time; alternative_candidates: the
    best candidates whose other IK solutions it times straight before that, for at most
    alternative_budget_s of wall time; selection_budget_s: wall time of a space-time planner's whole call for a
    throw: the choice (no stage of it is begun later, and its planner calls end then) and the plan for the
    point it chose when it found none in time.
    evasion / threat_horizon_s / threat_margin: an obstacle predicted within threat_margin of the arm's
    reference over the horizon is a threat: plan again, else escape (`dvi.control.evasion`).
    """

    dt: float = DT
    lambda_obs: float = 0.05
    lambda_obj: float = 0.03
    lambda_obj_rate: float = 0.15
    preferred_slack_s: float = 0.2
    obstacle_cooldown_s: float = 0.15
    block_check_every: int = 4
    block_resolution: float = 0.05
    block_horizon_s: float = 0.6
    brake_horizon_s: float = 0.15
    candidate_step_s: float = 0.02
    arrival_margin_s: float = 0.04
    lower_bound_factor: float = 1.1
    goal_tolerance: float = 0.01
    ik_tolerance: float = 0.005
    plan_margin: float = 0.02
    sweep_s: float = 0.25
    sweep_step: float = 0.04
    latency_init_s: float = 0.02
    latency_max_s: float = 1.0
    attempts: int = 3
    retry_slower_s: float = 0.05
    spacetime_screen: bool = True
    retry_s: float = 0.1
    screen_max: int = 16
    correction_slack_s: float = 0.08
    path_step_s: float = 0.005
    graph_candidates: int = 1
    alternative_candidates: int = 8
    alternative_budget_s: float = 0.01
    selection_budget_s: float = 0.015
    hedge_m: float = 0.6
    face_throw: bool = True
    evasion: bool = True
    threat_horizon_s: float = 0.5
    threat_margin: float = 0.01
    contact_margin: float = 0.005
    check_step_s: float = 0.02
