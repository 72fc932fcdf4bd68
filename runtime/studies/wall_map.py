"""Stability map of a sampled-data virtual wall: the largest stable stiffness K_max
against the sample rate and the virtual damping (Colgate & Schenkel, "Passivity of a class
of sampled-data systems: application to haptic interfaces", 1997; the thesis' walls run
at 1 kHz).

Model, SI units throughout:

* the device: one degree of freedom, mass ``m`` [kg], physical viscous damping ``b``
  [N s/m]; optionally held by a hand, a spring-damper ``k_h`` [N/m], ``b_h`` [N s/m]
  from the handle to a hand kept still at the wall surface x = 0;
* every sample period ``T`` [s] the controller reads the position x_k [m] (optionally
  rounded to a multiple of ``quantum`` [m], an encoder count), estimates the velocity by
  the backward difference v_est = (x_k - x_{k-1}) / T and commands
  F_k = -K x_k - B v_est [N] while x_k > 0 (penetration; ``wall="bilateral"``: always),
  else 0.  The force is held constant until the next sample (zero-order hold), with no
  further delay;
* between samples the plant is integrated exactly: the closed-form solution of the
  mass-damper under a constant force (matrix exponential when a hand spring is present).

Stability criterion (crisp, by simulation).  With the energy
E_k = 1/2 m v_k^2 + 1/2 K max(x_k, 0)^2 + 1/2 k_h x_k^2 at sample k (the wall term is
1/2 K x_k^2 for a bilateral wall), a run is *stable* iff its energy ratio r <= 1:

* free device, unilateral wall (the map's default): the device starts just outside the
  wall, moving in at ``v0`` [m/s], and the run ends at the first sample at which the
  wall is off again (the exit); r = E_exit / E_0: the bounce may not give back more
  energy than was brought in (coefficient of restitution <= 1).  A run still inside
  after ``periods`` x 3 undamped contact periods ends there (a slow, overdamped exit);
* otherwise (bilateral wall, or a hand spring that brings the device back): the run
  lasts 3 windows of ``periods`` oscillation periods each and r = (max of E over the
  last window) / (max of E over the first window): the energy envelope may not grow.
  Taking maxima over whole periods removes the energy's ripple within a period, so the
  verdict follows the sign of the decay rate and, for the bilateral wall, K_max meets
  the eigenvalue boundary of the linear loop closely.

The entry phase matters for a unilateral wall, so a K is stable only if the runs from
``n_phases`` entry phases (wall crossing at j/n_phases of a period after a sample) are
all stable.  Without quantisation the verdict does not depend on ``v0`` (the loop is
positively homogeneous).  :func:`k_max` bisects on log K for the largest stable K; it
assumes one stable interval (0, K_max), as for every case computed here.

Independent references: :func:`passive_k` (Colgate-Schenkel: passive iff
b > K T / 2 + |B|, so K_passive = 2 (b - |B|) / T, sufficient for stability) and
:func:`bilateral_k` (spectral radius of the linear bilateral loop).

``python3 -m hapgen.runtime.studies.wall_map --out DIR`` writes wall_map.{csv,json,md,png}; the cells
of the grid run through :func:`hapgen.runtime.studies.sweeps.run_tasks` (``--scheduler`` for Dask).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from hapgen.codegen.reports import (markdown_table, save_figure, write_csv, write_json,
                                    write_markdown)
from hapgen.runtime.studies import sweeps

RATES_HZ = (250, 500, 1000, 2000, 5000)
DAMPINGS = (0.0, 5.0, 10.0, 20.0, 50.0)   # N s/m, virtual damping B
MASS = 2.0        # kg, effective mass of the PUMA handle along one axis
DAMPING = 2.0     # N s/m, physical viscous damping of that axis
V0 = 0.1          # m/s, entry speed
K_RANGE = (1.0, 1e9)   # N/m, bisection bracket
RTOL = 1e-3       # relative width of the final K bracket
PERIODS = 4       # oscillation periods per window
N_PHASES = 8
MAX_SAMPLES = 200_000   # per run: caps the horizon of very soft walls at high rates
BLOWUP = 1e6      # energy growth factor that ends a run early: clearly unstable
FILES = ("wall_map.csv", "wall_map.json", "wall_map.md", "wall_map.png")
CRITERION = ("stable iff the energy ratio r <= 1 for every entry phase, with "
             "E = m v^2/2 + K max(x,0)^2/2 + k_h x^2/2 at the samples; free device on a "
             "unilateral wall: r = E at the exit sample / E at entry (one bounce); "
             "otherwise: r = max E over the last of 3 windows / max E over the first, "
             "each window params.periods oscillation periods long")
CSV_COLUMNS = ("rate_Hz", "T_s", "B_Ns_per_m", "K_max_N_per_m", "K_unstable_N_per_m",
               "K_passive_N_per_m", "K_bilateral_N_per_m")


# -- plant -------------------------------------------------------------------------

def _g1(u: float) -> float:
    """(1 - e^-u) / u without cancellation."""
    return 1.0 - u / 2 + u * u / 6 - u ** 3 / 24 if abs(u) < 1e-4 else -math.expm1(-u) / u


def _g2(u: float) -> float:
    """(u - 1 + e^-u) / u^2 without cancellation (series below u = 0.01)."""
    if abs(u) < 1e-2:
        return 0.5 - u / 6 + u * u / 24 - u ** 3 / 120 + u ** 4 / 720 - u ** 5 / 5040
    return (u + math.expm1(-u)) / (u * u)


def _expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a 20-term Taylor series (small,
    well-scaled matrices; numpy has no expm and scipy is not a dependency)."""
    norm = np.abs(a).sum(axis=1).max()
    s = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0 else 0
    a = a / 2.0 ** s
    term = np.eye(len(a))
    out = term.copy()
    for n in range(1, 21):
        term = term @ a / n
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def plant(m: float, b: float, T: float, k_h: float = 0.0, b_h: float = 0.0):
    """Exact zero-order-hold discretisation of m x'' + (b + b_h) x' + k_h x = F:
    ``(Phi, Gamma)`` with [x, v]_{k+1} = Phi [x, v]_k + Gamma F_k (m, s, N)."""
    c = b + b_h
    if k_h == 0.0:
        u = c * T / m
        phi = np.array([[1.0, T * _g1(u)], [0.0, math.exp(-u)]])
        gamma = np.array([T * T / m * _g2(u), T / m * _g1(u)])
        return phi, gamma
    aug = np.zeros((3, 3))
    aug[0, 1] = 1.0
    aug[1, 0], aug[1, 1], aug[1, 2] = -k_h / m, -c / m, 1.0 / m
    e = _expm(aug * T)
    return e[:2, :2], e[:2, 2]


# -- one run -----------------------------------------------------------------------

def energy_ratio(K: float, B: float, T: float, *, m: float = MASS, b: float = DAMPING,
                 wall: str = "unilateral", k_h: float = 0.0, b_h: float = 0.0,
                 v0: float = V0, phase: float = 0.0, quantum: float = 0.0,
                 periods: int = PERIODS) -> float:
    """The energy ratio r of one run (module docstring; stable iff r <= 1) for wall
    stiffness K [N/m], virtual damping B [N s/m] and sample period T [s], the device
    crossing x = 0 at ``phase`` x T after the first sample."""
    if wall not in ("unilateral", "bilateral"):
        raise ValueError(f"wall must be 'unilateral' or 'bilateral', got {wall!r}")
    if not (K > 0 and T > 0 and m > 0):
        raise ValueError(f"K, T and m must be > 0, got K={K}, T={T}, m={m}")
    bilateral = wall == "bilateral"
    phi, gamma = plant(m, b, T, k_h, b_h)
    (p11, p12), (p21, p22) = phi
    g1, g2 = gamma
    free = not bilateral and k_h == 0.0     # leaves the wall for good after one bounce
    if bilateral:
        period = 2 * math.pi * math.sqrt(m / (K + k_h))
    elif k_h > 0.0:
        period = math.pi * (math.sqrt(m / (K + k_h)) + math.sqrt(m / k_h))
    else:
        period = 2 * math.pi * math.sqrt(m / K)
    window = max(8, min(math.ceil(periods * period / T), MAX_SAMPLES // 3))
    n = 3 * window

    def measure(x):
        return quantum * round(x / quantum) if quantum > 0 else x

    x, v = -phase * v0 * T, v0
    xq_prev = measure(x - v0 * T)   # history as if it had been moving at v0 all along
    energies = []
    entered = False
    e0 = None
    for k in range(n):
        xq = measure(x)
        on = bilateral or xq > 0.0
        force = -K * xq - B * (xq - xq_prev) / T if on else 0.0
        xq_prev = xq
        pen = x if (bilateral or x > 0.0) else 0.0
        e = 0.5 * m * v * v + 0.5 * K * pen * pen + 0.5 * k_h * x * x
        if e0 is None:
            e0 = e
        if not math.isfinite(e) or e > BLOWUP * e0:
            return math.inf
        if free:
            if on:
                entered = True
            elif entered:
                return e / e0                   # the exit sample: wall off again
        energies.append(e)
        x, v = p11 * x + p12 * v + g1 * force, p21 * x + p22 * v + g2 * force
    if free:
        return energies[-1] / e0                 # still inside: how much is left
    return max(energies[-window:]) / max(energies[:window])


def is_stable(K: float, B: float, T: float, *, n_phases: int = N_PHASES, **kw) -> bool:
    """Every entry phase j / n_phases, j = 0..n_phases-1, gives r <= 1 (a bilateral
    loop without quantisation does not depend on the phase: one run)."""
    phases = [0.0] if kw.get("wall") == "bilateral" and not kw.get("quantum") else \
        [j / n_phases for j in range(n_phases)]
    return all(energy_ratio(K, B, T, phase=p, **kw) <= 1.0 for p in phases)


def k_max(T: float, B: float, *, k_range=K_RANGE, rtol: float = RTOL, **kw) -> tuple:
    """``(K_stable, K_unstable)`` [N/m]: the final bisection bracket on log K, the largest
    stiffness found stable and the smallest found unstable.  ``(0, k_lo)`` if even the
    lower end of ``k_range`` is unstable, ``(k_hi, inf)`` if its upper end is stable."""
    lo, hi = map(float, k_range)
    lo0, hi0 = lo, hi
    while hi / lo > 1.0 + rtol:
        mid = math.sqrt(lo * hi)
        if is_stable(mid, B, T, **kw):
            lo = mid
        else:
            hi = mid
    # The ends of k_range are assumed stable / unstable; check them only if the
    # bisection never moved off them (the soft end is the slowest run to simulate).
    if lo == lo0 and not is_stable(lo, B, T, **kw):
        return 0.0, lo
    if hi == hi0 and is_stable(hi, B, T, **kw):
        return hi, math.inf
    return lo, hi


# -- references --------------------------------------------------------------------

def passive_k(T: float, B: float, b: float = DAMPING) -> float:
    """Colgate-Schenkel: the wall is passive iff b > K T / 2 + |B|, so the largest
    passive stiffness is 2 (b - |B|) / T [N/m]; NaN where no K > 0 is passive."""
    return 2.0 * (b - abs(B)) / T if b > abs(B) else math.nan


def bilateral_k(T: float, B: float, m: float = MASS, b: float = DAMPING,
                k_range=K_RANGE, rtol: float = 1e-9) -> float:
    """Largest K [N/m] at which the linear bilateral loop (state x_k, v_k, x_{k-1}) has
    spectral radius < 1, by bisection on log K; NaN if unstable at the lower end."""
    phi, gamma = plant(m, b, T)

    def radius(K):
        fb = np.array([-K - B / T, 0.0, B / T])          # F_k = fb . state
        a = np.zeros((3, 3))
        a[:2, :2] = phi
        a[:2, :] += np.outer(gamma, fb)
        a[2, 0] = 1.0
        return np.abs(np.linalg.eigvals(a)).max()

    lo, hi = map(float, k_range)
    if radius(lo) >= 1.0:
        return math.nan
    if radius(hi) < 1.0:
        return hi
    while hi / lo > 1.0 + rtol:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if radius(mid) < 1.0 else (lo, mid)
    return lo


# -- the map -----------------------------------------------------------------------

def cell_task(task: dict) -> dict:
    """One (rate, B) cell of the map: a row of wall_map.csv.  Deterministic (no random
    draws), so it needs no seed."""
    T = 1.0 / task["rate_Hz"]
    B, m, b = task["B"], task["mass"], task["damping"]
    kw = {k: task[k] for k in ("wall", "k_h", "b_h", "v0", "quantum", "n_phases")}
    k_stable, k_unstable = k_max(T, B, m=m, b=b, rtol=task.get("rtol", RTOL), **kw)
    return {"rate_Hz": task["rate_Hz"], "T_s": T, "B_Ns_per_m": B,
            "K_max_N_per_m": k_stable, "K_unstable_N_per_m": k_unstable,
            "K_passive_N_per_m": passive_k(T, B, b),
            "K_bilateral_N_per_m": bilateral_k(T, B, m, b)}


def compute_map(rates_hz=RATES_HZ, dampings=DAMPINGS, *, mass: float = MASS,
                damping: float = DAMPING, wall: str = "unilateral", k_h: float = 0.0,
                b_h: float = 0.0, v0: float = V0, quantum: float = 0.0,
                n_phases: int = N_PHASES, rtol: float = RTOL,
                scheduler: str | None = None, workers: int | None = None) -> list[dict]:
    """The rows of the map, B-major, one :func:`cell_task` per (rate, B) cell."""
    tasks = [{"rate_Hz": float(r), "B": float(B), "mass": mass, "damping": damping,
              "wall": wall, "k_h": k_h, "b_h": b_h, "v0": v0, "quantum": quantum,
              "n_phases": n_phases, "rtol": rtol}
             for B in dampings for r in rates_hz]
    return sweeps.run_tasks(cell_task, tasks, scheduler=scheduler, workers=workers)


def _fmt(k: float) -> str:
    if math.isnan(k):
        return "—"
    if math.isinf(k):
        return "∞"
    k3 = float(f"{k:.3g}")     # 3 significant digits, printed without an exponent
    return f"{k3:,.0f}" if k3 >= 100 else f"{k3:g}"


def markdown(rows: list[dict], params: dict) -> str:
    rates = sorted({r["rate_Hz"] for r in rows})
    dampings = sorted({r["B_Ns_per_m"] for r in rows})
    cell = {(r["B_Ns_per_m"], r["rate_Hz"]): r for r in rows}
    hand = (f"hand k_h = {params['k_h']:g} N/m, b_h = {params['b_h']:g} N s/m"
            if params["k_h"] or params["b_h"] else "free device (no hand)")
    k_max = markdown_table(["B [N s/m]", *(f"{r:g} Hz" for r in rates)],
                           ([f"{B:g}", *(_fmt(cell[B, r]["K_max_N_per_m"]) for r in rates)]
                            for B in dampings))
    bounds = markdown_table(["B [N s/m]", "rate [Hz]", "K_max", "K_passive", "K_bilateral"],
                            ([f"{B:g}", f"{r:g}", _fmt(cell[B, r]["K_max_N_per_m"]),
                              _fmt(cell[B, r]["K_passive_N_per_m"]),
                              _fmt(cell[B, r]["K_bilateral_N_per_m"])]
                             for B in dampings for r in rates))
    lines = [f"K_max [N/m] of a {params['wall']} virtual wall, m = {params['mass']:g} kg, "
             f"b = {params['damping']:g} N s/m, {hand}, quantum = {params['quantum']:g} m",
             "", k_max,
             "", "K_passive = 2 (b - |B|)/T (Colgate-Schenkel, where B < b) and "
             "K_bilateral (eigenvalues of the linear bilateral loop) for comparison:", "",
             bounds]
    return "\n".join(lines) + "\n"


def _plot(rows: list[dict], params: dict, path: Path) -> None:
    from matplotlib.figure import Figure   # no pyplot: no GUI backend, no global state

    rates = sorted({r["rate_Hz"] for r in rows})
    dampings = sorted({r["B_Ns_per_m"] for r in rows})
    cell = {(r["B_Ns_per_m"], r["rate_Hz"]): r for r in rows}
    fig = Figure(figsize=(7.5, 5.0))
    ax = fig.add_subplot()
    for i, B in enumerate(dampings):
        color = f"C{i % 10}"
        k = [cell[B, r]["K_max_N_per_m"] for r in rates]
        ax.plot(rates, [v if v > 0 else np.nan for v in k], "o-", color=color,
                label=f"B = {B:g} N s/m")
        kp = [cell[B, r]["K_passive_N_per_m"] for r in rates]
        if not all(math.isnan(v) for v in kp):
            ax.plot(rates, kp, "--", color="0.3", lw=1,
                    label=f"passive bound 2(b - |B|)/T, B = {B:g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(rates, [f"{r:g}" for r in rates])
    ax.set_xticks([], minor=True)
    ax.set_xlabel("sample rate 1/T [Hz]")
    ax.set_ylabel("largest stable stiffness K_max [N/m]")
    ax.set_title(f"{params['wall']} virtual wall, m = {params['mass']:g} kg, "
                 f"b = {params['damping']:g} N s/m", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def write_map(out_dir, rates_hz=RATES_HZ, dampings=DAMPINGS, *, mass: float = MASS,
              damping: float = DAMPING, wall: str = "unilateral", k_h: float = 0.0,
              b_h: float = 0.0, v0: float = V0, quantum: float = 0.0,
              n_phases: int = N_PHASES, rtol: float = RTOL,
              scheduler: str | None = None, workers: int | None = None) -> dict:
    """Compute the map and write :data:`FILES` into ``out_dir``; returns
    ``{"rows", "params", "seconds", "files", "markdown"}``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    params = {"mass": mass, "damping": damping, "wall": wall, "k_h": k_h, "b_h": b_h,
              "v0": v0, "quantum": quantum, "n_phases": n_phases, "rtol": rtol,
              "periods": PERIODS, "k_range": list(K_RANGE)}
    t0 = time.perf_counter()
    rows = compute_map(rates_hz, dampings, scheduler=scheduler, workers=workers,
                       **{k: params[k] for k in ("mass", "damping", "wall", "k_h", "b_h",
                                                 "v0", "quantum", "n_phases", "rtol")})
    seconds = time.perf_counter() - t0
    # repr: the shortest text that reads back as the same double (inf and nan included)
    write_csv(out / FILES[0], ({k: repr(float(r[k])) for k in CSV_COLUMNS} for r in rows),
              CSV_COLUMNS)
    units = {"mass": "kg", "damping": "N s/m", "k_h": "N/m", "b_h": "N s/m",
             "v0": "m/s", "quantum": "m", "k_range": "N/m"}
    # JSON has no inf/nan: null for "none in range"
    write_json(out / FILES[1], {"params": params, "units": units, "criterion": CRITERION,
                                "seconds": seconds, "rows": rows}, indent=2)
    md = markdown(rows, params)
    write_markdown(out / FILES[2], md)
    _plot(rows, params, out / FILES[3])
    return {"rows": rows, "params": params, "seconds": seconds, "markdown": md,
            "files": [out / f for f in FILES]}


def _floats(text: str) -> list[float]:
    return [float(s) for s in text.split(",") if s.strip()]


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``python3 -m hapgen.runtime.studies.wall_map`` (also ``hapgen wall-map``)."""
    ap.add_argument("--out", default="out/wall_map", help="output directory")
    ap.add_argument("--scheduler", help="Dask scheduler address (default: local processes)")
    ap.add_argument("--workers", type=int, help="local processes (0: serial)")
    ap.add_argument("--mass", type=float, default=MASS, help="device mass [kg]")
    ap.add_argument("--damping", type=float, default=DAMPING,
                    help="physical damping b [N s/m]")
    ap.add_argument("--rates", type=_floats, default=list(RATES_HZ),
                    help="sample rates [Hz], comma-separated")
    ap.add_argument("--dampings", type=_floats, default=list(DAMPINGS),
                    help="virtual dampings B [N s/m], comma-separated")
    ap.add_argument("--wall", choices=("unilateral", "bilateral"), default="unilateral")
    ap.add_argument("--hand-k", type=float, default=0.0, help="hand stiffness [N/m]")
    ap.add_argument("--hand-b", type=float, default=0.0, help="hand damping [N s/m]")
    ap.add_argument("--quantum", type=float, default=0.0,
                    help="position quantisation [m] (0: exact)")
    ap.add_argument("--v0", type=float, default=V0, help="entry speed [m/s]")


def run_args(args: argparse.Namespace) -> int:
    """Write the map for parsed :func:`add_arguments` options; print its table."""
    res = write_map(args.out, args.rates, args.dampings, mass=args.mass,
                    damping=args.damping, wall=args.wall, k_h=args.hand_k,
                    b_h=args.hand_b, v0=args.v0, quantum=args.quantum,
                    scheduler=args.scheduler, workers=args.workers)
    print(res["markdown"])
    print(f"{len(res['rows'])} cells in {res['seconds']:.1f} s; wrote "
          + ", ".join(str(p) for p in res["files"]))
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m hapgen.runtime.studies.wall_map",
                                 description="largest stable virtual-wall stiffness "
                                             "against sample rate and virtual damping")
    add_arguments(ap)
    return run_args(ap.parse_args(argv))


if __name__ == "__main__":
    # Run the copy imported as hapgen.runtime.studies.wall_map, so the tasks pickle by that name.
    from hapgen.runtime.studies.wall_map import main as _main
    sys.exit(_main())
