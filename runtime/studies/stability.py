"""The smallest stable virtual mass and inertia of the admittance display (7.1), by simulation.

7.1 of the thesis reports that small virtual masses and inertias make the dumbbell display
unstable.  Here a simulated hand grips the handle (``user.mode = "grip"``: a spring and
damper towards the handle's start pose) and the closed loop hand - transducer - filter -
virtual dumbbell - computed torque - PUMA is run by ``build/hapgen_admittance``:

* translation: the grip moves 2 cm along x at t = 0.2 s (translational grip only, no moment
  noise, so rotation is not excited);
* rotation: a 0.05 N m pulse of moment about y at t = 0.2 s against a rotational grip
  (no translational grip, no force noise).

All three masses of the dumbbell are scaled by one factor s (its inertia scales with them;
geometry is kept), and for each sample rate and integrator of the dumbbell the smallest
s whose run is *stable* is found by bisection in log s.  A run is stable when it runs to
the end without a safety stop, the tracking after the transient (t > 1 s) stays within the
thesis' figures (|x_d - x_r| < 5 mm, orientation < 0.05 rad), and it is not growing (the
last 0.5 s no worse than twice the window 1-1.5 s, plus a noise floor).  The passivity
observer is set out of the way during the search so that the boundary is the loop's own;
:func:`observer_check` then shows that with the default limit it stops the unstable runs.

Figures: total mass m [kg] and the smallest principal moment of inertia about D* [kg m^2]
at the boundary.  ``hapgen stability`` writes ``stability.{md,json,csv}`` and a plot.
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from hapgen.codegen.cli_args import positive_int
from hapgen.codegen.paths import BUILD
from hapgen.codegen.reports import (markdown_table, pyplot, save_figure, write_csv, write_json,
                                    write_markdown)

EXE_NAME = "hapgen_admittance"
AXES = ("translation", "rotation")
INTEGRATORS = ("euler", "semi_implicit_euler", "midpoint", "rk4")
RATES = (250, 500, 1000, 2000)              # Hz, controller (and dumbbell) rate
NOMINAL = {"m_D": 8.0, "m_w1": 1.0, "m_w2": 1.0}   # kg, the 10 kg dumbbell of 7.1
DURATION = 3.0                              # s
E_POS_MAX, E_ROT_MAX = 0.005, 0.05          # m, rad: tracking after the transient
FLOOR_POS, FLOOR_ROT = 2e-4, 2e-3           # m, rad: noise floor of the growth test
OUT_OF_THE_WAY = 1e12                       # J: passivity limit during the search


@dataclass(frozen=True)
class Trial:
    axis: str
    rate: int                  # Hz
    integrator: str
    scale: float               # mass factor on NOMINAL
    passivity_limit: float = OUT_OF_THE_WAY   # J
    seed: int = 1


@dataclass
class Outcome:
    stable: bool
    exit_code: int
    reason: str
    e_pos_max: float           # m, after the transient
    e_rot_max: float           # rad, after the transient
    t_end: float               # s


def trial_config(t: Trial, log: Path) -> str:
    keys = {"display": "dumbbell", "duration": DURATION, "controller_rate": t.rate,
            "plant_rate": 10 * t.rate, "log": log, "seed": t.seed, "user.mode": "grip",
            "dumbbell.integrator": t.integrator, "dumbbell.box": 1.0,
            "safety.passivity_limit": t.passivity_limit,
            "admittance.min_mass_1kHz": 0, "admittance.min_inertia_1kHz": 0,   # search below
            # the torque saturation/chatter monitor out of the way too: the search measures
            # the display's own stability (and the observer, when passivity_limit is given)
            "safety.saturation_fraction": 1.0, "safety.chatter_rate": 1e6,
            **{f"dumbbell.{k}": v * t.scale for k, v in NOMINAL.items()}}
    if t.axis == "translation":
        keys.update({"user.grip_path": "0 0 0 0  0.2 0 0 0  0.25 0.02 0 0",
                     "user.hand_k_rot": 0, "user.hand_d_rot": 0, "ft.noise_torque": 0})
    else:
        keys.update({"user.hand_k": 0, "user.hand_d": 0, "ft.noise_force": 0,
                     "user.script_moment": "0 0 0 0  0.2 0 0 0  0.25 0 0.05 0  0.3 0 0 0"})
    return "".join(f"{k} = {v}\n" for k, v in keys.items())


def run_trial(t: Trial, build_dir: Path = BUILD) -> Outcome:
    """One closed-loop run (a few seconds of wall time); pure function of ``t``."""
    with tempfile.TemporaryDirectory(prefix="hapgen_stab_") as tmp:
        log, cfg = Path(tmp) / "log.csv", Path(tmp) / "trial.cfg"
        cfg.write_text(trial_config(t, log))
        p = subprocess.run([str(Path(build_dir) / EXE_NAME), str(cfg)], capture_output=True,
                           text=True)
        if p.returncode not in (0, 3):       # 0 ran to the end, 3 a safety stop
            raise RuntimeError(f"{EXE_NAME} failed on the trial {t} (exit {p.returncode}): "
                               f"{p.stderr.strip()[-500:]}")
        summary = json.loads(p.stdout.strip().splitlines()[-1])
        d = np.genfromtxt(log, delimiter=",", names=True)
    time = np.atleast_1d(d["ts"])
    e_pos, e_rot = np.atleast_1d(d["e_posm"]), np.atleast_1d(d["e_rotrad"])
    after = time > 1.0
    e_pos_max = float(e_pos[after].max()) if after.any() else math.inf
    e_rot_max = float(e_rot[after].max()) if after.any() else math.inf
    stable = p.returncode == 0 and e_pos_max < E_POS_MAX and e_rot_max < E_ROT_MAX
    if stable:
        early, late = (time > 1.0) & (time < 1.5), time > time[-1] - 0.5
        stable = (e_pos[late].max() <= 2 * e_pos[early].max() + FLOOR_POS and
                  e_rot[late].max() <= 2 * e_rot[early].max() + FLOOR_ROT)
    return Outcome(bool(stable), p.returncode, summary.get("reason", ""), e_pos_max,
                   e_rot_max, float(summary.get("t_end", 0.0)))


@dataclass
class Boundary:
    axis: str
    rate: int
    integrator: str
    scale_min: float           # smallest stable mass factor (bracket's upper end)
    scale_unstable: float      # largest unstable factor found (bracket's lower end)
    mass_min: float            # kg, total mass at scale_min
    inertia_min: float         # kg m^2, smallest principal inertia about D* at scale_min
    trials: int


def principal_inertia(scale: float) -> float:
    """Smallest principal moment of inertia [kg m^2] about D* of the scaled dumbbell (the
    rotational block of the rigid mode's generated mass matrix at rot = I)."""
    from hapgen.codegen import handle
    ev = handle.load("dumbbell", rebuild=False)
    params = {k: v * scale for k, v in NOMINAL.items()}
    M, = ev.call("rigid_mass_matrix", np.eye(3).ravel(), params=params)
    return float(np.linalg.eigvalsh(np.asarray(M).reshape(6, 6)[:3, :3]).min())


def search(axis: str, rate: int, integrator: str, lo: float = 1e-6, hi: float = 1.0,
           steps: int = 8, build_dir: Path = BUILD) -> Boundary:
    """Bisection in log s between an unstable lo and a stable hi (both checked)."""
    trials = 0

    def stable(s):
        nonlocal trials
        trials += 1
        return run_trial(Trial(axis, rate, integrator, s), build_dir).stable

    if not stable(hi):
        raise RuntimeError(f"{axis} at {rate} Hz with {integrator}: not stable even at "
                           f"mass factor {hi}")
    if stable(lo):
        hi = lo       # stable down to lo: report lo as an upper bound of the minimum
    else:
        for _ in range(steps):
            mid = math.sqrt(lo * hi)
            if stable(mid):
                hi = mid
            else:
                lo = mid
    total = sum(NOMINAL.values())
    return Boundary(axis, rate, integrator, hi, lo, hi * total, principal_inertia(hi), trials)


def _search_task(task: dict) -> dict:
    return asdict(search(**task))


def study(rates=RATES, integrators=INTEGRATORS, axes=AXES, steps: int = 8,
          build_dir: Path = BUILD, scheduler: str | None = None) -> list[Boundary]:
    """Every (axis, rate, integrator) cell as an independent task (local processes, or a
    Dask cluster at ``scheduler``); the result does not depend on where a cell ran."""
    from hapgen.runtime.studies import sweeps
    tasks = [{"axis": a, "rate": r, "integrator": i, "steps": steps,
              "build_dir": str(build_dir)} for a in axes for r in rates for i in integrators]
    return [Boundary(**b) for b in sweeps.run_tasks(_search_task, tasks, scheduler=scheduler)]


def observer_check(boundaries: list[Boundary], build_dir: Path = BUILD) -> list[dict]:
    """With the default passivity limit, a run at a third of the boundary's mass factor
    must end in a safety stop (the observer or another monitor), not in NaN."""
    from hapgen.runtime.scene import DEFAULTS
    limit = DEFAULTS["safety.passivity_limit"]
    rows = []
    for b in boundaries:
        o = run_trial(Trial(b.axis, b.rate, b.integrator, b.scale_unstable / 3, limit),
                      build_dir)
        rows.append({"axis": b.axis, "rate": b.rate, "integrator": b.integrator,
                     "scale": b.scale_unstable / 3, "exit_code": o.exit_code,
                     "reason": o.reason, "t_end": o.t_end})
    return rows


def table(boundaries: list[Boundary]) -> str:
    total = sum(NOMINAL.values())
    return markdown_table(
        ["axis", "rate (Hz)", "integrator", "smallest stable mass (kg)",
         "its smallest inertia (kg m^2)", "largest unstable mass (kg)", "trials"],
        ([b.axis, b.rate, b.integrator, f"{b.mass_min:.3g}", f"{b.inertia_min:.3g}",
          f"{b.scale_unstable * total:.3g}", b.trials] for b in boundaries)) + "\n"


def plot(boundaries: list[Boundary], path: Path) -> None:
    fig, axes = pyplot().subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for ax, axis in zip(axes, AXES):
        for integ in INTEGRATORS:
            bs = sorted((b for b in boundaries if b.axis == axis and b.integrator == integ),
                        key=lambda b: b.rate)
            if bs:
                y = [b.mass_min if axis == "translation" else b.inertia_min for b in bs]
                ax.loglog([b.rate for b in bs], y, "o-", label=integ)
        ax.set_xlabel("controller rate [Hz]")
        ax.set_ylabel("smallest stable mass [kg]" if axis == "translation"
                      else "smallest stable inertia [kg m^2]")
        ax.set_title(f"{axis}: stable above the line")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    save_figure(fig, path, dpi=110)


def write(out_dir: Path, boundaries: list[Boundary], observer: list[dict]) -> Path:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "stability.json",
               {"boundaries": [asdict(b) for b in boundaries], "observer": observer})
    write_csv(out_dir / "stability.csv", [asdict(b) for b in boundaries],
              list(asdict(boundaries[0])))
    plot(boundaries, out_dir / "stability.png")
    stops = sum(o["exit_code"] == 3 for o in observer)
    md = ("# Smallest stable virtual mass and inertia of the admittance display\n\n"
          "Hand: grip spring 300 N/m, damper 20 N s/m (rotation 2 N m/rad, 0.05 N m s/rad); "
          "gains kp 400 1/s^2, kv 40 1/s; transducer filter 30 Hz; plant at 10x the rate.\n\n"
          + table(boundaries) +
          f"\nAt a third of each boundary's unstable mass, with the default passivity limit, "
          f"{stops} of {len(observer)} runs ended in a safety stop (exit 3):\n\n" +
          "\n".join(f"- {o['axis']}, {o['rate']} Hz, {o['integrator']}: exit {o['exit_code']}"
                    f" at {o['t_end']:.3f} s, {o['reason'] or 'ran to the end'}"
                    for o in observer) + "\n\n![boundaries](stability.png)\n")
    return write_markdown(out_dir / "stability.md", md)


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--out", type=Path, default=BUILD / "stability")
    ap.add_argument("--rate", type=positive_int, action="append", help="Hz (repeatable)")
    ap.add_argument("--integrator", action="append", choices=INTEGRATORS)
    ap.add_argument("--axis", action="append", choices=AXES)
    ap.add_argument("--steps", type=positive_int, default=8, help="bisection steps per cell")
    ap.add_argument("--scheduler", help="Dask scheduler address (default: local processes)")


def run_args(a: argparse.Namespace) -> int:
    from hapgen.codegen import handle
    handle.build()
    bs = study(a.rate or RATES, a.integrator or INTEGRATORS, a.axis or AXES, a.steps,
               scheduler=a.scheduler)
    md = write(a.out, bs, observer_check(bs))
    print(md.read_text())
    print(f"(written to {a.out})")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="hapgen stability", description=__doc__.split("\n")[0])
    add_arguments(ap)
    return run_args(ap.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
