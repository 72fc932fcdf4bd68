"""Running the tasks and turning their results into the study's figures: a row per
(system, integrator, step) with its error against the reference, the observed orders and
the per-integrator summary (cheapest step per tolerance, largest stable step)."""
from __future__ import annotations

import math
import os
import time

import numpy as np

from hapgen.codegen.paths import BUILD

from .build import bench_ns
from .settings import PLANT, SYSTEMS, TIMING_FIELDS, TOLERANCES, Settings
from .tasks import make_tasks, order_for_chunks, run_task, state_error


def collect(s_cfg: Settings, systems=SYSTEMS, build_dir=BUILD, scheduler=None, workers=None,
            integrators=None, log=print) -> dict:
    """Run every task and assemble rows, references, stability and summary (no files)."""
    from hapgen.runtime.studies.sweeps import run_tasks
    tasks = make_tasks(s_cfg, systems, build_dir, integrators)
    if scheduler is None and workers != 0:
        order = order_for_chunks(tasks, workers or os.cpu_count() or 1)
    else:
        order = list(range(len(tasks)))
    t0 = time.perf_counter()
    out = run_tasks(run_task, [tasks[i] for i in order], scheduler=scheduler, workers=workers)
    results = [None] * len(tasks)
    for i, r in zip(order, out):
        results[i] = r
    log(f"{len(tasks)} tasks in {time.perf_counter() - t0:.1f} s")
    ns = bench_ns(build_dir) if PLANT in systems else {}
    refs = {r["result"]["system"]: r["result"] for r in results if r["task"]["kind"] == "reference"}
    stab = [r["result"] for r in results if r["task"]["kind"] == "stability"]
    long_ = [r["result"] for r in results if r["task"]["kind"] == "long"]
    rows = []
    for r in results:
        if r["task"]["kind"] != "run":
            continue
        t, res, tim = r["task"], r["result"], r["timing"]
        ref = refs[t["system"]]
        if res["final"] is not None and ref["final"] is not None:
            err, eq, ev = state_error(t["system"], res["final"], ref["final"])
        else:
            err = eq = ev = math.nan
        row = {"system": t["system"], "integrator": t["integrator"], "h": t["h"],
               "T": s_cfg.plant_T if t["system"] == PLANT else s_cfg.dumbbell_T,
               "steps": res["steps"], "status": res["status"], "err": err, "err_q": eq,
               "err_v": ev, "at_ref_floor": bool(math.isfinite(err)
                                                 and err < 10 * ref["diff"]),
               **{k: res[k] for k in ("energy_drift", "energy_drift_half", "max_T", "gap",
                                      "vel_residual", "rhs_per_s", "iterations_mean",
                                      "iterations_max", "c_calls")}}
        row.update({k: tim[k] for k in TIMING_FIELDS})
        if t["system"] == PLANT and res["c_calls"] is not None and ns:
            row["c_s_per_s"] = sum(v * ns.get(f, math.nan) for f, v in res["c_calls"].items()
                                   ) * 1e-9
        rows.append(row)
    orders = observed_orders(rows, refs)
    summary = summarise(rows, stab, orders)
    return {"rows": rows, "references": list(refs.values()), "stability": stab,
            "long_energy": long_,
            "summary": summary, "bench_ns": ns, "tasks": len(tasks),
            "task_seconds": sum(r["timing"]["seconds"] for r in results)}


ORDER_WINDOW = 1e-2     # largest error in the order fit


def order_points(rows, system, integrator, ref_diff) -> list[tuple[float, float]]:
    """(h, err) of the successful runs with err in [max(100 ref_diff, 1e-10), ORDER_WINDOW],
    by increasing h: the points the observed orders use."""
    lo = max(100 * ref_diff, 1e-10)
    return sorted((r["h"], r["err"]) for r in rows if r["system"] == system
                  and r["integrator"] == integrator and r["status"] == "ok"
                  and math.isfinite(r["err"]) and lo <= r["err"] <= ORDER_WINDOW)


def observed_orders(rows, refs) -> dict:
    """Per (system, integrator): (least-squares slope of log err on log h over
    :func:`order_points`, slope of its two smallest steps); nan with fewer than 2 points."""
    out = {}
    for key in dict.fromkeys((r["system"], r["integrator"]) for r in rows):
        pts = order_points(rows, *key, refs[key[0]]["diff"])
        if len(pts) >= 2:
            x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
            out[key] = (float(np.polyfit(x, y, 1)[0]),
                        float((y[1] - y[0]) / (x[1] - x[0])))
        else:
            out[key] = (math.nan, math.nan)
    return out


def summarise(rows, stab, orders) -> list[dict]:
    """Per system and integrator: observed order, the cheapest grid step (fewest rhs
    evaluations per simulated second) with err <= each tolerance, the largest stable step."""
    out = []
    st = {(s["system"], s["integrator"]): s for s in stab}
    for (system, integ), order in orders.items():
        sel = [r for r in rows if r["system"] == system and r["integrator"] == integ
               and r["status"] == "ok" and math.isfinite(r["err"])]
        item = {"system": system, "integrator": integ, "order": order[0],
                "order_smallest_steps": order[1]}
        for tol in TOLERANCES:
            ok = [r for r in sel if r["err"] <= tol]
            best = min(ok, key=lambda r: (r["rhs_per_s"], -r["h"])) if ok else None
            key = f"{tol:g}"
            item[f"h_{key}"] = best["h"] if best else None
            item[f"rhs_per_s_{key}"] = best["rhs_per_s"] if best else None
            item[f"c_s_per_s_{key}"] = best["c_s_per_s"] if best else None
            item[f"err_{key}"] = best["err"] if best else None
        s = st.get((system, integ), {})
        item.update({"h_stable": s.get("h_stable"), "h_unstable": s.get("h_unstable"),
                     "stable_capped": s.get("capped"), "unstable_reason": s.get("reason")})
        out.append(item)
    return out
