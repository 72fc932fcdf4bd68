"""The speed-against-error report of the rows :mod:`hapgen.codegen.bench.measure` measures:
report.md (a summary per model and backend, a table per model, the peers), bench.csv and
bench.json (every row; non-finite figures as empty cells and null) and one PNG per model
(ns per call against worst relative error).

    python3 -m hapgen.codegen.bench.report --out out/bench --model torus --points 10
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from hapgen.codegen.bench.measure import BACKENDS, TIMING, build, measure_model
from hapgen.codegen.bench.peers_bench import peers_table
from hapgen.codegen.paths import BUILD
from hapgen.codegen.reports import (machine, markdown_table, pyplot, save_figure, write_csv,
                                    write_json, write_markdown)

# Re-exported: what callers of the single module this was (tests/test_bench_report.py,
# scripts) use from the measurement.
from hapgen.codegen.bench.measure import Mpmath50, Rnea, build_rnea, rel_error  # noqa: F401

COLOURS = {"our C": "tab:blue", "CasADi C": "tab:orange", "CasADi VM": "tab:green",
           "numpy": "tab:red", "RNEA (C)": "tab:purple", "SX peer (C)": "tab:brown",
           "Pinocchio C++": "tab:olive"}
ERR_FLOOR = 1e-18                             # where exact (zero) errors are plotted


# -- the report --------------------------------------------------------------------------

def _fmt_ns(r):
    if not math.isfinite(r["ns_median"]):
        return "-"
    return f"{r['ns_median']:.4g} ({r['ns_min']:.3g}-{r['ns_max']:.3g})"


def _fmt_err(e):
    return "-" if e is None or not math.isfinite(e) else f"{e:.1e}"


def summarise(rows: list[dict]) -> list[dict]:
    """Per model and backend: functions, median ns over functions, geometric mean of
    ns / ns(our C) over the functions both timed, worst error."""
    out = []
    ours = {(r["model"], r["function"]): r["ns_median"] for r in rows if r["backend"] == "our C"}
    for model in dict.fromkeys(r["model"] for r in rows):
        for backend in BACKENDS:
            sel = [r for r in rows if r["model"] == model and r["backend"] == backend]
            if not sel:
                continue
            ns = [r["ns_median"] for r in sel if math.isfinite(r["ns_median"])]
            ratios = [r["ns_median"] / ours[(model, r["function"])] for r in sel
                      if math.isfinite(r["ns_median"])
                      and math.isfinite(ours.get((model, r["function"]), math.nan))]
            errs = [r["worst_rel_err"] for r in sel if math.isfinite(r["worst_rel_err"])]
            out.append({"model": model, "backend": backend, "functions": len(sel),
                        "median_ns": float(np.median(ns)) if ns else math.nan,
                        "geomean_ratio_vs_our_C": (float(np.exp(np.mean(np.log(ratios))))
                                                   if ratios else math.nan),
                        "worst_rel_err": max(errs) if errs else math.nan})
    return out


def summary_table(summary: list[dict]) -> str:
    head = ["model", "backend", "functions", "median ns/call over functions",
            "geo. mean time / our C", "worst rel. error"]
    return markdown_table(head, ([s["model"], s["backend"], s["functions"],
                                  f"{s['median_ns']:.4g}", f"{s['geomean_ratio_vs_our_C']:.3g}",
                                  _fmt_err(s["worst_rel_err"])] for s in summary))


def _model_table(rows, model) -> str:
    sel = [r for r in rows if r["model"] == model]
    backends = [b for b in BACKENDS if any(r["backend"] == b for r in sel)]
    head = ["function"] + [f"{b} {c}" for b in backends for c in ("ns (min-max)", "err")]
    head += ["ours ops", "CasADi instr.", "points (skipped)"]
    lines = []
    for fname in dict.fromkeys(r["function"] for r in sel):
        by = {r["backend"]: r for r in sel if r["function"] == fname}
        cells = [fname]
        for b in backends:
            r = by.get(b)
            cells += [_fmt_ns(r), _fmt_err(r["worst_rel_err"])] if r else ["", ""]
        first = by["our C"]
        cells += [str(first["ops"] or "-"), str(by["CasADi C"]["ops"]),
                  f"{first['err_points']} ({first['skipped_points']})"]
        lines.append(cells)
    notes = sorted({f"{r['function']} ({r['backend']}): {r['note']}" for r in sel if r["note"]}
                   | {f"{r['function']} ({r['backend']}): {r['refused_points']} point(s) "
                      f"refused by its guards" for r in sel if r["refused_points"]})
    return "\n".join([markdown_table(head, lines)]
                     + ([""] + [f"- {n}" for n in notes] if notes else []))


def plot_model(rows, model, path: Path) -> Path:
    """ns/call (with the batch spread) against worst relative error, log-log."""
    plt = pyplot()
    sel = [r for r in rows if r["model"] == model and math.isfinite(r["ns_median"])]
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    for b in BACKENDS:
        pts = [r for r in sel if r["backend"] == b and math.isfinite(r["worst_rel_err"])]
        if not pts:
            continue
        x = np.array([max(r["worst_rel_err"], ERR_FLOOR) for r in pts])
        y = np.array([r["ns_median"] for r in pts])
        yerr = np.array([[r["ns_median"] - r["ns_min"] for r in pts],
                         [r["ns_max"] - r["ns_median"] for r in pts]])
        ax.errorbar(x, y, yerr=yerr, fmt="o", ms=4, capsize=2, color=COLOURS[b], label=b,
                    alpha=0.85)
        if len({r["function"] for r in sel}) <= 16:
            for r, xi, yi in zip(pts, x, y):
                ax.annotate(r["function"], (xi, yi), fontsize=5, alpha=0.7,
                            xytext=(3, 2), textcoords="offset points")
    ax.axvline(np.finfo(float).eps, color="grey", ls=":", lw=1)
    ax.text(np.finfo(float).eps, ax.get_ylim()[0], " eps", color="grey", fontsize=7,
            va="bottom")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"worst relative error vs 50-digit mpmath (0 plotted at {ERR_FLOOR:g})")
    ax.set_ylabel("ns per call (median; bars: fastest-slowest batch)")
    ax.set_title(f"{model}: speed against error, one point per function")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=120)


FIELDS = ["model", "function", "backend", "ns_median", "ns_min", "ns_max", "n_timed",
          "worst_rel_err", "err_points", "skipped_points", "refused_points", "ops", "note"]


def write_report(out_dir, models=None, reps: int = 2000, points: int = 20,
                 build_dir: Path = BUILD, seed: int = 0, batch: int = 256, batches: int = 7,
                 digits: int = 50, log=print) -> Path:
    """Measure ``models`` (default: all) and write report.md, bench.csv, bench.json and one
    <model>.png per model into ``out_dir``; return the path of report.md.

    reps: calls per batch of the C benchmarks (15 batches); points: seeded random points
    per function for the error; batch, batches: points per batch and batches of the
    CasADi VM and numpy timings; digits: of the mpmath reference."""
    from hapgen.codegen import models as registry

    t0 = time.perf_counter()
    models = list(models or sorted(registry.MODELS))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    build(build_dir, models)
    rows = []
    for m in models:
        rows += measure_model(m, build_dir, reps, points, batch, batches, seed, digits, log)
    summary = summarise(rows)
    for m in models:
        plot_model(rows, m, out_dir / f"{m}.png")

    write_csv(out_dir / "bench.csv", rows, FIELDS)
    import casadi
    meta = {"models": models, "reps": reps, "points": points, "batch": batch,
            "batches": batches, "seed": seed, "digits": digits,
            "error": "max over outputs and points of max|y - y_ref| / max(max|y_ref|, 1e-300)",
            "timing": TIMING, **machine(), "numpy": np.__version__,
            "casadi": casadi.__version__, "seconds": round(time.perf_counter() - t0, 1)}
    write_json(out_dir / "bench.json", {"meta": meta, "summary": summary, "rows": rows})

    md = [f"# Speed against error ({', '.join(models)})", "",
          f"{meta['machine']}, {meta['cpus']} CPUs; Python {meta['python']}, numpy "
          f"{meta['numpy']}, CasADi {meta['casadi']}; {meta['seconds']} s.", "",
          "**Error**: at seeded random points in each function's domain (default "
          "parameters), for each output y: max|y - y_ref| / max(max|y_ref|, 1e-300); the worst "
          f"over outputs and points. y_ref: the spec evaluated by mpmath at {digits} digits "
          "from the exact double inputs. Points a guard of the reference refuses are skipped "
          "(counted as 'skipped').", "",
          "**Timing** (ns per call; median, fastest and slowest batch):", ""]
    md += [f"- {b}: {t}" for b, t in TIMING.items()]
    md += ["", f"REPS = {reps}, N = up to {batch} points per batch, {batches} batches. "
           "The C figures time repeated calls on one input (warm caches); the batched "
           "figures amortise one Python call over N points, which the C figures do not need.",
           "", "## Summary", "", "Time ratio: geometric mean over the functions of ns / ns "
           "of our C (> 1: slower than our C); RNEA (C) and the peers over their functions "
           "only (inverse dynamics, H, g, C qd, forward dynamics).", "",
           summary_table(summary), ""]
    for m in models:
        md += [f"## {m}", "", f"![{m}: ns/call against worst relative error]({m}.png)", "",
               _model_table(rows, m), ""]
        table = peers_table(rows, m)
        if table:
            md += [f"### {m}: peers", "", "Our C against the peers on the same functions "
                   "and points; 'ours ns (same run)' is our C timed in the SX peer's harness, "
                   "interleaved with it, and both ratios use it (> 1: the peer is faster); "
                   "'fastest batches': the same ratios of the fastest of the 15 batches, the "
                   "figure least disturbed by other load on the machine. "
                   "Ops: sympy count_ops of our C; arithmetic SX instructions of the peer.",
                   "", table, ""]
    path = write_markdown(out_dir / "report.md", md)
    log(f"wrote {path} (+ bench.csv, bench.json, {len(models)} PNG) in "
        f"{time.perf_counter() - t0:.1f} s")
    return path


def main(argv=None) -> int:
    from hapgen.codegen import models as registry

    p = argparse.ArgumentParser(prog="bench_report", description="ns/call against worst "
                                "relative error of every function on every backend")
    p.add_argument("--out", default="out/bench", help="output directory (default out/bench)")
    p.add_argument("--model", action="append", choices=sorted(registry.MODELS),
                   help="only this model (repeatable); default: all")
    p.add_argument("--reps", type=int, default=2000,
                   help="calls per batch of the C benchmarks (default 2000)")
    p.add_argument("--points", type=int, default=20,
                   help="random points per function for the error (default 20)")
    p.add_argument("--build-dir", type=Path, default=BUILD,
                   help=f"CMake build directory (default {BUILD})")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    path = write_report(args.out, args.model, args.reps, args.points, args.build_dir, args.seed)
    print(summary_table(summarise(read_rows(path.parent / "bench.json"))))
    return 0


def read_rows(path: Path) -> list[dict]:
    """The rows of a bench.json, missing figures as NaN."""
    rows = json.loads(Path(path).read_text())["rows"]
    return [{k: (math.nan if v is None and k in ("ns_median", "ns_min", "ns_max",
                                                  "worst_rel_err") else v)
             for k, v in r.items()} for r in rows]


if __name__ == "__main__":
    sys.exit(main())
