"""The control loop's thresholds and rates (one frozen dataclass, recorded on every evaluation)."""

from __future__ import annotations

from dataclasses import dataclass

from dvi.control.motion import DT


@dataclass(frozen=True)
class ControlOptions:
    """Thresholds and rates of the control loop (units: m, s, rad).

    lambda_obs: GJK distance below which the loop replans. lambda_obj: move of the estimated
    interception point that triggers a replan, raised to lambda_obj_rate x (time to the
    interception) while the ball is far off: an early estimate jumps by centimetres every frame
    and chasing each jump only makes the arm restart its path; the arm needs the precision at the end. obstacle_cooldown_s: least time between two
    replans triggered by lambda_obs (a new plan near an obstacle is still near it). block_check_every:
    steps between checks of the rest of the path; block_resolution: joint step (rad) of that
    check; block_horizon_s: how far ahead obstacles are extrapolated at their velocity;
    brake_horizon_s: a blockage closer than latency + this makes the arm brake first.
    candidate_step_s: grid of interception times; arrival_margin_s: the arm must be there this
    long before the ball; preferred_slack_s: the earliest candidate with this much spare time is
    preferred (room for the corrections to come), else the earliest in time at all; lower_bound_factor: slack on the straight-line time screen.
    goal_tolerance: Goal.tolerance given to the planner; ik_tolerance: IK error (m) a candidate
    may have. plan_margin: added to every obstacle radius the planner sees; sweep_s: each
    obstacle's motion over the next sweep_s s is added as extra spheres every sweep_step m.
    latency_init_s / latency_max_s: first and largest expected planning latency. attempts:
    plan calls per interception decision: a later point is tried only when a plan arrives late AND
    more than retry_slower_s after the time the selection assumed (a detour through the graph); a plan
    that is late as the selection knew is kept, because every other point ranked below it (retrying
    then only made the arm switch between points 10 cm apart, each switch costing time: dev throws,
    86.0% -> 96.5% caught). retry_s: wait before trying again after a failure.
    direct_screen: take the best candidate whose straight segment from the plan's start is free
    (checked on the planner's obstacles), at most screen_max checked per decision.
    graph_fallback: when no screened candidate is free, plan the best one through the graph even
    if the arm already follows a plan (False: keep the current motion and decide again at the next
    trigger; the graph is still asked while there is no plan at all). spatial_goal: "target moved"
    is the distance from the goal point to the predicted path sampled every path_step_s (and
    replans prefer candidates near the held goal); False: the prediction at the fixed goal time.
    correction_slack_s: slack wanted while correcting a held goal (preferred_slack_s for a first
    choice); 0.08 s, not 0.2: a late correction then stays near the held goal instead of jumping
    to a far point of the path that leaves 0.2 s (which the arm then reaches late; dev throws).
    spacetime_screen: when every straight segment is blocked by the planner's (frozen, swept) obstacles,
    check each timed segment against where the obstacles will be and follow one that passes as the loop's
    own plan (`timed_segment`; dev throws 96.5% -> 98.0%). ruckig_reach: candidates' time to reach =
    contact_margin: clearance (m) the rest of the path and every blend onto a new one must keep (so no
    success rests on a millimetre of model error). threat_margin / threat_horizon_s: an obstacle predicted
    within this of the arm's reference over the horizon is a threat (plan again, else evade).
    graph_candidates: candidates a space-time planner is asked to plan for when no straight one is in time.
    ruckig time from the reference state at
    the plan's start (what `Motion.follow` achieves on a one-segment plan); False: the
    rest-to-rest line time x lower_bound_factor.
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
    check_blends: bool = True
    retry_s: float = 0.1
    direct_screen: bool = True
    screen_max: int = 16
    spatial_goal: bool = True
    correction_slack_s: float = 0.08
    ruckig_reach: bool = True
    graph_fallback: bool = False
    path_step_s: float = 0.005
    graph_candidates: int = 1
    evasion: bool = True
    threat_horizon_s: float = 0.5
    threat_margin: float = 0.01
    contact_margin: float = 0.005
