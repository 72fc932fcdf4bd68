"""The real-time figures of a ``hapgen run SCENE --realtime``: what a real-time engineer
looks at, from the executable's per-tick timing log (``timing.csv``: period, lateness
against the deadline, read-to-write latency, CPU time, sample age; seconds).

Period jitter (|period - nominal|) as a histogram with p50/p99/max, overruns (deadlines
missed outright), read-to-write latency (wake-up to torques sent), the control thread's
CPU time per tick, and what the system granted (mlockall, SCHED_FIFO) - beside the
machine and its load, since a figure taken on a busy machine is pessimistic.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from hapgen.codegen import reports

PLOT_FILE = "realtime.png"
TIMING_FILE = "timing.csv"


def read_timing(path) -> dict[str, np.ndarray]:
    """The columns of timing.csv by name without the unit: tick, period, late, latency,
    cpu, sample_age (s)."""
    with open(path) as fh:
        names = [h.split("[")[0] for h in fh.readline().strip().split(",")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(names)}


def _stats(x: np.ndarray) -> dict:
    x = x[np.isfinite(x)]
    if not x.size:
        return {"p50": None, "p99": None, "max": None}
    return {"p50": float(np.percentile(x, 50)), "p99": float(np.percentile(x, 99)),
            "max": float(x.max())}


def load_average() -> str | None:
    """/proc/loadavg's first three fields (1, 5, 15 min), or None off Linux."""
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return None


def summarize(timing_path, result: dict) -> dict:
    """The real-time section of summary.json: percentiles recomputed from the timing log
    (numpy's, independent of the executable's), the counts the executable reports, the
    grants, the machine and its load average at the end of the run."""
    rt = dict(result.get("realtime") or {})
    t = read_timing(timing_path)
    nominal = 1.0 / rt["rate_hz"] if rt.get("rate_hz") else float(np.median(t["period"]))
    return {
        "rate_hz": rt.get("rate_hz"),
        "ticks": int(t["period"].size),
        "overruns": rt.get("overruns"),
        "missed_samples": rt.get("missed_samples"),
        "lost_samples": rt.get("lost_samples"),
        "log_rows_dropped": rt.get("log_rows_dropped"),
        "allocations_after_startup": rt.get("allocations"),
        "jitter_s": _stats(np.abs(t["period"] - nominal)),
        "period_s": _stats(t["period"]),
        "latency_s": _stats(t["latency"]),
        "cpu_s": _stats(t["cpu"]),
        "sample_age_s": _stats(t["sample_age"]),
        "mlock": rt.get("mlock"),
        "sched": rt.get("sched"),
        "load_average": load_average(),
        **reports.machine(),
        "executable": rt,           # the executable's own figures (nth_element percentiles)
    }


def _us(v) -> str:
    return "n/a" if v is None else f"{v * 1e6:.1f}"


def markdown(s: dict) -> str:
    """The real-time section of summary.md."""
    rows = [(name, _us(s[key]["p50"]), _us(s[key]["p99"]), _us(s[key]["max"]))
            for name, key in (("period jitter, deviation from 1/rate", "jitter_s"),
                              ("read-to-write latency", "latency_s"),
                              ("CPU time per tick", "cpu_s"),
                              ("sample age at wake-up", "sample_age_s"))]
    return "\n".join([
        f"## Real time: {s['rate_hz']:g} Hz on the wall clock", "",
        reports.markdown_table(["per tick", "p50 [us]", "p99 [us]", "max [us]"], rows,
                               "lrrr"), "",
        f"- ticks {s['ticks']}, overruns (deadlines missed) {s['overruns']}, samples missed "
        f"(held) {s['missed_samples']}, lost {s['lost_samples']}, log rows dropped "
        f"{s['log_rows_dropped']}",
        f"- allocations in the control thread after start-up: {s['allocations_after_startup']}",
        f"- mlockall: {s['mlock']}; scheduling: {s['sched']}",
        f"- machine: {s['machine']}, {s['cpus']} CPUs; load average {s['load_average']} "
        "(a busy machine makes these figures pessimistic)", ""])


def write_plot(timing_path, summary: dict, out_dir, title: str = "") -> Path:
    """realtime.png: jitter histogram (log counts) with p50/p99/max, the period against
    time, latency and CPU histograms."""
    plt = reports.pyplot()
    t = read_timing(timing_path)
    nominal = 1.0 / summary["rate_hz"]
    jitter = np.abs(t["period"] - nominal) * 1e6
    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    ax[0, 0].hist(jitter, bins=80, log=True, color="C0")
    for key, style in (("p50", ":"), ("p99", "--"), ("max", "-")):
        v = summary["jitter_s"][key]
        if v is not None:
            ax[0, 0].axvline(v * 1e6, color="k", ls=style, label=f"{key} {v * 1e6:.1f} us")
    ax[0, 0].set(xlabel="period jitter |T - T0| [us]", ylabel="ticks",
                 title=f"period jitter at {summary['rate_hz']:g} Hz")
    ax[0, 0].legend()
    ax[0, 1].plot(t["tick"] * nominal, t["period"] * 1e3, lw=0.5)
    ax[0, 1].set(xlabel="schedule time [s]", ylabel="period [ms]",
                 title=f"period; overruns {summary['overruns']}")
    ax[1, 0].hist(t["latency"] * 1e6, bins=80, log=True, color="C1")
    ax[1, 0].set(xlabel="read-to-write latency [us]", ylabel="ticks")
    ax[1, 1].hist(t["cpu"] * 1e6, bins=80, log=True, color="C2")
    ax[1, 1].set(xlabel="CPU time per tick [us]", ylabel="ticks")
    fig.suptitle(f"{title}: real time ({summary['sched']}; load {summary['load_average']})",
                 fontsize=9)
    fig.tight_layout()
    return reports.save_figure(fig, Path(out_dir) / PLOT_FILE)
