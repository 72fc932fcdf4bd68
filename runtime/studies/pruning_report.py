"""The report of the pruning study: prune.md, prune.csv, prune.json and prune.png.

What :func:`hapgen.runtime.studies.pruning_measure.measure` found, as a Markdown report
(the guarantee, the table per tolerance and function, the reference models, wall times,
terms kept by basis, the trajectory check), a CSV and a JSON of the rows, and a plot of
operations, ns per call and measured error against the tolerance.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from hapgen.codegen import reports
from hapgen.derivations.joint_workspace import NJ, Workspace
from hapgen.derivations.reduction import DEFAULT_TOLERANCES, FUNCTIONS, PRUNED_NAME
from hapgen.derivations.trig_polynomials import DEFAULT_BASIS
from hapgen.runtime.studies.pruning_check import format_value
from hapgen.runtime.studies.pruning_measure import measure

FIELDS = ["tol", "function", "tol_abs", "unit", "terms_kept", "terms_full", "ops",
          "full_ops", "ns_median", "ns_min", "ns_max", "full_ns", "bound", "dropped_bound",
          "err_random", "err_corners", "err_max", "ratio_bound", "ratio_tol", "ok",
          "compile_seconds"]
TOL_FLOOR = 1e-9              # where tol = 0 is plotted


def write_report(out_dir, tolerances=DEFAULT_TOLERANCES, workspace: Workspace | None = None,
                 functions: Sequence[str] = FUNCTIONS, basis: str = DEFAULT_BASIS,
                 relative: bool = False, points: int = 2000, seed: int = 0,
                 reps: int = 2000, build_dir: Path | None = None, coriolis: str = "spec",
                 sympy_expand: bool = False, sympy_limit: float = 120.0,
                 trajectory=None, compare_bases: bool = True, compare_folded: bool = True,
                 log=print) -> Path:
    """:func:`hapgen.runtime.studies.pruning_measure.measure` (the same arguments), written
    as prune.md, prune.csv, prune.json and prune.png into ``out_dir``; returns prune.md."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows, meta = measure(tolerances, workspace, functions, basis, relative, points, seed, reps,
                         build_dir, coriolis, sympy_expand, sympy_limit, trajectory,
                         compare_bases, compare_folded, log)
    reports.write_csv(out_dir / "prune.csv", rows, FIELDS)
    reports.write_json(out_dir / "prune.json", {"meta": meta, "rows": rows})
    plot(rows, out_dir / "prune.png", functions, workspace.label)
    path = reports.write_markdown(out_dir / "prune.md", report_markdown(rows, meta))
    log(f"wrote {path} (+ prune.csv, prune.json, prune.png) in {meta['seconds']} s")
    return path


def report_table(rows) -> str:
    head = ["tol", "function", "tol (abs)", "terms kept / full", "ops (full)",
            "ns/call (min-max)", "full ns", "certified bound", "measured max err",
            "measured / bound", "<= tol"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        ok = "yes" if r["ok"] else ("round-off" if r["ok"] is None else "NO")
        lines.append("| " + " | ".join([
            format_value(r["tol"], "g"), r["function"],
            f"{format_value(r['tol_abs'])} {r['unit']}",
            f"{r['terms_kept']} / {r['terms_full']}", f"{r['ops']} ({r['full_ops']})",
            f"{r['ns_median']:.0f} ({r['ns_min']:.0f}-{r['ns_max']:.0f})",
            f"{r['full_ns']:.0f}", format_value(r["bound"]),
            f"{format_value(r['err_max'])} (random {format_value(r['err_random'])}, corners "
            f"{format_value(r['err_corners'])})", format_value(r["ratio_bound"], ".2g"),
            ok]) + " |")
    return "\n".join(lines)


def report_markdown(rows, meta) -> str:
    ws = Workspace.from_dict(meta["workspace"])
    box = "\n".join(f"| q{i + 1} | {ws.lo[i]:.4g} | {ws.hi[i]:.4g} | {ws.qd_max[i]:g} |"
                    for i in range(NJ))
    md = [f"# Pruned PUMA 560 dynamics ({meta['model']})", "",
          f"{meta['machine']}, {meta['cpus']} CPUs; {meta['seconds']} s in all. From "
          f"{meta['from'][:26]}...; C compiled with `cc {' '.join(meta['c_flags'])}`.", "",
          f"**Workspace**: {ws.label or 'box'}", "",
          "| joint | q lo [rad] | q hi [rad] | qd max [rad/s] |", "|---|---|---|---|", box, "",
          "**Valid for the default parameters only** (they are baked into the "
          "coefficients). **Guarantee**: inside the box, for every output element, "
          "|pruned - full| <= certified bound <= tol, for the exact functions (double "
          "parameter values; the bound includes the rounding of the kept coefficients to "
          "doubles, 2^-53 relative each). The measured errors also contain the "
          "floating-point round-off of evaluating both C functions (~1e-14 here), which is "
          "what tol = 0 shows. **Outside the box nothing is claimed.**", "",
          f"**Basis**: {meta['basis_text']}.", "",
          f"**Measured**: max over elements of |pruned C - full C| at {meta['points']} "
          "seeded random points in the box and at every corner ("
          + ", ".join(f"{fn} {n}" for fn, n in meta["corners"].items())
          + "); ns per call: median (fastest-slowest) of 15 batches of "
          f"{meta['reps']} calls cycling through 16 points in the box, timed in C through a "
          "function pointer, the full model in the same run. ops: the generator's count "
          "after CSE (`N operations after CSE` in the C). certified bound: the largest over the "
          "elements of (sum of the dropped terms' bounds + the coefficient-rounding "
          "allowance); measured / bound is shown only where terms were dropped (elsewhere "
          "the bound is the rounding allowance alone and the measured figure is evaluation "
          "round-off).", "",
          report_table(rows), ""]
    if meta["references"]:
        md += ["## Reference models", "",
               "The full model (parameters in the struct) and puma560_folded (the parameter "
               "values folded in by the derivation, g0 and v_s left in the struct), compiled "
               "and timed the same way: how much of the gain is baking in the numbers.", "",
               "| function | puma560 ops | puma560 ns (min-max) | puma560_folded ops | "
               "puma560_folded ns (min-max) | max abs folded - full |", "|---|---|---|---|---|---|"]
        for r in meta["references"]:
            a, b = r["puma560_ns"], r["folded_ns"]
            md.append(f"| {r['function']} | {r['puma560_ops']} | {a[0]:.0f} ({a[1]:.0f}-"
                      f"{a[2]:.0f}) | {r['folded_ops']} | {b[0]:.0f} ({b[1]:.0f}-{b[2]:.0f}) | "
                      f"{r['folded_vs_full']:.2g} |")
        md.append("")
    md += ["## Wall times", "",
           f"- loading the puma560 spec: {meta['spec_load_seconds']} s; compiling the full "
           "model's C (once, cached by spec hash): "
           + (f"{meta['full_compile_seconds']} s" if meta["full_compile_seconds"] else
              "cached"),
           "- exact expansion (this module, Fraction coefficients, the spec's own graph): "
           + ", ".join(f"{fn} {s} s" for fn, s in meta["expand_seconds"].items())]
    if meta["christoffel_equals_spec"] is not None:
        md.append(f"- C qd from the expanded H by the Christoffel symbols: "
                  f"{meta['christoffel_seconds']} s, identical to the spec's expansion: "
                  f"{meta['christoffel_equals_spec']}")
    md.append("- pruning, emitting and compiling per tolerance: " + ", ".join(
        f"{m['tol']:g}: {m['prune_seconds']} s + cc {m['compile_seconds']} s"
        for m in meta["models"]))
    for s in meta["sympy_expand"]:
        if s["finished"]:
            md.append(f"- `sympy.expand` of {s['function']} (locals inlined, Float "
                      f"parameters): {s['expand_seconds']} s, {s['terms']} terms")
        else:
            md.append(f"- `sympy.expand` of {s['function']}: stopped after {s['limit']:g} s "
                      f"with {s['elements_done']} of {s['elements']} elements done"
                      + (f" ({s['expand_seconds']} s for those)" if s['expand_seconds']
                         else "") + ": too slow, not used")
    if meta["terms_by_basis"]:
        md += ["", "## Terms kept by basis", "",
               "Same tolerances and workspace; the raw basis is what sympy.expand gives.", ""]
        bases = meta["terms_by_basis"]
        fns = meta["functions"]
        head = ["tol"] + [f"{k}: {fn}" for k in bases for fn in fns]
        md += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for tol in meta["tolerances"]:
            cells = [f"{tol:g}"] + [str(bases[k].get(str(tol), {}).get(fn, "")) for k in bases
                                    for fn in fns]
            md.append("| " + " | ".join(cells) + " |")
    if meta["trajectory"]:
        md += ["", "## Along a logged trajectory", "",
               "| tol | samples (outside the box) | " + " | ".join(
                   f"{fn} max err / tol" for fn in meta["functions"]) + " | met |",
               "|" + "---|" * (3 + len(meta["functions"]))]
        for t in meta["trajectory"]:
            cells = [f"{t['tol']:g}", f"{t['n_points']} ({t['n_outside']})"]
            for fn in meta["functions"]:
                r = t["functions"][fn]
                cells.append(f"{r['max_abs_error']:.3g} / {r['tol']:.3g}")
            cells.append("yes" if t["ok"] else "NO")
            md.append("| " + " | ".join(cells) + " |")
    md += ["", "![ops, ns per call and measured error against tol](prune.png)", ""]
    return "\n".join(md)


def plot(rows, path: Path, functions, title: str = "") -> Path:
    plt = reports.pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4))
    colours = dict(zip(FUNCTIONS, ("tab:blue", "tab:orange", "tab:green")))
    for fn in functions:
        sel = [r for r in rows if r["function"] == fn]
        if not sel:
            continue
        c = colours.get(fn, None)
        x = np.array([max(r["tol"], TOL_FLOOR) if r["tol"] > 0 else TOL_FLOOR for r in sel])
        o = np.argsort(x)
        x = x[o]
        sel = [sel[k] for k in o]
        axes[0].plot(x, [r["ops"] for r in sel], "o-", color=c, label=fn)
        axes[0].axhline(sel[0]["full_ops"], color=c, ls="--", lw=1)
        axes[1].plot(x, [r["ns_median"] for r in sel], "o-", color=c, label=fn)
        axes[1].axhline(sel[0]["full_ns"], color=c, ls="--", lw=1)
        xa = np.array([r["tol_abs"] if r["tol_abs"] > 0 else TOL_FLOOR for r in sel])
        axes[2].plot(xa, [max(r["err_max"], 1e-18) for r in sel], "o-", color=c,
                     label=f"{fn} measured")
        axes[2].plot(xa, [max(r["bound"], 1e-18) for r in sel], "x:", color=c,
                     label=f"{fn} certified bound")
    lim = [TOL_FLOOR, max(r["tol_abs"] for r in rows) * 2]
    axes[2].plot(lim, lim, "k-", lw=0.8, label="error = tol")
    for ax, ylabel in zip(axes, ("operations after CSE (dashed: full model)",
                                 "ns per call (dashed: full model)",
                                 "max |pruned - full| over the box")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"tol (0 plotted at {TOL_FLOOR:g})" if ax is not axes[2] else
                      f"absolute tol (0 at {TOL_FLOOR:g})")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[2].legend(fontsize=6)
    fig.suptitle(f"{PRUNED_NAME}: {title}", fontsize=9)
    fig.tight_layout()
    return reports.save_figure(fig, path, dpi=110)
