"""`dvi evaluate --resume`: finished episodes survive Ctrl-C and SIGKILL (also on Ray), a leftover run is refused
without --resume, and the resumed run runs only the missing episodes and writes a complete file."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
from typer.testing import CliRunner

from dvi.cli import app
from dvi.data.schema import read_evaluation, write_scenarios
from tests.commands.processes import alive, all_gone, descendants

runner = CliRunner(env={"DVI_NO_PROGRESS": "1"})  # these tests compare the whole output: never a progress bar
TASKS = 16


@pytest.fixture
def counted(monkeypatch):
    """Count the episodes run in this process."""
    import dvi.evaluation.run as run

    calls = []
    real = run.run_task

    def run_task(scenarios, task, *args, **kw):
        calls.append(task)
        return real(scenarios, task, *args, **kw)

    monkeypatch.setattr(run, "run_task", run_task)
    return calls


def _records(folder) -> dict:
    from dvi.evaluation.resume import read_record

    return {int(p.stem): read_record(p) for p in folder.glob("[0-9]*.h5")}


def _check_complete(out, kept: dict, n: int) -> None:
    _, res = read_evaluation(out)
    r = res["direct"]
    assert sorted(r.episodes) == list(range(n)) and r.success.all()  # every task once
    assert sorted(set(r.plan_episode.tolist())) == list(range(n))
    assert r.ran.all() and (r.failure_reason != "not run").all()
    for i, rec in kept.items():  # the kept episodes are in the output as they were recorded
        t, q = r.episodes[i]
        assert t.tobytes() == rec.t.tobytes() and q.tobytes() == rec.q.tobytes()
        assert r.replans[i] == len(rec.calls) and r.catch_time[i] == rec.catch_time
        assert r.episode_wall_s[i] == rec.wall_s and r.episode_host[i] == rec.host


def test_ctrl_c_keeps_finished_episodes_and_resume_runs_only_the_rest(tmp_path, monkeypatch, counted, few_static_tasks):
    import dvi.evaluation.run as run

    write_scenarios(tmp_path / "sc.h5", few_static_tasks(6))
    monkeypatch.chdir(tmp_path)
    args = ["evaluate", "--scenarios", "sc.h5", "--methods", "direct", "--out", "out/e.h5"]
    real = run.run_task  # the counting one

    def interrupted(scenarios, task, *a, **kw):
        if task == 3:
            raise KeyboardInterrupt
        return real(scenarios, task, *a, **kw)

    monkeypatch.setattr(run, "run_task", interrupted)
    r = runner.invoke(app, args)
    assert r.exit_code == 130
    assert r.output.strip() == (
        "interrupted: nothing was written; 3 finished episodes kept in out/e.h5.partial; "
        "the same command with --resume runs the rest"
    )
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["e.h5.partial"]
    kept = _records(tmp_path / "out" / "e.h5.partial" / "direct")
    assert sorted(kept) == [0, 1, 2]

    monkeypatch.setattr(run, "run_task", real)
    r = runner.invoke(app, [*args, "--force"])  # --force replaces outputs, never silently a partial run
    assert r.exit_code == 2 and r.output.strip() == (
        "error: out/e.h5.partial holds 3 finished episodes of an interrupted run; pass --resume to run only the "
        "rest, or remove the folder to start over"
    )
    r = runner.invoke(app, [*args, "--resume", "--ompl-budget", "0.7"])
    assert r.exit_code == 2 and "was made by another run (config.ompl_budget_s: None then, 0.7 now)" in r.output

    del counted[:]
    r = runner.invoke(app, [*args, "--resume", "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert sorted(counted) == [3, 4, 5]  # only the missing episodes ran
    _check_complete(tmp_path / "out" / "e.h5", kept, 6)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["e.h5"]  # the kept episodes are gone


def test_resume_with_nothing_to_resume_runs_everything(tmp_path, counted, few_static_tasks):
    write_scenarios(tmp_path / "sc.h5", few_static_tasks(2))
    r = runner.invoke(
        app,
        [
            "evaluate",
            "--scenarios",
            str(tmp_path / "sc.h5"),
            "--methods",
            "direct",
            "--out",
            str(tmp_path / "e.h5"),
            "--resume",
        ],
    )
    assert r.exit_code == 0, r.output
    assert sorted(counted) == [0, 1] and sorted(p.name for p in tmp_path.iterdir()) == ["e.h5", "sc.h5"]


def test_sigkill_on_ray_then_resume_gives_every_task_once(tmp_path, monkeypatch, counted, few_static_tasks):
    """SIGKILL of `dvi evaluate --executor ray` part-way: no Ray process survives it, the finished episodes
    are kept, and --resume (here on the local executor) runs only the rest into a complete file."""
    pytest.importorskip("ray")
    write_scenarios(tmp_path / "sc.h5", few_static_tasks(TASKS))
    args = ["evaluate", "--scenarios", "sc.h5", "--methods", "direct", "--out", "out/e.h5"]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "dvi.cli", *args, "--executor", "ray", "--workers", "2"],
        cwd=tmp_path,
        env={**env, "DVI_NO_PROGRESS": "1"},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    folder = tmp_path / "out" / "e.h5.partial" / "direct"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and proc.poll() is None:
        if folder.is_dir() and len(list(folder.glob("[0-9]*.h5"))) >= 3:
            break
        time.sleep(0.02)
    assert proc.poll() is None, proc.communicate()[1].decode()[-2000:]
    kids = [k for k in descendants(proc.pid) if alive(k)]
    proc.kill()
    proc.communicate(timeout=30)
    assert len(kids) >= 4 and all_gone(kids) == []  # raylet, GCS, workers, agents: all die with the command
    assert not (tmp_path / "out" / "e.h5").exists()
    kept = _records(folder)
    assert 3 <= len(kept) < TASKS, "the run finished before it was killed; give it more tasks"

    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and "pass --resume to run only the rest" in r.output
    assert len(r.output.strip().splitlines()) == 1
    r = runner.invoke(app, [*args, "--resume"])
    assert r.exit_code == 0, r.output
    assert sorted(counted) == sorted(set(range(TASKS)) - set(kept))
    _check_complete(tmp_path / "out" / "e.h5", kept, TASKS)
    assert not (tmp_path / "out" / "e.h5.partial").exists()
