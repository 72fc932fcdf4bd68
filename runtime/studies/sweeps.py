"""Run many independent simulations ("tasks") on local processes or on a Dask cluster.

:func:`run_tasks` calls ``func(task)`` for every task dict and returns the results in
task order, wherever they ran:

* ``scheduler=None`` (default) — a :class:`concurrent.futures.ProcessPoolExecutor` with
  ``workers`` processes (default ``os.cpu_count()``); ``workers=0`` runs the tasks one
  after another in this process (debugging, profiling, reference results);
* ``scheduler="tcp://host:8786"`` — a running Dask cluster, through
  ``dask.distributed.Client(address)``.  Dask is optional: install it with
  ``pip install 'hapgen[sweeps]'`` (which pulls ``dask[distributed]``).

Rules that make a sweep reproducible: ``func`` is a top-level function of an importable
module (it is pickled by reference, so the same code runs in every backend), each task
is self-contained, and a task that draws random numbers carries its own ``seed``
(:func:`seed_tasks`) instead of sharing a generator.  Then no result depends on which
worker ran it or in what order; on the same software stack (Python, numpy) the results
are bit-identical across backends.

``python3 -m hapgen.runtime.studies.sweeps [--scheduler ADDR] [--workers N]`` runs seeded
:func:`selfcheck_task` tasks serially and on the chosen backend and reports whether the
results agree bit for bit — a quick check of a new cluster.
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
import pickle
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Callable

import numpy as np

DASK_HINT = ("pip install 'hapgen[sweeps]'  (or: python3 -m pip install "
             "'dask[distributed]')")


def seed_tasks(tasks: list[dict], seed: int) -> list[dict]:
    """Copies of ``tasks`` with a key ``"seed"``: independent 63-bit integers spawned
    from ``seed`` by numpy's SeedSequence, one per task index, so a task's stream
    depends only on (seed, its index) and never on the worker or the order of execution."""
    children = np.random.SeedSequence(seed).spawn(len(tasks))
    return [{**t, "seed": int(c.generate_state(1, np.uint64)[0] >> np.uint64(1))}
            for t, c in zip(tasks, children)]


def _check_func(func: Callable) -> None:
    # Workers import func by module and name: a lambda or a nested function would work
    # serially (and even on Dask, via cloudpickle) but not on local processes.
    try:
        pickle.dumps(func)
    except Exception as e:
        raise TypeError(f"run_tasks needs a top-level function of an importable module, "
                        f"got {func!r} ({type(e).__name__}: {e})") from None


def _annotate(err: BaseException, i: int, task: Any) -> BaseException:
    err.add_note(f"raised by task {i}: {task!r}")
    return err


def _run_serial(func, tasks):
    results = []
    for i, task in enumerate(tasks):
        try:
            results.append(func(task))
        except Exception as e:
            raise _annotate(e, i, task)
    return results


def _run_processes(func, tasks, workers):
    workers = min(workers, len(tasks))
    # spawn, not fork: the same start method on every OS, and safe when the parent
    # already runs threads (a Dask client, a plotting backend).
    ctx = multiprocessing.get_context("spawn")
    chunk = max(1, len(tasks) // (4 * workers))   # fewer round trips for tiny tasks
    results = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        try:
            for r in pool.map(func, tasks, chunksize=chunk):
                results.append(r)
        except Exception as e:
            raise _annotate(e, len(results), tasks[len(results)])
    return results


SCHEDULER_TIMEOUT = 10          # s to connect to a Dask scheduler


def _dask_client(address: str):
    try:
        from dask.distributed import Client
    except ImportError as e:
        raise ImportError(f"scheduler={address!r} needs Dask's 'distributed' package, "
                          f"which is not installed: {DASK_HINT}") from e
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        # one line for the command line: the address and why (a typo, nothing listening)
        raise ConnectionError(f"cannot reach the Dask scheduler at {address!r} within "
                              f"{SCHEDULER_TIMEOUT} s: {e}") from None


def _run_dask(func, tasks, address):
    with _dask_client(address) as client:   # closes the connection, not the cluster
        # pure=False: equal tasks still get a key (and a result slot) each.
        futures = client.map(func, tasks, pure=False)
        try:
            return client.gather(futures)
        except Exception as e:
            failed = next((i for i, f in enumerate(futures) if f.status == "error"), None)
            if failed is None:
                raise
            e.add_note(f"the scheduler and every worker must be able to import "
                       f"{func.__module__!r} (same environment as this client)")
            raise _annotate(e, failed, tasks[failed])


def run_tasks(func: Callable[[dict], Any], tasks: list[dict],
              scheduler: str | None = None, workers: int | None = None) -> list:
    """``[func(t) for t in tasks]``, computed in parallel.

    ``scheduler``: None for local processes, else the address of a Dask scheduler
    (``"tcp://10.0.0.5:8786"``); ``workers``: the number of local processes (default
    ``os.cpu_count()``, 0 = serially in this process); it cannot be combined with
    ``scheduler`` (a cluster's size is set where the cluster is started).

    The first failing task (in task order for local runs) re-raises its exception,
    with a note naming the task.  Raises TypeError if ``func`` cannot be pickled by
    reference, ImportError naming the package if Dask is asked for but not installed.
    """
    _check_func(func)
    tasks = list(tasks)
    if scheduler is not None and workers is not None:
        raise ValueError("workers applies to local processes only; a Dask cluster's "
                         "size is set where the cluster is started")
    if workers is not None and workers < 0:
        raise ValueError(f"workers must be >= 0, got {workers}")
    if not tasks:
        return []
    if scheduler is not None:
        return list(_run_dask(func, tasks, scheduler))
    if workers is None:
        workers = os.cpu_count() or 1
    if workers == 0:
        return _run_serial(func, tasks)
    return _run_processes(func, tasks, workers)


def selfcheck_task(task: dict) -> dict:
    """A seeded floating-point workload for checking that backends agree bit for bit:
    a random walk of ``task["n"]`` (default 10000) steps from ``task["seed"]``, its sum
    of sines and its float64 bytes as hex.  ``pid`` tells where it ran."""
    rng = np.random.default_rng(task["seed"])
    walk = np.cumsum(rng.standard_normal(int(task.get("n", 10_000))))
    value = float(np.sin(walk).sum() + walk[-1] * np.exp(-abs(walk).mean()))
    return {"seed": task["seed"], "value": value, "hex": value.hex(), "pid": os.getpid()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m hapgen.runtime.studies.sweeps",
                                 description="check that a backend reproduces serial "
                                             "results bit for bit")
    ap.add_argument("--scheduler", help="Dask scheduler address (default: local processes)")
    ap.add_argument("--workers", type=int, help="local processes (default: cpu count)")
    ap.add_argument("--tasks", type=int, default=16)
    ap.add_argument("--seed", type=int, default=2000)
    args = ap.parse_args(argv)
    tasks = seed_tasks([{"n": 20_000} for _ in range(args.tasks)], args.seed)
    reference = run_tasks(selfcheck_task, tasks, workers=0)
    t0 = time.perf_counter()
    results = run_tasks(selfcheck_task, tasks, scheduler=args.scheduler,
                        workers=args.workers)
    seconds = time.perf_counter() - t0
    bad = [i for i, (a, b) in enumerate(zip(reference, results)) if a["hex"] != b["hex"]]
    where = args.scheduler or "local processes"
    print(f"{len(tasks)} tasks on {where} ({len({r['pid'] for r in results})} worker "
          f"process(es), {seconds:.2f} s): "
          + ("bit-identical to serial" if not bad else f"tasks {bad} differ from serial"))
    return 1 if bad else 0


if __name__ == "__main__":
    # Run the copy imported as hapgen.runtime.studies.sweeps, so pickled functions name that module.
    from hapgen.runtime.studies.sweeps import main as _main
    sys.exit(_main())
