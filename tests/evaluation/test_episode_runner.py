"""The one episode runner: planners cached per distinct build (never patched), overrides refused by name,
and the record of an episode exactly as `evaluate` stores it."""

from __future__ import annotations

import pytest

from dvi.errors import InputError
from dvi.evaluation import run_task
from dvi.evaluation.episode_runner import clear_caches, frozen_clock, planner_for
from dvi.evaluation.methods import PlannerSettings, parse_method


def test_planners_are_cached_per_build_and_overrides_get_their_own():
    clear_caches()
    spec = parse_method("direct")
    first = planner_for(spec, {})
    assert planner_for(spec, {}) is first and planner_for(spec, {}, PlannerSettings()) is first
    assert planner_for(spec, {}, PlannerSettings(seed=1)) is not first
    assert planner_for(spec, {}, clock=frozen_clock) is not first
    with pytest.raises(InputError, match=r"^planner 'direct' has no option 'goal_alternatives'$"):
        planner_for(spec, {}, overrides={"goal_alternatives": 4})
    assert planner_for(spec, {}) is first  # a refused override leaves the cached planner alone


def test_a_task_is_run_judged_and_collected_as_evaluate_stores_it(tmp_path):
    from dvi.data.schema import write_scenarios
    from dvi.evaluation.run import collect_result
    from tests.evaluation.helpers import tiny_scenarios

    path = tmp_path / "sc.h5"
    write_scenarios(path, tiny_scenarios())
    clear_caches()
    spec = parse_method("direct")
    # With the frozen clock planning takes no simulated time: the same episode twice, to the bit.
    record = run_task(str(path), 0, spec, {}, clock=frozen_clock)
    again = run_task(str(path), 0, spec, {}, clock=frozen_clock, recheck=False)
    assert not record.crashed and record.task == 0 and record.success == record.judge_success
    assert record.t.tobytes() == again.t.tobytes() and record.q.tobytes() == again.q.tobytes()
    assert len(record.calls) >= 1 and record.calls.goal.shape == (len(record.calls), 3)
    stored = collect_result([record], 2, {"planner": "direct"})
    assert stored.ran.tolist() == [True, False] and stored.failure_reason[1] == "not run"
    assert bool(stored.success[0]) == record.success and stored.replans.tolist() == [len(record.calls), 0]
    assert stored.plan_route.tolist() == list(record.calls.route) and stored.plan_episode.tolist() == [0] * len(
        record.calls
    )
    t, q = stored.episodes[0]
    assert t is record.t and q is record.q and stored.episode_sim_s[0] == record.t[-1]


def test_a_crash_is_a_failure_with_its_reason(tmp_path):
    from dvi.data.schema import write_scenarios
    from tests.evaluation.helpers import tiny_scenarios

    path = tmp_path / "sc.h5"
    write_scenarios(path, tiny_scenarios())

    from dvi.planners.direct import DirectPlanner

    class Broken(DirectPlanner):
        def plan(self, *a, **k):
            raise RuntimeError("no plan today")

    record = run_task(str(path), 0, parse_method("direct"), {}, planner=Broken())
    assert record.crashed and record.failure_class == "crashed" and not record.success
    assert record.failure_reason == "crashed: RuntimeError: no plan today"
    assert len(record.calls) == 0 and record.q.shape == (1, 7)
