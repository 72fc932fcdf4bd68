"""hapgen.runtime.studies.sweeps: the same seeded task list gives bit-identical results, in task order,
serially in this process, on local worker processes and on a local Dask cluster; errors
are clear (unpicklable function, missing Dask, failing task)."""
import os
import sys

import pytest

from hapgen.runtime.studies import sweeps
from hapgen.runtime.studies.sweeps import run_tasks, seed_tasks, selfcheck_task

N_TASKS = 12


@pytest.fixture(scope="module")
def tasks():
    return seed_tasks([{"n": 5000} for _ in range(N_TASKS)], seed=20000)


@pytest.fixture(scope="module")
def serial(tasks):
    return run_tasks(selfcheck_task, tasks, workers=0)


def _bits(results):
    return [(r["seed"], r["hex"]) for r in results]


def test_serial_runs_here_in_task_order(tasks, serial):
    assert [r["seed"] for r in serial] == [t["seed"] for t in tasks]
    assert {r["pid"] for r in serial} == {os.getpid()}
    assert len({r["hex"] for r in serial}) == N_TASKS     # the seeds really differ


def test_local_processes_bit_identical(tasks, serial):
    local = run_tasks(selfcheck_task, tasks, workers=2)
    assert _bits(local) == _bits(serial)
    assert os.getpid() not in {r["pid"] for r in local}   # really ran elsewhere


def test_dask_cluster_bit_identical(tasks, serial):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        on_dask = run_tasks(selfcheck_task, tasks, scheduler=cluster.scheduler_address)
        # The client closed after the run; the cluster must still be serving.
        again = run_tasks(selfcheck_task, tasks[:3], scheduler=cluster.scheduler_address)
    assert _bits(on_dask) == _bits(serial)
    assert _bits(again) == _bits(serial[:3])
    assert os.getpid() not in {r["pid"] for r in on_dask}


def test_seeds_depend_on_index_only(tasks):
    assert seed_tasks([{"n": 5000}] * 5, seed=20000) == tasks[:5]
    assert seed_tasks([{"n": 5000}] * 5, seed=20001) != tasks[:5]
    plain = [{"a": 1}]
    seed_tasks(plain, 1)
    assert plain == [{"a": 1}]                              # inputs are not modified


def test_unpicklable_function_rejected():
    with pytest.raises(TypeError, match="top-level function"):
        run_tasks(lambda t: t, [{}], workers=0)


def test_missing_dask_names_package(monkeypatch):
    monkeypatch.setitem(sys.modules, "dask", None)          # import dask -> ImportError
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(ImportError, match=r"'distributed'.*hapgen\[sweeps\]"):
        run_tasks(selfcheck_task, [{"seed": 1}], scheduler="tcp://127.0.0.1:1")


@pytest.mark.parametrize("workers", [0, 2])
def test_failing_task_is_named(workers):
    with pytest.raises(KeyError) as info:
        run_tasks(selfcheck_task, [{"seed": 1}, {"n": 10}], workers=workers)
    assert any("task 1" in n for n in getattr(info.value, "__notes__", []))


def test_arguments():
    assert run_tasks(selfcheck_task, [], workers=2) == []
    with pytest.raises(ValueError, match="local processes only"):
        run_tasks(selfcheck_task, [{"seed": 1}], scheduler="tcp://127.0.0.1:1", workers=2)
    with pytest.raises(ValueError):
        run_tasks(selfcheck_task, [{"seed": 1}], workers=-1)


def test_selfcheck_cli(capsys):
    assert sweeps.main(["--tasks", "4", "--workers", "2"]) == 0
    assert "bit-identical to serial" in capsys.readouterr().out
