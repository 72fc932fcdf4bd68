"""The study's independent tasks, each a pure function of its arguments so that they can
run on any worker: one run, the converged reference, the largest stable step, a long
energy run; and the task list with an order that balances the workers' chunks."""
from __future__ import annotations

import math
import os
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from hapgen.codegen.paths import BUILD

from .dumbbell import dumbbell_run, dumbbell_timing
from .plant import plant_run, plant_timing
from .settings import PLANT, SYSTEMS, Settings, integrators_of


def _run(system, integrator, h, T, s_cfg, build_dir, trace=False):
    if system == PLANT:
        return plant_run(integrator, h, T, s_cfg.samples, build_dir, trace)
    return dumbbell_run(system.split("/", 1)[1], integrator, h, T, s_cfg.samples, build_dir,
                        trace)


def state_error(system: str, x, ref) -> tuple[float, float, float]:
    """(err, err_q, err_v) of a final state against the reference's (see the docstring)."""
    x, ref = np.array(x, float), np.asarray(ref, float)
    if system == PLANT:
        q, v, qr, vr = x[:6], x[6:], ref[:6], ref[6:]
    else:
        if np.dot(x[3:7], ref[3:7]) < 0:          # q and -q are the same rotation
            x[3:7] = -x[3:7]
        q, v, qr, vr = x[:9], x[9:], ref[:9], ref[9:]
    eq = float(np.abs(q - qr).max())
    ev = float(np.abs(v - vr).max() / max(float(np.abs(vr).max()), 1e-300))
    return max(eq, ev), eq, ev


def reference(system: str, T: float, s_cfg: Settings, build_dir=BUILD) -> dict:
    """RK4 at h_ref = ref_h0 / 2^k, halved until ref(h_ref) and ref(h_ref/2) agree to
    ref_tol (or h_ref/2 < ref_h_min: ``converged`` False)."""
    h = s_cfg.ref_h0
    prev = _run(system, "rk4", h, T, s_cfg, build_dir)
    tried = []
    while True:
        cur = _run(system, "rk4", h / 2, T, s_cfg, build_dir)
        if prev["status"] != "ok" or cur["status"] != "ok":
            diff = math.inf
        else:
            diff = state_error(system, prev["final"], cur["final"])[0]
        tried.append((h, diff))
        if diff <= s_cfg.ref_tol or h / 4 < s_cfg.ref_h_min:
            break
        h, prev = h / 2, cur
    return {"system": system, "h_ref": h, "h_used": h / 2, "diff": diff,
            "converged": diff <= s_cfg.ref_tol, "final": cur["final"],
            "energy_drift": cur["energy_drift"], "tried": tried}


def _stable(system, integrator, h, T, s_cfg, build_dir) -> tuple[bool, str]:
    r = _run(system, integrator, h, T, s_cfg, build_dir)
    if r["status"] != "ok":
        return False, r["status"]
    if not r["energy_drift"] <= s_cfg.stable_energy:
        return False, f"energy drift {r['energy_drift']:.2g} of max T"
    return True, "ok"


def stability(system: str, integrator: str, T: float, s_cfg: Settings, build_dir=BUILD) -> dict:
    """Largest stable step (see the docstring): bracket by doubling/halving from
    stable_h0, then bisect in log h."""
    h_max = T / 5
    probes = []

    def probe(h):
        ok, why = _stable(system, integrator, h, T, s_cfg, build_dir)
        probes.append((h, ok, why))
        return ok, why

    h = min(s_cfg.stable_h0, h_max)
    ok, why = probe(h)
    lo = hi = None
    if ok:
        lo = h
        while lo < h_max:
            h = min(2 * lo, h_max)
            ok, why = probe(h)
            if not ok:
                hi = h
                break
            lo = h
    else:
        hi = h
        while hi / 2 >= s_cfg.stable_h_min:
            h = hi / 2
            ok, _ = probe(h)
            if ok:
                lo = h
                break
            hi = h
    if lo is not None and hi is not None:
        for _ in range(s_cfg.bisections):
            h = math.sqrt(lo * hi)
            if probe(h)[0]:
                lo = h
            else:
                hi = h
    reason = next((w for hh, k, w in probes if hh == hi), "") if hi is not None else ""
    return {"system": system, "integrator": integrator, "h_stable": lo, "h_unstable": hi,
            "capped": hi is None, "reason": reason, "probes": probes}


LONG_WINDOWS = (8, 4, 2, 1)    # the long runs' energy windows [0, long_T / k]


def long_energy(integrator: str, h: float, T: float, build_dir=BUILD) -> dict:
    """A long PUMA run: max |E - E0| / max T over [0, T/8], [0, T/4], [0, T/2], [0, T]
    (bounded error: about equal; secular drift: doubling with the window)."""
    r = plant_run(integrator, h, T, samples=400, build_dir=build_dir, trace=True)
    windows = []
    for k in LONG_WINDOWS:
        t1 = T / k
        windows.append((t1, max((d for t, d in r["trace"] if t <= t1 * (1 + 1e-9)),
                                default=math.nan) if r["status"] == "ok" else math.nan))
    return {"system": PLANT, "integrator": integrator, "h": h, "T": T,
            "status": r["status"], "windows": windows}


def run_task(task: dict) -> dict:
    """One independent task (top level, for sweeps.run_tasks): kind 'run', 'reference',
    'stability' or 'long'.  Returns {"result": ... (deterministic), "timing": ...}."""
    s_cfg = Settings(**{**task["settings"], "steps": tuple(task["settings"]["steps"]),
                        "long_steps": tuple(task["settings"]["long_steps"])})
    bd, system = task["build_dir"], task["system"]
    T = s_cfg.plant_T if system == PLANT else s_cfg.dumbbell_T
    t0 = time.perf_counter()
    if task["kind"] == "reference":
        res, timing = reference(system, T, s_cfg, bd), {}
    elif task["kind"] == "stability":
        res, timing = stability(system, task["integrator"], s_cfg.stable_T, s_cfg, bd), {}
    elif task["kind"] == "long":
        res, timing = long_energy(task["integrator"], task["h"], s_cfg.long_T, bd), {}
    else:
        res = _run(system, task["integrator"], task["h"], T, s_cfg, bd)
        if system == PLANT:
            timing = plant_timing(task["integrator"], task["h"], T, s_cfg, bd)
        else:
            timing = dumbbell_timing(system.split("/", 1)[1], task["integrator"], task["h"],
                                     T, s_cfg, bd)
    timing["seconds"] = time.perf_counter() - t0
    timing["pid"] = os.getpid()
    return {"task": {k: v for k, v in task.items() if k != "settings"}, "result": res,
            "timing": timing}


def make_tasks(s_cfg: Settings, systems=SYSTEMS, build_dir=BUILD, integrators=None) -> list:
    common = {"settings": asdict(s_cfg), "build_dir": str(Path(build_dir).resolve())}
    tasks = []
    for system in systems:
        ints = [i for i in integrators_of(system) if integrators is None or i in integrators]
        tasks.append({**common, "kind": "reference", "system": system})
        for i in ints:
            tasks.append({**common, "kind": "stability", "system": system, "integrator": i})
            for h in s_cfg.steps:
                tasks.append({**common, "kind": "run", "system": system, "integrator": i,
                              "h": h})
            if system == PLANT:
                tasks += [{**common, "kind": "long", "system": system, "integrator": i,
                           "h": h} for h in s_cfg.long_steps]
    return tasks


def _cost(task) -> float:
    """Rough seconds of a task, for ordering only."""
    s = task["settings"]
    plant_ = task["system"] == PLANT
    T = s["plant_T"] if plant_ else s["dumbbell_T"]
    one_wheel = task["system"].endswith(("_w1", "_w2"))
    if task["kind"] == "reference":
        n = T / (3e-6 if one_wheel else s["ref_h0"] / 2) * 2
        return n * (100e-6 if plant_ else 3e-6)
    if task["kind"] == "stability":
        return (0.5 if plant_ else 0.05) * T / 0.5
    if task["kind"] == "long":
        return s["long_T"] / task["h"] * (15 if task["integrator"] == "implicit_midpoint"
                                          else 3) * 25e-6
    n = T / task["h"]
    ev = {"euler": 1, "semi_implicit_euler": 1.5, "midpoint": 2, "rk4": 4,
          "implicit_midpoint": 15}[task["integrator"]]
    return n * ev * (25e-6 if plant_ else 0.7e-6) + (0.05 if plant_ else 0.02)


def order_for_chunks(tasks: list, workers: int) -> list[int]:
    """Task indices in an order that balances the contiguous chunks of
    ProcessPoolExecutor.map (chunksize as sweeps.run_tasks chooses it): greedy bins,
    heaviest first."""
    n = len(tasks)
    costs = [_cost(t) for t in tasks]
    by_cost = sorted(range(n), key=lambda i: -costs[i])
    chunk = max(1, n // (4 * max(1, workers)))
    if chunk == 1:
        return by_cost
    nb = math.ceil(n / chunk)
    cap = [chunk] * nb
    cap[-1] = n - chunk * (nb - 1)
    bins, loads = [[] for _ in range(nb)], [0.0] * nb
    for i in by_cost:
        b = min((j for j in range(nb) if len(bins[j]) < cap[j]), key=lambda j: loads[j])
        bins[b].append(i)
        loads[b] += costs[i]
    full = sorted((j for j in range(nb) if cap[j] == chunk), key=lambda j: -loads[j])
    last = [j for j in range(nb) if cap[j] != chunk]
    return [i for j in full + last for i in bins[j]]

