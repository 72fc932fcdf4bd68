"""A pruned model checked along a trajectory: the states a scene's run logged.

:func:`check_trajectory` evaluates a pruned and a full model along a logged trajectory
and reports, per function, the largest difference against the tolerance (inside the
workspace box, the only place it is claimed); :func:`check_scene_log` prunes for a scene
and checks it along the scene's servo log (``hapgen run`` with ``[accuracy]``).
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from hapgen.codegen import handle
from hapgen.derivations.joint_workspace import NJ, Workspace
from hapgen.derivations.reduction import FUNCTIONS, PrunedModel, prune
from hapgen.derivations.trig_polynomials import DEFAULT_BASIS
from hapgen.runtime.studies.pruning_build import (Runner, build_pruned, default_build_dir,
                                                  full_evaluator)


def format_value(v, spec=".3g") -> str:
    """``v`` formatted by ``spec``; '-' for None and non-finite floats (in tables)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def _outputs(model, function: str, q: np.ndarray, qd: np.ndarray, runner=None) -> np.ndarray:
    """(n, size) outputs of any evaluator-like ``model`` along the rows of q, qd."""
    if isinstance(model, PrunedModel):
        return model.evaluate(function, q, qd)
    f = model.spec.function(function)
    if runner is not None and hasattr(model, "lib"):
        return runner.evaluate(model, function, q, qd if len(f.inputs) > 1 else None)
    rows = []
    for k in range(len(q)):
        ins = {"q": q[k], "qd": qd[k]}
        rows.append(np.asarray(model.call(function, *[ins[a.name] for a in f.inputs])[0])
                    .reshape(-1))
    return np.array(rows)


def check_trajectory(pruned, full, q_log, qd_log, tol=None, functions=None,
                     workspace: Workspace | None = None, runner: Runner | None = None) -> dict:
    """Evaluate ``pruned`` and ``full`` along a logged trajectory (arrays (n, 6) of joint
    angles [rad] and rates [rad/s]) and return, per function, the largest |pruned - full|
    over the samples and elements, the tolerance and whether it is met.

    ``pruned``, ``full``: a :class:`PrunedModel` or any evaluator of hapgen.codegen.evaluate
    (CEvaluator, SympyEvaluator, ...).  ``tol``: a number, {function: number}, or None (the
    PrunedModel's absolute tolerances).  ``workspace`` (default: the PrunedModel's): samples
    outside it are counted, and their worst error reported apart - the bound is claimed
    only inside.  ``runner``: evaluate CEvaluators in C, many points per call."""
    q = np.atleast_2d(np.asarray(q_log, float))
    qd = np.atleast_2d(np.asarray(qd_log, float))
    if q.shape[1] != NJ or qd.shape != q.shape:
        raise ValueError(f"q_log and qd_log must both be (n, {NJ}); got {q.shape}, {qd.shape}")
    if isinstance(pruned, PrunedModel):
        functions = functions or list(pruned.functions)
        workspace = workspace or pruned.workspace
    else:
        functions = functions or [f.name for f in pruned.spec.functions if f.name in FUNCTIONS]
    inside = workspace.contains(q, qd) if workspace is not None else np.ones(len(q), bool)
    result = {"n_points": int(len(q)), "n_outside": int((~inside).sum()), "functions": {}}
    all_ok = True
    for fn in functions:
        if tol is None:
            if not isinstance(pruned, PrunedModel):
                raise ValueError("tol is needed when pruned is not a PrunedModel")
            t = pruned.functions[fn].tol
        else:
            t = tol[fn] if isinstance(tol, dict) else float(tol)
        err = np.abs(_outputs(pruned, fn, q, qd, runner) - _outputs(full, fn, q, qd, runner))
        per_point = err.max(1) if err.size else np.zeros(len(q))
        e_in = float(per_point[inside].max()) if inside.any() else 0.0
        e_out = float(per_point[~inside].max()) if (~inside).any() else None
        ok = bool(e_in <= t) if t > 0 else True
        all_ok &= ok
        worst = int(np.argmax(np.where(inside, per_point, -1.0))) if inside.any() else None
        result["functions"][fn] = {"max_abs_error": e_in, "tol": t, "ok": ok,
                                   "worst_sample": worst, "max_abs_error_outside": e_out,
                                   "ratio": e_in / t if t > 0 else None}
    result["ok"] = bool(all_ok)
    return result


def load_log(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, q, qd) from a servo CSV log with the columns q1[rad]..q6[rad] and
    qd1[rad/s]..qd6[rad/s] (and t[s], else t = row index); other columns are ignored."""
    import re
    path = Path(path)
    with path.open() as fh:
        header = fh.readline()
    names = [re.sub(r"\[.*\]$", "", h.strip()) for h in header.strip().split(",")]
    need = [f"q{i}" for i in range(1, NJ + 1)] + [f"qd{i}" for i in range(1, NJ + 1)]
    missing = [c for c in need if c not in names]
    if missing:
        raise ValueError(f"{path}: the log lacks the columns {', '.join(missing)}")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    col = {n: k for k, n in enumerate(names)}
    q = data[:, [col[f"q{i}"] for i in range(1, NJ + 1)]]
    qd = data[:, [col[f"qd{i}"] for i in range(1, NJ + 1)]]
    t = data[:, col["t"]] if "t" in col else np.arange(len(data), dtype=float)
    return t, q, qd


def check_scene_log(log_path, tol: float = 1e-3, scene=None,
                    workspace: Workspace | str | None = None,
                    functions: Sequence[str] = FUNCTIONS, basis: str = DEFAULT_BASIS,
                    relative: bool = False, build_dir: Path | None = None,
                    stride: int = 1, full=None, log=None) -> dict:
    """Prune for a scene and check its servo log: the pruned model's declared tolerance is
    met along the scene's own run.  Workspace: ``workspace`` (a Workspace; "trajectory":
    the hull of the log itself, +0.05 rad and +0.1 rad/s), else the scene's (a Scene or
    its flat config) q0 +- 0.6 rad with |qd| <= 1 rad/s.  Builds
    the pruned C into ``build_dir`` (default out/prune/build, cached by spec hash); the
    full model: ``full`` (an evaluator), else :func:`full_evaluator`."""
    t0 = time.perf_counter()
    _, q, qd = load_log(log_path)
    q, qd = q[::stride], qd[::stride]
    if isinstance(workspace, str):
        if workspace != "trajectory":
            raise ValueError(f"workspace: a Workspace or 'trajectory', got {workspace!r}")
        ws = Workspace.from_trajectory(q, qd)
    else:
        ws = workspace or Workspace.from_scene(scene)
    build_dir = Path(build_dir or default_build_dir())
    pm = prune(handle.spec("puma560"), ws, tol, functions, basis, relative, log=log)
    ev, _, _, spec_path = build_pruned(pm, build_dir, log)
    full = full or full_evaluator(build_dir, pm.full_spec, log)
    runner = Runner(build_dir)
    res = check_trajectory(ev, full, q, qd, {fn: pm.functions[fn].tol for fn in functions},
                           functions, ws, runner)
    res.update({"log": str(log_path), "workspace": ws.to_dict(), "basis": basis,
                "relative": relative, "requested_tol": tol, "pruned_spec": str(spec_path),
                "bound": {fn: pm.functions[fn].bound for fn in functions},
                "terms": {fn: [pm.functions[fn].n_kept, pm.functions[fn].n_terms]
                          for fn in functions},
                "seconds": round(time.perf_counter() - t0, 1)})
    return res


def trajectory_markdown(res: dict) -> str:
    """A check_scene_log / check_trajectory result as a markdown table (for summary.md)."""
    lines = [f"Pruned model along the run: {res['n_points']} samples, {res['n_outside']} "
             "outside the workspace box (no bound claimed there).", "",
             "| function | terms kept | tol | max abs error (inside) | error / tol | met |",
             "|---|---|---|---|---|---|"]
    for fn, r in res["functions"].items():
        terms = res.get("terms", {}).get(fn)
        lines.append(f"| {fn} | {f'{terms[0]} / {terms[1]}' if terms else '-'} | "
                     f"{r['tol']:.3g} | {r['max_abs_error']:.3g} | "
                     f"{format_value(r['ratio'], '.2g')} | {'yes' if r['ok'] else 'NO'} |")
    return "\n".join(lines)
