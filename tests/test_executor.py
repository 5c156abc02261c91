"""The executor seam: local (in process, process pool) and Ray give the same results; Ray tests share one local
instance of 2 CPUs (started once for this module, shut down at its end)."""

from __future__ import annotations

import hashlib
import json
import os
import socket
from pathlib import Path

import pytest
from typer.testing import CliRunner

from dvi.errors import InputError
from dvi.executor import ExecutorConfig, host_info, local_path, open_executor

runner = CliRunner()


def _square(x: int) -> int:
    return x * x


def _fail(x: int) -> int:
    raise InputError(f"bad item {x}")


@pytest.mark.parametrize("workers", [1, 2])
def test_local_executors_give_every_item_once(workers):
    with open_executor(ExecutorConfig("local", workers)) as ex:
        got = list(ex.run(_square, [(i,) for i in range(7)]))
        assert ex.kind == "local" and ex.nodes == 1
        assert local_path(ex.share("x.h5")) == Path("x.h5")  # a local "share" is the path itself
    assert sorted(got) == [(i, i * i) for i in range(7)]  # each index once, with its own result
    if workers == 1:
        assert got == [(i, i * i) for i in range(7)]  # in process: in order


def test_a_failing_unit_stops_the_pool_and_raises_its_error():
    with pytest.raises(InputError, match=r"^bad item [12]$"), open_executor(ExecutorConfig("local", 2)) as ex:
        list(ex.run(_fail, [(1,), (2,)]))


def test_host_info_names_the_machine(monkeypatch):
    models = [line.split(":", 1)[1] for line in Path("/proc/cpuinfo").read_text().splitlines() if "model name" in line]
    monkeypatch.setattr(socket, "gethostname", lambda: "node-7")
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 3, 5})  # a container's narrowed mask
    info = host_info()
    assert info == {"host": "node-7", "cpu": " ".join(models[0].split()), "cpus": 3}


@pytest.mark.parametrize("args", [["collect", "--samples", "5"], ["evaluate", "--scenarios", "sc.h5"]])
def test_an_unknown_executor_is_one_line(tmp_path, args, few_static_tasks):
    from dvi.cli import app

    if args[0] == "evaluate":
        from dvi.data.schema import write_scenarios

        write_scenarios(tmp_path / "sc.h5", few_static_tasks(1))
        args = ["evaluate", "--scenarios", str(tmp_path / "sc.h5"), "--methods", "direct"]
    r = runner.invoke(app, [*args, "--executor", "spark", "--out", str(tmp_path / "o.h5")])
    assert r.exit_code == 2 and r.output.strip() == "error: --executor must be one of local, ray, got 'spark'"
    assert not (tmp_path / "o.h5").exists()


# --------------------------------------------------------------------------- Ray (a local instance, 2 CPUs)


@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray")
    import logging

    # address="local": a new instance even where RAY_ADDRESS names a cluster
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_collect_gives_the_same_bytes_as_local(ray_local):
    from dvi.data.collect import CollectConfig, collect

    local = collect(CollectConfig(samples=1200, seed=5, workers=1, chunk=400))
    on_ray = collect(CollectConfig(samples=1200, seed=5, workers=2, chunk=400, executor="ray"))
    assert len(local.data) == len(on_ray.data) == 1200
    assert on_ray.data.dtype == local.data.dtype and on_ray.data.tobytes() == local.data.tobytes()


def test_ray_shares_files_and_reports_a_units_own_error(ray_local, tmp_path):
    (tmp_path / "in.txt").write_bytes(b"payload")
    with open_executor(ExecutorConfig("ray", 2)) as ex:
        handle = ex.share(tmp_path / "in.txt")
        assert dict(ex.run(_read, [(handle,), (handle,)])) == {0: b"payload", 1: b"payload"}
        with pytest.raises(InputError, match=r"^bad item 3$"):
            list(ex.run(_fail, [(3,)]))


def _read(handle) -> bytes:
    return local_path(handle).read_bytes()


def test_ray_evaluate_gives_the_same_contract_fields_as_local(ray_local, tmp_path, few_static_tasks):
    """Everything that does not depend on wall time: the task set, the episodes' order, seeds, scenario hashes,
    method attributes, the datasets present; here (obstacle-free static tasks, `direct`) also the outcomes."""
    import h5py

    from dvi.cli import app
    from dvi.data.schema import write_scenarios

    write_scenarios(tmp_path / "sc.h5", few_static_tasks(4))
    files = {}
    for ex in ("local", "ray"):
        files[ex] = tmp_path / f"{ex}.h5"
        r = runner.invoke(
            app,
            [
                "evaluate",
                "--scenarios",
                str(tmp_path / "sc.h5"),
                "--methods",
                "direct,direct+oracle",
                "--executor",
                ex,
                "--workers",
                "2",
                "--seed",
                "7",
                "--out",
                str(files[ex]),
            ],
        )
        assert r.exit_code == 0, r.output
    sha = hashlib.sha256((tmp_path / "sc.h5").read_bytes()).hexdigest()
    here = host_info()
    with h5py.File(files["local"]) as a, h5py.File(files["ray"]) as b:
        assert a.attrs["scenarios_sha256"] == b.attrs["scenarios_sha256"] == sha
        config = {ex: json.loads(f.attrs["config"]) for ex, f in (("local", a), ("ray", b))}
        assert config["local"]["seed"] == config["ray"]["seed"] == 7
        assert (config["local"].pop("executor"), config["ray"].pop("executor")) == ("local", "ray")
        assert config["local"] == config["ray"]
        assert list(a["methods"]) == list(b["methods"]) == ["direct", "direct+oracle"]
        for m in a["methods"]:
            ga, gb = a["methods"][m], b["methods"][m]
            assert sorted(ga) == sorted(gb)
            assert dict(ga.attrs) == dict(gb.attrs)
            assert list(ga["episodes"]) == list(gb["episodes"]) == ["0", "1", "2", "3"]
            for g in (ga, gb):
                assert g["success"][()].tolist() == [True] * 4 and g["collided"][()].tolist() == [False] * 4
                assert g["plan_episode"][()].tolist() == [0, 1, 2, 3]  # one call per episode, in task order
                assert g["episode_host"].asstr()[()].tolist() == [here["host"]] * 4
                assert g["episode_cpu"].asstr()[()].tolist() == [here["cpu"]] * 4
                assert g["episode_cpus"][()].tolist() == [here["cpus"]] * 4
