"""The study's report: integrators.md (summary, references, long energy runs, a table per
system), integrators.csv and integrators.json (every row; non-finite figures as empty cells
and null), and the two error-against-cost figures; and :func:`write_report`, which builds,
runs and writes it all."""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from hapgen.codegen.paths import BUILD
from hapgen.codegen.reports import (json_safe, machine, markdown_table, pyplot, save_figure,
                                    write_csv, write_json, write_markdown)

from .build import build
from .results import ORDER_WINDOW, collect
from .settings import (COLOURS, FIELDS, FULL, PLANT, PLANT_FUNCTIONS, PLANT_Q0, PLANT_QD0,
                       QUICK, RESULT_FIELDS, SYSTEMS, TIMING_FIELDS, TOLERANCES, Settings,
                       integrators_of)


def _g(v, fmt=".2g", none="-"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return format(v, fmt)


def _ms(v):
    return _g(None if v is None else v * 1e3, ".3g")


def summary_table(summary) -> str:
    head = ["system", "integrator", "observed order (fit; 2 smallest h)",
            "h for err <= 1e-6 (rhs/s; C ms per sim. s)",
            "h for err <= 1e-3 (rhs/s; C ms per sim. s)",
            "largest stable h (first unstable: why)"]
    rows = []
    for s in summary:
        cells = [s["system"], s["integrator"],
                 f"{_g(s['order'], '.2f')}; {_g(s['order_smallest_steps'], '.2f')}"]
        for tol in TOLERANCES:
            k = f"{tol:g}"
            if s[f"h_{k}"] is None:
                cells.append("none on the grid")
            else:
                est = " est." if s["system"] == PLANT else ""
                cells.append(f"{s[f'h_{k}']:g} ({s[f'rhs_per_s_{k}']:.3g}; "
                             f"{_ms(s[f'c_s_per_s_{k}'])}{est})")
        if s["h_stable"] is None:
            cells.append(f"< {s['h_unstable']:.3g} ({s['unstable_reason']})")
        elif s["stable_capped"]:
            cells.append(f">= {s['h_stable']:.3g} (the cap)")
        else:
            cells.append(f"{s['h_stable']:.3g} ({s['h_unstable']:.3g}: {s['unstable_reason']})")
        rows.append(cells)
    return markdown_table(head, rows)


def reference_table(refs) -> str:
    head = ["system", "h_ref (s)", "reference step h_ref/2 (s)", "ref(h_ref) - ref(h_ref/2)",
            "converged", "energy drift of the reference"]
    return markdown_table(head, ([r["system"], f"{r['h_ref']:.3g}", f"{r['h_used']:.3g}",
                                  _g(r["diff"], ".1e"), "yes" if r["converged"] else "**no**",
                                  _g(r["energy_drift"], ".1e")] for r in refs))


def long_table(long_) -> str:
    if not long_:
        return ""
    ts = [t for t, _ in long_[0]["windows"]]
    rows = []
    for r in long_:
        cells = ([_g(v, ".1e") for _, v in r["windows"]] if r["status"] == "ok"
                 else [r["status"]] + [""] * (len(ts) - 1))
        rows.append([r["integrator"], f"{r['h']:g}", *cells])
    return markdown_table(["integrator", "h (s)", *(f"[0, {t:g} s]" for t in ts)], rows)


def system_table(rows, system) -> str:
    plant_ = system == PLANT
    head = ["integrator", "h (s)", "steps", "err (err_q; err_v)", "rhs evals / sim. s",
            "C ms / sim. s" + (" (est.)" if plant_ else " (C loop)"),
            "Python ms / sim. s" + (" (integrator)" if plant_ else " (ctypes loop)"),
            "energy drift T/2; T"]
    head += ["iterations mean/max"] if plant_ else ["gap (m); A u / max u"]
    lines = []
    for r in rows:
        if r["system"] != system:
            continue
        if r["status"] != "ok":
            err = r["status"]
        elif r["err"] == 0.0:
            err = "0 (the reference's own run)"
        else:
            err = (("<=" if r["at_ref_floor"] else "") + f"{_g(r['err'], '.1e')} "
                   f"({_g(r['err_q'], '.1e')}; {_g(r['err_v'], '.1e')})")
        cells = [r["integrator"], f"{r['h']:g}", str(r["steps"]), err,
                 _g(r["rhs_per_s"], ".3g"), _ms(r["c_s_per_s"]), _ms(r["py_s_per_s"]),
                 f"{_g(r['energy_drift_half'], '.1e')}; {_g(r['energy_drift'], '.1e')}"]
        if plant_:
            cells.append(f"{_g(r['iterations_mean'], '.2f')}/{_g(r['iterations_max'], 'd')}"
                         if r["integrator"] == "implicit_midpoint" else "-")
        else:
            cells.append(f"{_g(r['gap'], '.1e')}; {_g(r['vel_residual'], '.1e')}")
        lines.append(cells)
    return markdown_table(head, lines)


PLOTS = {"rhs_per_s": ("integrators_rhs.png",
                       "right-hand-side evaluations per simulated second"),
         "c_s_per_s": ("integrators_time.png",
                       "C seconds per simulated second (dumbbell: measured C loop of dbh_step; "
                       "PUMA: estimated, calls x bench ns)")}


def plot_grid(rows, systems, key: str, path: Path) -> Path:
    """Error against one cost figure, log-log: one panel per system, one line per
    integrator (one point per step h); dotted: the tolerances 1e-6 and 1e-3."""
    plt = pyplot()
    ncol = min(5, len(systems))
    nrow = math.ceil(len(systems) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.3 * ncol, 2.9 * nrow + 0.6),
                             squeeze=False)
    floor = 1e-17
    for ax, system in zip(axes.flat, systems):
        for integ in integrators_of(system):
            sel = sorted((r for r in rows if r["system"] == system
                          and r["integrator"] == integ and r["status"] == "ok"
                          and math.isfinite(r["err"]) and r["err"] > 0   # 0: the reference
                          and math.isfinite(r[key])),
                         key=lambda r: r["h"])
            if sel:
                ax.plot([r[key] for r in sel], [max(r["err"], floor) for r in sel], "o-",
                        ms=2.5, lw=1, color=COLOURS[integ], label=integ)
        for tol in TOLERANCES:
            ax.axhline(tol, color="grey", ls=":", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.minorticks_off()          # (minor log ticks cost seconds of layout)
        ax.set_title(system + (" (est.)" if system == PLANT and key == "c_s_per_s" else ""),
                     fontsize=8)
        ax.tick_params(labelsize=6)
        ax.grid(True, which="major", alpha=0.3)
    for ax in axes.flat[len(systems):]:
        ax.set_visible(False)
    handles = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.legend(list(handles.values()), list(handles), loc="lower center",
               ncol=len(handles), fontsize=7, frameon=False)
    fig.supxlabel(PLOTS[key][1], fontsize=8, y=0.045)
    fig.supylabel("error of the final state vs reference", fontsize=8)
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.07 + 0.5 / fig.get_figheight(),
                        top=0.95, wspace=0.28, hspace=0.4)
    return save_figure(fig, path, dpi=100)


def _csv_value(v):
    """A CSV cell: non-finite and missing figures empty, the per-function C calls as JSON."""
    v = json_safe(v)
    if isinstance(v, dict):
        return json.dumps(v, sort_keys=True)
    return v


def write_files(data: dict, out_dir: Path, meta: dict) -> Path:
    """integrators.{csv,json,md} and the PNGs of :data:`PLOTS` from :func:`collect`'s
    ``data`` and the run's ``meta`` (keys starting with '_' are not written; '_t0' is the
    perf_counter of the start); return the path of integrators.md."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = data["rows"]
    write_csv(out_dir / "integrators.csv",
              ({k: _csv_value(r[k]) for k in FIELDS} for r in rows), FIELDS)
    doc = {"meta": {k: v for k, v in meta.items() if not k.startswith("_")},
           "summary": data["summary"], "references": data["references"],
           "stability": data["stability"], "long_energy": data["long_energy"],
           "bench_ns": data["bench_ns"],
           "rows": [{k: r[k] for k in FIELDS} for r in rows]}
    write_json(out_dir / "integrators.json", doc)
    systems = list(dict.fromkeys(r["system"] for r in rows))
    for key, (name, _) in PLOTS.items():
        plot_grid(rows, systems, key, out_dir / name)
    s_cfg = meta["settings"]
    bench = ", ".join(f"{k} {v:.0f} ns" for k, v in data["bench_ns"].items()
                      if k in PLANT_FUNCTIONS) or "bench_puma560 not available"
    md = ["# Integrators: speed against error", "",
          f"{meta['machine']}, {meta['cpus']} CPUs, Python {meta['python']}, numpy "
          f"{meta['numpy']}; {meta['tasks']} tasks, {meta['task_seconds']:.0f} s of task "
          f"time, {time.perf_counter() - meta['_t0']:.0f} s wall to this page"
          f"{' (--quick)' if meta['quick'] else ''}.", "",
          f"Dumbbell modes: T = {s_cfg['dumbbell_T']:g} s each, bilateral, drift correction "
          "**off**, drift()'s start (seed 3), g = 0 in free flight and 9.81 m/s^2 in contact; "
          "the hybrid C module's integrators. PUMA 560: T = "
          f"{s_cfg['plant_T']:g} s, zero torque, gravity, friction parameters 0, q0 = "
          f"{list(PLANT_Q0)} rad, qd0 = {list(PLANT_QD0)} rad/s; Python integrators on the "
          "generated forward dynamics (implicit midpoint in canonical (q, p), symplectic).",
          "",
          "**Error**: of the final state against RK4 at a much smaller step (table "
          "*References*): max(err_q, err_v), err_q the max abs error of the positions (m, "
          "rad, quaternion), err_v the max abs speed error / max abs reference speed. "
          "'<=' marks errors within 10x the reference's own convergence (ref(h_ref) - "
          "ref(h_ref/2)). **Energy drift**: max |E - E0| / max T over about "
          f"{s_cfg['samples']} samples, over [0, T/2] and [0, T]. **Gap**: max |gap| of the "
          "touching wheels (drift correction off); the velocity constraints (A u / max u) hold "
          "to round-off by construction, since u is rebuilt from the mode's independent "
          "speeds after every step.", "",
          "**Cost** - rhs evals / sim. s: right-hand-side evaluations per simulated second "
          "(1, 2, 2, 4 per step for the dumbbell's euler, semi-implicit Euler, midpoint, RK4; "
          "1, 1, 2, 4 for the PUMA's; implicit midpoint: its fixed-point iterations, each "
          "forward_dynamics + inertia_dot + inverse_dynamics). C ms / sim. s: dumbbell "
          "**measured**, dbh_step in a C loop (median of 3 repeats of up to "
          f"{s_cfg['c_timed_steps']} steps; includes the module's projection of the speeds, "
          "energy and normalisation per step, so it is not proportional to the evaluations); "
          "PUMA **estimated**, generated-C calls x ns per call of bench_puma560 "
          f"({bench}). "
          "Python ms / sim. s: CPU time of the step loop in Python (median of 3 repeats of "
          f"up to {s_cfg['py_timed_steps']} steps): for the dumbbell Hybrid.step through "
          "ctypes (ctypes marshalling and the Python loop included - several us per step), "
          "for the PUMA the Python integrators (dominated by ctypes and numpy, not by the C). "
          "Timings are CPU time of the measuring thread (CLOCK_THREAD_CPUTIME_ID, "
          "time.thread_time), taken while other tasks ran on the other core; they are kept "
          "apart from the compared figures (JSON meta: result_fields / timing_fields).", "",
          f"**Largest stable step**: largest h at which a run of {s_cfg['stable_T']:g} s "
          "stays finite and keeps the "
          f"energy drift below {s_cfg['stable_energy']:g} of max T (doubling/halving from "
          f"{s_cfg['stable_h0']:g} s, then {s_cfg['bisections']} bisections in log h), h "
          f"capped at {s_cfg['stable_T']:g} s / 5. "
          "Implicit midpoint: fails where its fixed-point iteration stops converging.", "",
          "## Summary", "",
          "Cheapest grid step (fewest rhs evaluations per simulated second) whose error meets "
          "the tolerance (its error is in the tables below); observed order: least-squares "
          "slope of log err on log h over the steps with err in [max(100 ref diff, 1e-10), "
          f"{ORDER_WINDOW:g}], and the slope between the two smallest of them. '-': fewer than "
          "two such steps (errors at the reference's floor: RK4 in the slow modes).", "",
          summary_table(data["summary"]), "",
          "Notes: in free flight (free, rigid, locked; g = 0) the energy is kinetic only and "
          "the C semi-implicit Euler updates the speeds exactly as explicit Euler does, so "
          "their energy drifts are the same. The one-wheel modes (drift()'s starts) tip the "
          "axle through near-vertical, where the contact point runs round the rim "
          "(curvature ~ R / |cos beta|): their errors approach the asymptotic orders only at "
          "the smallest steps, and their stable steps are a few ms.", "",
          "## Error against cost", "",
          "One panel per system, one line per integrator, one point per step.", "",
          f"![error against rhs evaluations per simulated second]({PLOTS['rhs_per_s'][0]})",
          "", f"![error against C time per simulated second]({PLOTS['c_s_per_s'][0]})", "",
          "## References", "",
          reference_table(data["references"]), ""]
    if data["long_energy"]:
        md += ["## PUMA 560: energy over long runs", "",
               f"Runs of {s_cfg['long_T']:g} s (the arm swings freely, zero friction): "
               "max |E - E0| / max T over growing windows. A bounded error stays about "
               "constant; a secular drift doubles with the window.", "",
               long_table(data["long_energy"]), ""]
    for s in systems:
        md += [f"## {s}", "", system_table(rows, s), ""]
    return write_markdown(out_dir / "integrators.md", md)


def write_report(out_dir, build_dir: Path = BUILD, quick: bool = False, scheduler=None,
                 workers=None, systems=None, settings: Settings | None = None,
                 log=print) -> Path:
    """Build, run every (system, integrator, step) and write integrators.md, .csv, .json
    and one PNG per system into ``out_dir``; return the path of integrators.md."""
    t0 = time.perf_counter()
    s_cfg = settings or (QUICK if quick else FULL)
    systems = list(systems or SYSTEMS)
    build(build_dir, log)
    data = collect(s_cfg, systems, build_dir, scheduler, workers, log=log)
    meta = {"settings": asdict(s_cfg), "quick": quick, "systems": systems,
            "result_fields": RESULT_FIELDS, "timing_fields": TIMING_FIELDS,
            **machine(), "numpy": np.__version__,
            "scheduler": scheduler or "local processes", "tasks": data["tasks"],
            "task_seconds": round(data["task_seconds"], 1),
            "plant": {"q0": PLANT_Q0, "qd0": PLANT_QD0, "friction": "all B and Tc = 0"},
            "final_state": {"dumbbell": "pos(3) quat(4) phi(2) u(8)", "plant": "q(6) qd(6)"}}
    meta["seconds"] = round(time.perf_counter() - t0, 1)
    path = write_files(data, out_dir, {**meta, "_t0": t0})
    meta["seconds"] = round(time.perf_counter() - t0, 1)
    # the wall time including the files
    doc = json.loads((Path(out_dir) / "integrators.json").read_text())
    doc["meta"]["seconds"] = meta["seconds"]
    write_json(Path(out_dir) / "integrators.json", doc)
    log(f"wrote {path} (+ integrators.csv, integrators.json, {len(PLOTS)} PNG) in "
        f"{meta['seconds']:.1f} s")
    return path
