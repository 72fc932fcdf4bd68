"""Measuring the pruned models: terms kept, operations, ns per call and error against tol.

:func:`measure` prunes at each tolerance, compiles each pruned model and measures it
against the full model's C over the workspace (and optionally along a logged trajectory,
in the other bases, and against puma560_folded); :func:`time_sympy_expand` times
``sympy.expand`` on the same functions, the slow route the exact expansion replaces.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from hapgen.codegen import handle, reports
from hapgen.derivations.joint_workspace import Workspace
from hapgen.derivations.reduction import (DEFAULT_TOLERANCES, FUNCTIONS, PRUNED_NAME,
                                          christoffel_vector, expand_function, expand_model,
                                          prune)
from hapgen.derivations.trig_polynomials import BASES, DEFAULT_BASIS, Basis
from hapgen.runtime.studies.pruning_build import (C_FLAGS, Runner, build_pruned,
                                                  default_build_dir, full_library)
from hapgen.runtime.studies.pruning_check import check_trajectory, load_log

_SYMPY_EXPAND = r"""
import json, sys, time
import sympy as sp
from hapgen.codegen import handle
spec = handle.spec("puma560")
f = spec.function(sys.argv[1])
env = {p.symbol: sp.Float(p.default, 17) for p in spec.params}
for n, e in f.locals:
    env[n] = e.xreplace(env)
exprs = [e.xreplace(env) for o in f.outputs for e in o.exprs]
t0 = time.perf_counter()
terms = 0
for k, e in enumerate(exprs):
    x = sp.expand(e)
    terms += 0 if x == 0 else len(sp.Add.make_args(x))
    print(json.dumps({"done": k + 1, "of": len(exprs), "seconds": time.perf_counter() - t0,
                      "terms": terms}), flush=True)
"""


def time_sympy_expand(function: str, limit: float = 120.0) -> dict:
    """Seconds ``sympy.expand`` takes on the outputs of ``function`` (locals inlined,
    parameters as 17-digit Floats), in a subprocess stopped after ``limit`` s."""
    from hapgen.codegen.paths import ROOT
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", _SYMPY_EXPAND, function], cwd=str(ROOT),
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    last = None
    try:
        out, _ = proc.communicate(timeout=limit)
        finished = proc.returncode == 0
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        finished = False
    for line in out.splitlines():
        try:
            last = json.loads(line)
        except ValueError:
            pass
    return {"function": function, "finished": finished, "limit": limit,
            "wall_seconds": round(time.perf_counter() - t0, 1),
            "elements_done": last["done"] if last else 0,
            "elements": last["of"] if last else None,
            "expand_seconds": round(last["seconds"], 1) if last else None,
            "terms": last["terms"] if last else None}


def measure(tolerances=DEFAULT_TOLERANCES, workspace: Workspace | None = None,
            functions: Sequence[str] = FUNCTIONS, basis: str = DEFAULT_BASIS,
            relative: bool = False, points: int = 2000, seed: int = 0,
            reps: int = 2000, build_dir: Path | None = None, coriolis: str = "spec",
            sympy_expand: bool = False, sympy_limit: float = 120.0,
            trajectory=None, compare_bases: bool = True, compare_folded: bool = True,
            log=print) -> tuple[list[dict], dict]:
    """Prune ``functions`` over ``workspace`` at each tolerance, emit and compile each
    pruned model, and measure terms kept, operations after CSE, ns per call (in C, against
    the full model in the same run) and the max error against the full model's C at
    ``points`` seeded random points and every corner of the box (which must be <= the
    certified bound <= tol).  Returns (rows: one per tolerance and function, meta: the
    set-up, reference models, wall times, basis comparison and trajectory checks).
    ``trajectory``: a servo CSV log to check every pruned model along; ``sympy_expand``:
    also time sympy.expand on each function (subprocess, ``sympy_limit`` s each);
    ``compare_bases``: count the terms of the other bases (tables only);
    ``compare_folded``: also compile and time puma560_folded as a reference."""
    if workspace is None:
        raise ValueError("workspace: a Workspace is needed (for a scene's, "
                         "hapgen.runtime.studies.pruning.scene_workspace)")
    t_start = time.perf_counter()
    build_dir = Path(build_dir or default_build_dir())
    ws = workspace
    t0 = time.perf_counter()
    spec = handle.spec("puma560")
    load_s = time.perf_counter() - t0
    b = Basis.make(basis, ws)
    expanded = expand_model(spec, functions, b, coriolis=coriolis, log=log)
    if coriolis == "spec" and "coriolis_vector" in functions and "inertia" in functions:
        t0 = time.perf_counter()
        same = christoffel_vector(expanded["inertia"][0], b) == expanded["coriolis_vector"][0]
        christ_s = time.perf_counter() - t0
    else:
        same, christ_s = None, None

    full, full_ops, full_s = full_library(build_dir, spec=spec, log=log)
    runner = Runner(build_dir)
    rng = np.random.default_rng(seed)
    q_r, qd_r = ws.sample(points, rng)
    sets = {}
    for fn in functions:
        with_qd = len(spec.function(fn).inputs) > 1
        qc, qdc = ws.corners(with_qd)
        y_r = runner.evaluate(full, fn, q_r, qd_r if with_qd else None)
        y_c = runner.evaluate(full, fn, qc, qdc if with_qd else None)
        sets[fn] = (with_qd, qc, qdc, y_r, y_c)
    q_t, qd_t = ws.sample(16, np.random.default_rng(seed + 1))
    full_ns = {fn: runner.time(full, fn, q_t, qd_t, reps) for fn in functions}
    references = []
    if compare_folded:
        # puma560_folded has the numbers folded in too (g0, v_s stay in its struct): the
        # fair reference for what baking in the parameters alone gains
        folded, folded_ops, folded_s = full_library(build_dir, "puma560_folded", log=log)
        for fn in functions:
            with_qd, qc, qdc, y_r, y_c = sets[fn]
            diff = float(np.abs(runner.evaluate(folded, fn, q_r, qd_r if with_qd else None)
                                - y_r).max())
            references.append({
                "function": fn, "puma560_ops": full_ops.get(fn), "puma560_ns": full_ns[fn],
                "folded_ops": folded_ops.get(fn),
                "folded_ns": runner.time(folded, fn, q_t, qd_t, reps),
                "folded_vs_full": diff})

    traj = None
    if trajectory is not None:
        _, tq, tqd = load_log(trajectory)
        traj = (str(trajectory), tq, tqd)

    rows, traj_rows, models = [], [], []
    for tol in tolerances:
        t0 = time.perf_counter()
        pm = prune(spec, ws, tol, functions, b, relative, expanded, seed=seed)
        prune_s = time.perf_counter() - t0
        ev, ops, cc_s, spec_path = build_pruned(pm, build_dir, log)
        models.append({"tol": tol, "spec": str(spec_path), "library": str(ev.lib._name),
                       "prune_seconds": round(prune_s, 2), "compile_seconds": round(cc_s, 1)})
        for fn in functions:
            pf = pm.functions[fn]
            with_qd, qc, qdc, y_r, y_c = sets[fn]
            e_r = float(np.abs(runner.evaluate(ev, fn, q_r, qd_r if with_qd else None)
                               - y_r).max())
            e_c = float(np.abs(runner.evaluate(ev, fn, qc, qdc if with_qd else None)
                               - y_c).max())
            ns = runner.time(ev, fn, q_t, qd_t, reps)
            err = max(e_r, e_c)
            rows.append({
                "tol": tol, "function": fn, "tol_abs": pf.tol, "unit": pf.output.unit,
                "terms_kept": pf.n_kept, "terms_full": pf.n_terms, "ops": ops.get(fn),
                "full_ops": full_ops.get(fn), "ns_median": ns[0], "ns_min": ns[1],
                "ns_max": ns[2], "full_ns": full_ns[fn][0], "bound": pf.bound,
                "err_random": e_r, "err_corners": e_c, "err_max": err,
                "dropped_bound": max(e.dropped_bound for e in pf.elements),
                "ratio_bound": err / pf.bound if pf.bound > 0 and any(
                    e.dropped_bound > 0 for e in pf.elements) else None,
                "ratio_tol": err / pf.tol if pf.tol > 0 else None,
                "ok": bool(err <= pf.tol) if pf.tol > 0 else None,
                "compile_seconds": round(cc_s, 1)})
            log(f"tol {tol:g} {fn}: {pf.n_kept}/{pf.n_terms} terms, {ops.get(fn)} ops, "
                f"{ns[0]:.0f} ns, err {err:.3g} (bound {pf.bound:.3g})")
        if traj is not None:
            res = check_trajectory(ev, full, traj[1], traj[2],
                                   {fn: pm.functions[fn].tol for fn in functions}, functions,
                                   ws, runner)
            traj_rows.append({"tol": tol, **res})

    bases = {}
    if compare_bases:
        for other in BASES:
            if other == basis:
                continue
            ob = Basis.make(other, ws)
            ex = expand_model(spec, [f for f in functions if f != "coriolis_vector"], ob)
            if "coriolis_vector" in functions:
                h = ex["inertia"][0] if "inertia" in ex else expand_function(spec, "inertia",
                                                                             ob)
                tc = time.perf_counter()
                ex["coriolis_vector"] = (christoffel_vector(h, ob), time.perf_counter() - tc)
            counts = {}
            for tol in tolerances:
                pm = prune(spec, ws, tol, functions, ob, relative, ex, seed=seed)
                counts[str(tol)] = {fn: pm.functions[fn].n_kept for fn in functions}
            bases[other] = counts
        bases[basis] = {str(r["tol"]): {} for r in rows}
        for r in rows:
            bases[basis][str(r["tol"])][r["function"]] = r["terms_kept"]

    sym = [time_sympy_expand(fn, sympy_limit) for fn in functions] if sympy_expand else []
    seconds = round(time.perf_counter() - t_start, 1)
    here = reports.machine()
    meta = {
        "model": PRUNED_NAME, "from": f"puma560 spec {spec.hash()}",
        "workspace": ws.to_dict(), "basis": b.to_dict(), "basis_text": b.describe(),
        "relative": relative, "tolerances": list(tolerances), "functions": list(functions),
        "points": points, "corners": {fn: int(len(sets[fn][1])) for fn in functions},
        "seed": seed, "reps": reps, "c_flags": C_FLAGS,
        "expand_seconds": {fn: round(expanded[fn][1], 2) for fn in functions},
        "spec_load_seconds": round(load_s, 1),
        "christoffel_equals_spec": same,
        "christoffel_seconds": round(christ_s, 2) if christ_s is not None else None,
        "full_compile_seconds": round(full_s, 1), "sympy_expand": sym,
        "references": references,
        "terms_by_basis": bases, "models": models, "trajectory": traj_rows,
        "machine": here["machine"], "cpus": here["cpus"], "seconds": seconds,
    }
    return rows, meta
