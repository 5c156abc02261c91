"""The control loop's thresholds and rates, in groups by concern (frozen; recorded on every evaluation).

Every option is addressed as `group.name` (`dt` alone), e.g. `replan.lambda_obs` or
`interception.selection_budget_s`: `ControlOptions.with_values` sets them from such keys (what
`dvi evaluate --set group.name=value` calls) and `ControlOptions.flat` lists them by leaf name, which the
evaluation file records as `control_<name>` attributes. Leaf names are unique across groups.

The margins, from the outermost in (m): `replan.lambda_obs` (GJK distance that triggers a replan) >
`planning.plan_margin` (what the planner and the loop's own timed checks keep) > `safety.threat_margin`
(what an obstacle must come within to be a threat; an escape keeps the same) > `safety.contact_margin`
(what the rest of a path and every blend must keep). An escape looks `safety.threat_horizon_s` ahead, the
horizon over which threats are judged.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import get_type_hints

from dvi.control.motion import DT
from dvi.errors import InputError


@dataclass(frozen=True)
class ReplanOptions:
    """When the loop plans again (the triggers, `dvi.control.triggers`); m, s.

    lambda_obs: GJK robot-obstacle distance below which the loop replans (the paper's lambda_obs), at most
    every obstacle_cooldown_s. lambda_obj: move of the interception point (its distance to the predicted
    path) that triggers a replan, raised to lambda_obj_rate x (time to the interception) while the ball is
    far off; path_step_s: sampling of that path. block_check_every / block_resolution (rad) /
    block_horizon_s: the rest of the path is checked every that many steps, at that joint step, against the
    obstacles extrapolated at most that far ahead (a space-time planner's timed path: to any look-ahead, as
    it was planned); brake_horizon_s: a blockage closer than latency + this makes the arm brake first.
    retry_s: wait before trying again after a failure.
    """

    lambda_obs: float = 0.05
    obstacle_cooldown_s: float = 0.15
    lambda_obj: float = 0.03
    lambda_obj_rate: float = 0.15
    path_step_s: float = 0.005
    block_check_every: int = 4
    block_resolution: float = 0.05
    block_horizon_s: float = 0.6
    brake_horizon_s: float = 0.15
    retry_s: float = 0.1


@dataclass(frozen=True)
class InterceptionOptions:
    """How a throw's interception point is chosen (`dvi.control.interception`); m, s.

    candidate_step_s: grid of interception times; arrival_margin_s: the arm must be there this long before
    the ball; preferred_slack_s / correction_slack_s: spare time wanted of a first choice / of a correction
    of a held goal; lower_bound_factor: slack on the straight-line time where ruckig refuses. hedge_m: when
    no predicted point lies in the catch region, the predicted points moved into it by at most this much
    are the candidates (a young estimate's flight may miss the region that the ball enters). face_throw: at
    each valid frame of a throw before the estimator answers, the arm heads for the point of the catch
    region nearest the ball as seen. ik_tolerance: IK error a candidate may have. attempts: plan calls per
    interception decision (a later point only when a plan came out more than retry_slower_s slower than
    the selection assumed). screen_max: candidates screened per decision; spacetime_screen: check a
    segment the frozen obstacles block in time (for planners that do not plan in space-time).
    graph_candidates: candidates a space-time planner plans for when no straight one is in time;
    alternative_candidates: the best candidates whose other IK solutions it times straight before that,
    for at most alternative_budget_s of the loop's clock; selection_budget_s: the loop's clock time of a
    space-time planner's whole call for a throw: the choice (no stage of it is begun later, and its planner
    calls end then) and the plan for the point it chose when it found none in time.
    """

    candidate_step_s: float = 0.02
    arrival_margin_s: float = 0.04
    preferred_slack_s: float = 0.2
    correction_slack_s: float = 0.08
    lower_bound_factor: float = 1.1
    hedge_m: float = 0.6
    face_throw: bool = True
    ik_tolerance: float = 0.005
    attempts: int = 3
    retry_slower_s: float = 0.05
    screen_max: int = 16
    spacetime_screen: bool = True
    graph_candidates: int = 1
    alternative_candidates: int = 8
    alternative_budget_s: float = 0.01
    selection_budget_s: float = 0.015


@dataclass(frozen=True)
class PlanningOptions:
    """What a planning call is given and how long the loop expects it to take; m, s.

    goal_tolerance: Goal.tolerance given to the planner. plan_margin / sweep_s / sweep_step: the planner
    sees every obstacle inflated by plan_margin and (unless it plans in space-time) its motion over sweep_s
    as extra spheres every sweep_step m; plan_margin is also the clearance of the loop's own timed checks.
    latency_init_s / latency_max_s: first and largest expected planning latency.
    """

    goal_tolerance: float = 0.01
    plan_margin: float = 0.02
    sweep_s: float = 0.25
    sweep_step: float = 0.04
    latency_init_s: float = 0.02
    latency_max_s: float = 1.0


@dataclass(frozen=True)
class SafetyOptions:
    """Threats and escapes (`dvi.control.evasion`) and the clearance every motion keeps; m, s, rad.

    evasion / threat_horizon_s / threat_margin: an obstacle predicted within threat_margin of the arm's
    reference over the horizon is a threat: plan again, else escape; an escape keeps threat_margin
    (sphere model) over the same horizon after it ends. escape_candidates: escape targets tried;
    escape_step_min / escape_step_max: range of their random joint steps (joint-space norm, rad);
    escape_sample_s: time step at which an escape is checked. contact_margin: clearance the rest of the
    path and every blend must keep. check_step_s: the loop's checks against moving obstacles sample a
    motion (its waits too) at least this often.
    """

    evasion: bool = True
    threat_horizon_s: float = 0.5
    threat_margin: float = 0.01
    escape_candidates: int = 48
    escape_step_min: float = 0.15
    escape_step_max: float = 0.7
    escape_sample_s: float = 0.01
    contact_margin: float = 0.005
    check_step_s: float = 0.02


@dataclass(frozen=True)
class ControlOptions:
    """Every option of the control loop: the simulation step `dt` (s) and four groups (see the module
    docstring for the addressing and how the margins relate)."""

    dt: float = DT
    replan: ReplanOptions = field(default_factory=ReplanOptions)
    interception: InterceptionOptions = field(default_factory=InterceptionOptions)
    planning: PlanningOptions = field(default_factory=PlanningOptions)
    safety: SafetyOptions = field(default_factory=SafetyOptions)

    def __post_init__(self) -> None:
        for key, value in self.flat().items():
            if isinstance(value, bool):
                continue
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"control option {_key_of(key)} must be finite and >= 0, got {value}")
        if not self.dt > 0:
            raise InputError(f"control option dt must be > 0 s, got {self.dt}")

    def flat(self) -> dict[str, float | int | bool]:
        """{leaf name: value} of every option (leaf names are unique across groups)."""
        out: dict[str, float | int | bool] = {"dt": self.dt}
        for group in GROUPS:
            out.update(dataclasses.asdict(getattr(self, group)))
        return out

    def with_values(self, values: Mapping[str, object]) -> ControlOptions:
        """A copy with `values` set: keys `group.name` (or `dt`), values of the option's type or text (as
        given on the command line: `0.02`, `8`, `true`). Raises InputError naming the valid keys."""
        top: dict[str, object] = {}
        groups: dict[str, dict[str, object]] = {}
        for key, raw in values.items():
            group, name, kind = _resolve(key)
            value = _coerce(key, raw, kind)
            if group is None:
                top[name] = value
            else:
                groups.setdefault(group, {})[name] = value
        for group, changes in groups.items():
            top[group] = dataclasses.replace(getattr(self, group), **changes)
        return dataclasses.replace(self, **top)


#: The option groups of `ControlOptions`, in order.
GROUPS = ("replan", "interception", "planning", "safety")


def option_keys() -> list[str]:
    """Every `group.name` key (and `dt`) that `ControlOptions.with_values` takes."""
    keys = ["dt"]
    for group in GROUPS:
        keys.extend(f"{group}.{f.name}" for f in dataclasses.fields(_GROUP_TYPES[group]))
    return keys


def leaf_keys() -> dict[str, str]:
    """{leaf name: `group.name` key} of every option (`ControlOptions.flat`'s names to `with_values`' keys)."""
    return {key.rsplit(".", 1)[-1]: key for key in option_keys()}


def options_help() -> str:
    """Every option key with its default, for help texts: `dt (0.00417), replan.lambda_obs (0.05), ...`."""
    flat = ControlOptions().flat()

    def text(value) -> str:
        return str(value).lower() if isinstance(value, bool) else f"{value:g}"

    return ", ".join(f"{key} ({text(flat[key.rsplit('.', 1)[-1]])})" for key in option_keys())


def parse_settings(items: Iterable[str]) -> dict[str, str]:
    """`group.name=value` texts (`dvi evaluate --set`) as {key: value text}; InputError when malformed."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise InputError(f"--set takes group.name=value, got {item!r}")
        _resolve(key.strip())
        out[key.strip()] = value.strip()
    return out


_GROUP_TYPES = {name: get_type_hints(ControlOptions)[name] for name in GROUPS}


def _key_of(leaf: str) -> str:
    for key in option_keys():
        if key.rsplit(".", 1)[-1] == leaf:
            return key
    return leaf


def _resolve(key: str) -> tuple[str | None, str, type]:
    """(group or None, name, type) of an option key; InputError naming the valid keys when unknown."""
    if key == "dt":
        return None, "dt", float
    group, _, name = key.partition(".")
    cls = _GROUP_TYPES.get(group)
    hints = get_type_hints(cls) if cls is not None else {}
    if name not in hints:
        raise InputError(f"unknown control option {key!r}; valid: {', '.join(option_keys())}")
    return group, name, hints[name]


def _coerce(key: str, raw: object, kind: type) -> float | int | bool:
    if kind is bool:
        if isinstance(raw, bool):
            return raw
        text = str(raw).strip().lower()
        if text in ("true", "1", "yes", "on"):
            return True
        if text in ("false", "0", "no", "off"):
            return False
        raise InputError(f"control option {key} takes true or false, got {raw!r}")
    try:
        if kind is int:
            if isinstance(raw, float) and not raw.is_integer():
                raise ValueError
            return int(str(raw)) if not isinstance(raw, int | float) else int(raw)
        return float(raw)
    except (TypeError, ValueError):
        raise InputError(
            f"control option {key} takes a{'n integer' if kind is int else ' number'}, got {raw!r}"
        ) from None
