"""Where episodes ran: per-task host arrays, and the report's lines (machines, CPUs, episodes each)."""

from __future__ import annotations

import numpy as np

from dvi.data.schema import MethodResult
from dvi.evaluation.machines import episode_hosts, machines_lines
from tests.evaluation.helpers import episode_record


def _result(hosts, cpus, ran) -> MethodResult:
    s = len(hosts)
    z = np.zeros(s)
    return MethodResult(
        success=np.zeros(s, bool),
        collided=np.zeros(s, bool),
        catch_time=z,
        min_clearance=z,
        replans=np.zeros(s, int),
        plan_ms=np.zeros(0),
        plan_episode=np.zeros(0, int),
        episodes={},
        ran=np.array(ran, bool),
        episode_host=np.array(hosts),
        episode_cpu=np.array(cpus),
        episode_cpus=np.array([4 if h else 0 for h in hosts]),
    )


def test_episode_hosts_fill_the_tasks_that_ran():
    rec = episode_record(1, host="n1", cpu="Xeon", cpus=2)
    got = episode_hosts([rec], 3)
    assert got["episode_host"].tolist() == ["", "n1", ""] and got["episode_cpus"].tolist() == [0, 2, 0]
    assert got["episode_cpu"].dtype.kind == "U"


def test_one_machine_and_several():
    one = machines_lines({"a": _result(["n1", "n1", ""], ["Xeon", "Xeon", ""], [True, True, False])})
    assert one[0] == "The 2 episodes ran on 1 machine (`Xeon`); planning times are wall times on these CPUs."
    assert one[-1] == "| n1 | Xeon | 4 | 2 |"
    many = machines_lines(
        {
            "a": _result(["n1", "n2"], ["Xeon", "EPYC"], [True, True]),
            "b": _result(["n2", "n2"], ["EPYC", "EPYC"], [True, True]),
        }
    )
    assert many[0].startswith("The 4 episodes ran on 2 machines (`EPYC`, `Xeon`)")
    assert many[-2:] == ["| n1 | Xeon | 4 | 1 |", "| n2 | EPYC | 4 | 3 |"]


def test_files_made_before_hosts_were_recorded():
    r = _result(["n1"], ["Xeon"], [True])
    r.episode_host = r.episode_cpu = r.episode_cpus = None
    assert machines_lines({"a": r}) == ["Where the episodes ran was not recorded in this evaluation."]
