"""The unified control loop (the paper's Algorithm 1) in closed-loop kinematic simulation.

One episode = one task of a scenarios file, simulated at a fixed step `dt` (1/240 s):

- **Sensing.** Camera frames reach the estimator only once `t >= frame.t_available`; the
  controller never sees the true ball. Obstacles are seen as they are now, with their velocity.
- **Goal.** Static task: the target. Flying task: at each valid frame before the estimator
  answers, the arm heads for the point of the catch region nearest the ball as seen
  (`face_throw`); then an interception point on the predicted
  flight, on a 20 ms grid inside the catch region with an IK solution (`Interception.choose`; a
  predicted flight that misses the region is met where it passes nearest, `hedge_m`, and a throw
  without a goal yet chooses again at every new frame):
  ranked by the slack left after the arm's jerk-limited time from its moving state (ruckig),
  then by the distance to the goal already held (a correction, not a new choice) or, for a
  first choice, by the time to get there; the first of them whose straight joint-space segment
  is free of the obstacles is taken, because a detour through the graph takes seconds and is
  useless for an interception (the graph is asked only while the arm has no plan yet). When every
  straight segment is blocked by the obstacles frozen at the plan's start, each timed segment is checked
  against where the moving obstacles will be (`Simulation.timed_segment`) and one that passes is followed. The
  selection runs inside the timed planning call: its wall time is paid like the planner's.
- **Target moved.** The arm waits on the ball's path, so the trigger is the distance from
  the goal point to the whole predicted path (`closest_approach`), whose nearest time becomes
  the interception time; not where the ball is at one fixed time.
- **Replanning** (Algorithm 1's UPDATE branch) when
  the GJK robot-obstacle distance (python-fcl) falls below `lambda_obs`, when the ball's
  predicted position at the chosen interception time moves more than `lambda_obj`, when the
  rest of the current path is blocked by the obstacles extrapolated to the time the arm gets
  there, when the interception time passes without a catch, or when the current plan is late.
  Otherwise the arm follows its path (EXECUTE).
- **Real planning time.** Every `plan()` call is timed with `time.perf_counter`. The arm
  keeps moving on the OLD motion while a plan is computed: the new plan starts from the state
  the old reference reaches after the expected latency L (a running estimate, 1.3 x the worst
  of the last five calls), and the simulation advances max(L, wall time) on the old motion
  before it switches; the arm then blends onto the new path (`Motion.follow`). A path found
  blocked close ahead is not followed into the obstacle: the arm brakes and plans from its
  stopping point instead.
- **Limits.** The arm (`dvi.control.motion.Arm`) never exceeds the datasheet position, speed
  or acceleration limits, whatever it is told.

The episode ends at the catch (judged on the truth, as the simulator sees it) or at the task's
time limit. `dvi.control.truth.judge` then applies the success rule to the recorded (t, q).

Where each part lives: `options` (ControlOptions, in groups), `state` (the controller's PlanState and
ReplanBook), `simulation` (arm, truth, frames, latency, and the foresight checks), `record` (the episode
record), `triggers` (one object per replan reason; `decide` changes nothing), `interception` (candidates,
their ranking and the choice), `evasion` (threats and escapes), `controller` (Algorithm 1: owns the state,
composes the parts), `motion` (the limited arm, paths and blends). This module is the entry point:
`run_episode`.
"""

from __future__ import annotations

from dvi.control.controller import Controller, run_episode
from dvi.control.interception import Candidate, interception_candidates
from dvi.control.options import ControlOptions
from dvi.control.record import Episode, PlanCall
from dvi.control.simulation import world_tools

__all__ = [
    "Candidate",
    "ControlOptions",
    "Controller",
    "Episode",
    "PlanCall",
    "interception_candidates",
    "run_episode",
    "world_tools",
]
