"""Speed against error of the integrators (issue 7): the dumbbell's nine constraint modes
(the hybrid C module) and the PUMA 560 plant (the generated forward dynamics).

Systems
-------
* ``dumbbell/<mode>`` for every mode of :data:`hapgen.runtime.dumbbell_hybrid.MODE_NAMES`, run as
  a model of its own the way :func:`hapgen.runtime.dumbbell_hybrid.drift` runs it: contacts
  bilateral (no impacts, no releases), no applied load, free flight (free, rigid, locked)
  without gravity, the contact modes with g = 9.81 m/s^2 (the plane does no work, so
  E = T + V is conserved), and drift()'s seeded start (seed 3: a pose on the mode's
  contact manifold, random independent speeds in [-1, 1], accepted once the mode holds
  with normal forces > 0.5 N).  ``correct_drift`` is **off**: the figures are those of the
  raw method (with it on, the module projects the pose and the speeds back after each
  step).  The integrators are the C module's own (``dbh_config.integrator``): euler,
  semi_implicit_euler (speeds first, then the pose from the new speeds), explicit
  midpoint, rk4; right-hand-side evaluations per step 1, 2, 2, 4 (the C semi-implicit
  Euler evaluates the derivative again at the new speeds for the pose rates).
* ``puma560``: the generated ``forward_dynamics`` of model puma560 through
  :class:`hapgen.codegen.evaluate.CEvaluator` (spec inputs q, qd, tau, F_r; the parameter
  struct with every friction parameter B_pos_i, B_neg_i, Tc_pos_i, Tc_neg_i = 0, so the
  arm is conservative), tau = 0, F_r = 0, gravity on: a free-swinging arm started at
  :data:`PLANT_Q0` with joint speeds :data:`PLANT_QD0`.  Energy
  E = 1/2 qd^T H(q) qd + P(q) from the generated ``inertia`` and ``potential_energy``.
  Integrators in Python (:func:`euler_step` ... :func:`implicit_midpoint_step`): explicit
  Euler, semi-implicit Euler (qd first, then q from the new qd), explicit midpoint, RK4
  (1, 1, 2, 4 forward_dynamics per step), and the implicit midpoint rule in canonical
  coordinates (below).

Implicit midpoint and the q-dependent mass matrix
-------------------------------------------------
The arm's equations in (q, qd) are not in canonical form: the symplectic structure lives
in (q, p) with p = H(q) qd, and (q, qd) -> (q, p) is a nonlinear change of coordinates.
The implicit midpoint rule is symplectic in canonical coordinates but is invariant only
under *affine* changes of coordinates, so applied to (q, qd) it would keep only its
symmetry (time reversibility, second order, A-stability) and the linear invariants, and
would not be symplectic.  It is therefore applied to Hamilton's equations

    q' = H(q)^-1 p = qd,      p' = dL/dq = 1/2 qd^T (dH/dq) qd - g(q) = Hdot qd - C qd - g,

with y = (q, p), y_{n+1} = y_n + h F((y_n + y_{n+1}) / 2).  This map is symplectic
(it preserves dq ^ dp) and symmetric; energy is not conserved exactly (it is not a
quadratic invariant), but its error stays bounded, O(h^2), without secular drift (backward
error analysis: the method conserves a modified Hamiltonian exponentially long).  One
evaluation of F costs three generated functions: qd = H^-1 p as ``forward_dynamics(q, 0,
p, 0)`` with g0 = 0 (Cholesky in C), ``inertia_dot`` (Hdot) and ``inverse_dynamics(q, qd,
0, 0)`` = C qd + g (friction is zero).  The stage equation is solved by fixed-point
iteration from the predictor y_n + h/2 F(previous midpoint), to |change| <= 1e-13 (q in
rad, p relative to max(1, |p|)), at most 60 iterations; a step that does not converge
fails the run (so its largest stable step is the iteration's convergence limit, about
h L = 2, not the method's: the method itself is A-stable).  Evaluations per step = the
iterations (reported: mean and max per run).

Figures (one row per system x integrator x step h)
--------------------------------------------------
Deterministic (:data:`RESULT_FIELDS`; the same wherever the run took place):

* ``err``: error of the final state at t = T against a reference, = max(err_q, err_v);
  ``err_q`` max abs error of the positions (dumbbell: axle centre [m], unit quaternion
  (sign-aligned), wheel angles [rad]; PUMA: q [rad]), ``err_v`` max abs error of the speeds
  divided by max |speed| of the reference (dumbbell: all eight u; PUMA: qd).  Reference: RK4
  at h_ref = 1e-4 s / 2^k, halved until two references (h_ref, h_ref / 2) differ by at most
  :attr:`Settings.ref_tol` in the same norm; the one at h_ref / 2 is the reference and
  ``ref_diff`` the difference; errors below 10 ref_diff are flagged ``at_ref_floor``;
* ``energy_drift``: max over the samples (about :attr:`Settings.samples` per run) of
  |E(t) - E(0)| / max T(t) over [0, T]; ``energy_drift_half`` the same over [0, T/2]
  (~ equal: bounded; ~ half: growing linearly);
* ``gap``: max |gap| of the touching wheels (the position constraints), ``vel_residual``
  max |A u| / max |u| (velocity constraints), contact modes only;
* ``rhs_per_s``: right-hand-side evaluations per simulated second (for the implicit
  midpoint: its mean iterations / h), and for the PUMA the generated-C calls per
  simulated second of each function (``c_calls``).

Timing (:data:`TIMING_FIELDS`; kept apart, never compared):

* ``c_s_per_s`` — seconds of C per simulated second.  Dumbbell: **measured**, a C loop
  (compiled into ``<build>/integrators/``) calling ``dbh_step`` n times between two
  clock_gettime(CLOCK_THREAD_CPUTIME_ID) (CPU time, so that other load on the machine
  does not count; caches are shared all the same), median of 3 repeats of
  min(n, :attr:`Settings.c_timed_steps`) steps; it
  includes the module's per-step work besides the right-hand sides (speed projection,
  kinetic energy, quaternion normalisation), so it is not proportional to ``rhs_per_s``.
  PUMA: **estimated**, sum over functions of calls per simulated second x the ns per call
  of ``<build>/bench_puma560`` (``ours_ns``, one fixed input, warm caches); the numpy
  arithmetic of the step is not in it;
* ``py_s_per_s`` — CPU seconds (time.thread_time) per simulated second of the step loop in
  Python (median
  of 3 repeats of min(n, :attr:`Settings.py_timed_steps`) steps): dumbbell ``Hybrid.step``
  through ctypes (the ctypes marshalling and the Python loop, several microseconds per
  step, **included**); PUMA the Python integrators calling the C functions through
  ctypes, dominated by ctypes and numpy, not by the C.

Largest stable step (per system and integrator): the largest h at which a run of
:attr:`Settings.stable_T` (1 s; 0.5 s with --quick) stays finite (no error from the C
module, no failed implicit iteration) and keeps the energy drift (as above, over the run)
below :attr:`Settings.stable_energy` (10 % of max T): from h = 1e-3 s doubled (or halved)
to the first change of the verdict, then 5 bisections in log h (resolution 2 %); this
assumes one stable interval below the limit.  Capped at stable_T / 5.

``python3 -m hapgen.runtime.studies.integrators --out out/integrators [--quick]`` writes
integrators.{md,csv,json}, integrators_rhs.png and integrators_time.png (error against
each cost figure, a panel per system); the runs go through
:func:`hapgen.runtime.studies.sweeps.run_tasks` (``--scheduler`` for Dask: the workers must see the same
checkout and build directory).
"""
from __future__ import annotations

import argparse
import copy
import csv
import ctypes as C
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from hapgen.codegen.paths import BUILD, GENERATED, ROOT

MODES = ("free", "rigid", "locked", "sliding_w1", "sliding_w2", "sliding_both",
         "rolling_w1", "rolling_w2", "rolling_both")      # = dumbbell_hybrid.MODE_NAMES
PLANT = "puma560"
SYSTEMS = tuple(f"dumbbell/{m}" for m in MODES) + (PLANT,)
INTEGRATORS = ("euler", "semi_implicit_euler", "midpoint", "rk4")
PLANT_INTEGRATORS = INTEGRATORS + ("implicit_midpoint",)
RHS_PER_STEP = {"dumbbell": {"euler": 1, "semi_implicit_euler": 2, "midpoint": 2, "rk4": 4},
                "plant": {"euler": 1, "semi_implicit_euler": 1, "midpoint": 2, "rk4": 4}}
ORDER = {"euler": 1, "semi_implicit_euler": 1, "midpoint": 2, "rk4": 4,
         "implicit_midpoint": 2}
COLOURS = {"euler": "tab:red", "semi_implicit_euler": "tab:orange", "midpoint": "tab:green",
           "rk4": "tab:blue", "implicit_midpoint": "tab:purple"}
TOLERANCES = (1e-6, 1e-3)
G_CONTACT = 9.81                       # m/s^2, as drift()
DRIFT_SEED = 3                         # drift()'s default seed
PLANT_Q0 = (0.3, -0.6, 0.9, 0.4, -0.7, 0.5)            # rad
PLANT_QD0 = (0.5, -0.3, 0.4, 1.0, -0.8, 1.2)           # rad/s
FRICTION_PREFIXES = ("B_pos_", "B_neg_", "Tc_pos_", "Tc_neg_")
PLANT_FUNCTIONS = ("forward_dynamics", "inertia_dot", "inverse_dynamics")
IMID_TOL, IMID_MAX_ITER = 1e-13, 60


@dataclass(frozen=True)
class Settings:
    dumbbell_T: float = 1.0            # s simulated per dumbbell run
    plant_T: float = 0.5               # s simulated per PUMA run
    steps: tuple = (5e-2, 2e-2, 1e-2, 5e-3, 2e-3, 1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5, 1e-5)
    samples: int = 250                 # energy / constraint samples per run (about)
    stable_T: float = 1.0              # s simulated per stability probe (both systems)
    long_T: float = 16.0               # s, the PUMA's long energy runs
    long_steps: tuple = (5e-2, 2e-2, 1e-2, 5e-3)
    ref_h0: float = 1e-4               # s, first reference step (halved until converged)
    ref_tol: float = 1e-10             # |ref(h_ref) - ref(h_ref/2)| accepted
    ref_h_min: float = 1e-6            # s, smallest reference step tried
    stable_energy: float = 0.1         # energy drift / max T of a stable run
    stable_h0: float = 1e-3            # s, start of the stability search
    stable_h_min: float = 1e-5         # s
    bisections: int = 5
    c_timed_steps: int = 5000          # steps per C-loop timing repeat (at most)
    py_timed_steps: int = 300          # steps per Python-loop timing repeat (at most)
    repeats: int = 3


FULL = Settings()
QUICK = Settings(dumbbell_T=0.2, plant_T=0.1, stable_T=0.5, long_T=4.0, long_steps=(5e-2, 2e-2),
                 steps=(5e-2, 2e-2, 1e-2, 5e-3, 2e-3, 1e-3, 5e-4, 2e-4, 1e-4), samples=100,
                 c_timed_steps=1000, py_timed_steps=100)

RESULT_FIELDS = ["system", "integrator", "h", "T", "steps", "status", "err", "err_q", "err_v",
                 "at_ref_floor", "energy_drift", "energy_drift_half", "max_T", "gap",
                 "vel_residual", "rhs_per_s", "iterations_mean", "iterations_max", "c_calls"]
TIMING_FIELDS = ["c_s_per_s", "c_source", "c_ns_per_step", "py_s_per_s", "py_ns_per_step"]
FIELDS = RESULT_FIELDS + TIMING_FIELDS


def kind_of(system: str) -> str:
    return "plant" if system == PLANT else "dumbbell"


def integrators_of(system: str) -> tuple:
    return PLANT_INTEGRATORS if system == PLANT else INTEGRATORS


def _n_steps(T: float, h: float) -> int:
    return max(1, int(round(T / h)))


# -- building ---------------------------------------------------------------------------

LOOP_SOURCE = r"""/* generated by runtime/studies/integrators.py: time dbh_step in a C loop */
#define _POSIX_C_SOURCE 199309L
#include <time.h>
#include "dumbbell_hybrid.h"

int hir_steps(const dbh_config *cfg, dbh_state *s, double h, long n, double *ns)
{
    const double zero[3] = {0.0, 0.0, 0.0};
    struct timespec a, b;
    dbh_info info;
    long i;
    int st = 0;
    /* CPU time of this thread: other load on the machine does not count */
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &a);
    for (i = 0; i < n && !st; i++) st = dbh_step(cfg, s, zero, zero, h, &info);
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &b);
    *ns = (double)(b.tv_sec - a.tv_sec) * 1e9 + (double)(b.tv_nsec - a.tv_nsec);
    return st;
}
"""


def loop_library(build_dir) -> Path:
    return Path(build_dir).resolve() / "integrators" / "libhapgen_integrators_loop.so"


def build(build_dir: Path = BUILD, log=print) -> Path:
    """Configure (once) and build the targets the report needs (the dumbbell's hybrid
    module, the PUMA library and bench_puma560), then compile the C timing loop into
    ``<build_dir>/integrators/`` (skipped, with a note, if there is no C compiler)."""
    build_dir = Path(build_dir).resolve()
    if not (build_dir / "CMakeCache.txt").exists():
        gen = ["-G", "Ninja"] if shutil.which("ninja") else []
        subprocess.run(["cmake", "-S", str(ROOT), "-B", str(build_dir), *gen,
                        "-DCMAKE_BUILD_TYPE=Release"], check=True, stdout=subprocess.DEVNULL)
    subprocess.run(["cmake", "--build", str(build_dir), "--target", "hapgen_dumbbell_hybrid",
                    "hapgen_puma560", "bench_puma560"], check=True, stdout=subprocess.DEVNULL)
    lib = loop_library(build_dir)
    src = lib.with_name("integrators_loop.c")
    hybrid = build_dir / "libhapgen_dumbbell_hybrid.so"
    lib.parent.mkdir(parents=True, exist_ok=True)
    if not src.exists() or src.read_text() != LOOP_SOURCE:
        src.write_text(LOOP_SOURCE)
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not lib.exists() or lib.stat().st_mtime < max(src.stat().st_mtime,
                                                      hybrid.stat().st_mtime):
        if not cc:
            log("no C compiler: the dumbbell runs step through ctypes, without C timing")
            return build_dir
        subprocess.run([cc, "-std=c99", "-O2", "-shared", "-fPIC", "-o", str(lib), str(src),
                        f"-I{ROOT / 'runtime' / 'hybrid'}", f"-I{GENERATED / 'dumbbell'}",
                        f"-L{build_dir}", "-lhapgen_dumbbell_hybrid", "-lhapgen_dumbbell",
                        f"-Wl,-rpath,{build_dir}"], check=True)
    return build_dir


def bench_ns(build_dir, reps: int = 500) -> dict:
    """ns per call of the generated PUMA functions (``bench_puma560 REPS``: median over
    15 batches; ours_ns), {} if the executable fails."""
    try:
        run = subprocess.run([str(Path(build_dir) / "bench_puma560"), str(reps)], check=True,
                             capture_output=True, text=True)
    except (OSError, subprocess.CalledProcessError):
        return {}
    rows = [json.loads(line) for line in run.stdout.splitlines() if line.strip()]
    return {r["function"]: r["ours_ns"] for r in rows if r["status"] == 0}


# -- per-process caches -----------------------------------------------------------------

_CACHE: dict = {}


class _JsonSpec:
    """Enough of a ModelSpec for :class:`hapgen.codegen.evaluate.CEvaluator`, read from the spec
    JSON without parsing its expressions (4-5 s for the PUMA, per worker process);
    ``hash()`` is the sha256 recorded by the generator, which CEvaluator checks against
    the library's."""

    def __init__(self, model: str):
        doc = json.loads((GENERATED / model / f"{model}.spec.json").read_text())
        s = doc["spec"]
        self.name, self._hash = s["name"], doc["spec_sha256"]
        self.params = [SimpleNamespace(name=p["name"], default=float(p["default"]))
                       for p in s["params"]]

        def arg(a):
            size = int(np.prod(a["shape"])) if a["shape"] else 1
            return SimpleNamespace(name=a["name"], shape=tuple(a["shape"]), size=size,
                                   unit=a.get("unit", ""), exprs=range(size))
        self.functions = [SimpleNamespace(name=f["name"], inputs=[arg(a) for a in f["inputs"]],
                                          outputs=[arg(o) for o in f["outputs"]], guards=[])
                          for f in s["functions"]]
        self._by_name = {f.name: f for f in self.functions}

    def function(self, name):
        return self._by_name[name]

    def hash(self) -> str:
        return self._hash


def _loop(build_dir):
    key = ("loop", str(build_dir))
    if key not in _CACHE:
        path = loop_library(build_dir)
        lib = None
        if path.exists():
            lib = C.CDLL(str(path))
            lib.hir_steps.restype = C.c_int
            lib.hir_steps.argtypes = [C.c_void_p, C.c_void_p, C.c_double, C.c_long,
                                      C.POINTER(C.c_double)]
        _CACHE[key] = lib
    return _CACHE[key]


def _dumbbell_base(build_dir):
    key = ("dumbbell", str(build_dir))
    if key not in _CACHE:
        from hapgen.runtime import dumbbell_hybrid as dh
        from hapgen.codegen import handle
        from hapgen.codegen.evaluate import CEvaluator
        base = dh.Hybrid(bilateral=True, correct_drift=False, build_dir=build_dir,
                         rebuild=False)
        ev = CEvaluator(base.spec, handle.library("dumbbell", "", build_dir))
        _CACHE[key] = (base, ev)
    return _CACHE[key]


def dumbbell_sim(mode: str, integrator: str, build_dir=BUILD):
    """(Hybrid, CEvaluator) for ``mode`` as a model of its own (bilateral, correct_drift
    off, g as in drift()) with the C integrator ``integrator``.  The Hybrid is a copy of one
    per process with its own configuration struct (a Hybrid parses the dumbbell spec)."""
    from hapgen.runtime import dumbbell_hybrid as dh
    from hapgen.derivations.dumbbell import MODES as DMODES

    base, ev = _dumbbell_base(build_dir)
    wheels, surface = dh.SURFACE_OF_MODE[mode]
    g = G_CONTACT if DMODES[mode].contacts else 0.0
    sim = copy.copy(base)
    sim.config = type(base.config).from_buffer_copy(base.config)
    sim.config.wheels, sim.config.surface = dh.WHEELS[wheels], dh.SURFACES[surface]
    sim.config.integrator = dh.INTEGRATORS.index(integrator)
    sim.config.bilateral, sim.config.correct_drift = 1, 0
    sim.config.model.g = g
    sim.params = dict(base.params, g=g)
    field = C.c_char_p()
    st = sim.lib.dbh_check_config(C.byref(sim.config), C.byref(field))
    if st:
        raise dh.HybridError(st, f"bad configuration field: {field.value.decode()}")
    return sim, ev


def dumbbell_start(mode: str, build_dir=BUILD, seed: int = DRIFT_SEED) -> dict:
    """drift()'s start of ``mode`` (same seeded draws, same acceptance test), as arrays."""
    key = ("start", str(build_dir), mode, seed)
    if key not in _CACHE:
        from hapgen.derivations import dumbbell_identities as di
        from hapgen.derivations.dumbbell import MODES as DMODES
        sim, ev = dumbbell_sim(mode, "rk4", build_dir)
        contact = bool(DMODES[mode].contacts)
        rng = np.random.default_rng(seed)
        prm = sim.params
        for _ in range(100):
            rot, pos = di.manifold_pose(mode, prm, rng)
            v = rng.uniform(-1, 1, len(DMODES[mode].speeds))
            u = ev.call(f"{mode}_speeds", rot, v, params=prm)[0]
            s = sim.state(pos=pos, rot=rot, u=u,
                          contacts=sum(1 << (k - 1) for k in DMODES[mode].contacts))
            info = sim.settle(s)
            if info.mode_name == mode and (not contact or min(
                    info.contact_force[3 * (k - 1) + 2] for k in DMODES[mode].contacts) > 0.5):
                break
        else:
            raise RuntimeError(f"no start found in which mode {mode} holds")
        _CACHE[key] = {"pos": s.array("pos"), "quat": s.array("quat"), "phi": s.array("phi"),
                       "u": s.array("u"), "contacts": int(s.contacts)}
    return _CACHE[key]


# -- the dumbbell runs ------------------------------------------------------------------

def _dumbbell_state(sim, start):
    return sim.state(pos=start["pos"], quat=start["quat"], phi=start["phi"], u=start["u"],
                     contacts=start["contacts"])


def _advance(sim, s, h, n, loop) -> float:
    """n steps of h; ns of C (measured by the loop, nan without it)."""
    from hapgen.runtime.dumbbell_hybrid import HybridError
    if loop is None:
        zero = (0.0, 0.0, 0.0)
        for _ in range(n):
            sim.step(s, zero, zero, h)
        return math.nan
    ns = C.c_double()
    st = loop.hir_steps(C.addressof(sim.config), C.addressof(s), h, n, C.byref(ns))
    if st:
        raise HybridError(st, sim.lib.dbh_status_message(st).decode())
    return ns.value


def _dumbbell_vector(s) -> np.ndarray:
    return np.concatenate([s.array("pos"), s.array("quat"), s.array("phi"), s.array("u")])


def dumbbell_run(mode: str, integrator: str, h: float, T: float, samples: int = 250,
                 build_dir=BUILD, trace: bool = False) -> dict:
    """One run of T (no timing): final state (pos 3, quat 4, phi 2, u 8), energy drift
    over [0, T] and [0, T/2], max T, constraint drift; ``status`` 'ok' or the error."""
    from hapgen.derivations.dumbbell import MODES as DMODES

    from hapgen.runtime.dumbbell_hybrid import HybridError
    from hapgen.codegen.evaluate import DomainError

    sim, ev = dumbbell_sim(mode, integrator, build_dir)
    s = _dumbbell_state(sim, dumbbell_start(mode, build_dir))
    loop = _loop(build_dir)
    contact = bool(DMODES[mode].contacts)
    n = _n_steps(T, h)
    stride = max(1, int(round(T / (samples * h))))
    t0, v0 = sim.energy(s)
    e0, t_max = t0 + v0, t0
    worst = {"energy": 0.0, "half": 0.0, "gap": 0.0, "vel": 0.0}
    status, done, tr = "ok", 0, []
    try:
        while done < n:
            m = min(stride, n - done)
            _advance(sim, s, h, m, loop)
            done += m
            t, v = sim.energy(s)
            if not (math.isfinite(t) and math.isfinite(v)):
                raise FloatingPointError("energy not finite")
            t_max = max(t_max, t)
            de = abs(t + v - e0)
            worst["energy"] = max(worst["energy"], de)
            if done * h <= T / 2 * (1 + 1e-9):
                worst["half"] = worst["energy"]
            if trace:
                tr.append((done * h, de))
            if contact:
                u = s.array("u")
                gap, _, res = ev.call(f"{mode}_constraints", sim.rotation(s), s.array("pos"),
                                      u, params=sim.params)
                worst["gap"] = max(worst["gap"], float(np.abs(gap).max()))
                worst["vel"] = max(worst["vel"], float(np.abs(res).max()
                                                       / max(np.abs(u).max(), 1e-300)))
    except (HybridError, DomainError, FloatingPointError) as e:
        status = f"failed at t = {done * h:.4g} s: {e}"
    x = _dumbbell_vector(s)
    out = {"status": status, "steps": n, "final": x.tolist() if status == "ok" else None,
           "energy_drift": worst["energy"] / t_max if status == "ok" else math.nan,
           "energy_drift_half": worst["half"] / t_max if status == "ok" else math.nan,
           "max_T": t_max, "gap": worst["gap"] if contact else math.nan,
           "vel_residual": worst["vel"] if contact else math.nan,
           "rhs_per_s": RHS_PER_STEP["dumbbell"][integrator] / h,
           "iterations_mean": math.nan, "iterations_max": math.nan, "c_calls": None}
    if trace:
        out["trace"] = [(t, d / t_max) for t, d in tr]
    return out


def dumbbell_timing(mode: str, integrator: str, h: float, T: float, s_cfg: Settings,
                    build_dir=BUILD) -> dict:
    """ns per step: the C loop (median of repeats) and Hybrid.step through ctypes."""
    sim, _ = dumbbell_sim(mode, integrator, build_dir)
    start = dumbbell_start(mode, build_dir)
    loop = _loop(build_dir)
    n = _n_steps(T, h)
    c_ns, py_ns = [], []
    try:
        if loop is not None:
            m = min(n, s_cfg.c_timed_steps)
            for _ in range(s_cfg.repeats):
                c_ns.append(_advance(sim, _dumbbell_state(sim, start), h, m, loop) / m)
        m = min(n, s_cfg.py_timed_steps)
        for _ in range(s_cfg.repeats):
            s = _dumbbell_state(sim, start)
            t0 = time.thread_time_ns()
            _advance(sim, s, h, m, None)
            py_ns.append((time.thread_time_ns() - t0) / m)
    except Exception:     # a failing run has no timing figure  # noqa: BLE001
        pass
    c = float(np.median(c_ns)) if c_ns else math.nan
    p = float(np.median(py_ns)) if py_ns else math.nan
    return {"c_ns_per_step": c, "c_s_per_s": c * 1e-9 / h, "c_source": "measured C loop",
            "py_ns_per_step": p, "py_s_per_s": p * 1e-9 / h}


# -- the plant ----------------------------------------------------------------------------

class IterationError(RuntimeError):
    """The implicit midpoint's fixed-point iteration did not converge."""


def euler_step(acc, q, qd, h):
    """Explicit Euler on (q, qd); ``acc(q, qd)`` is the joint acceleration."""
    return q + h * qd, qd + h * acc(q, qd)


def semi_implicit_euler_step(acc, q, qd, h):
    """Semi-implicit (symplectic) Euler: qd first, then q from the new qd.  Symplectic for
    a separable Hamiltonian (constant mass matrix); with H(q) it is not."""
    qd1 = qd + h * acc(q, qd)
    return q + h * qd1, qd1


def midpoint_step(acc, q, qd, h):
    """Explicit midpoint (2nd order)."""
    a = acc(q, qd)
    qm, vm = q + 0.5 * h * qd, qd + 0.5 * h * a
    return q + h * vm, qd + h * acc(qm, vm)


def rk4_step(acc, q, qd, h):
    """Classical RK4."""
    a1 = acc(q, qd)
    q2, v2 = q + 0.5 * h * qd, qd + 0.5 * h * a1
    a2 = acc(q2, v2)
    q3, v3 = q + 0.5 * h * v2, qd + 0.5 * h * a2
    a3 = acc(q3, v3)
    q4, v4 = q + h * v3, qd + h * a3
    a4 = acc(q4, v4)
    return (q + h / 6 * (qd + 2 * v2 + 2 * v3 + v4),
            qd + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4))


EXPLICIT = {"euler": euler_step, "semi_implicit_euler": semi_implicit_euler_step,
            "midpoint": midpoint_step, "rk4": rk4_step}


def implicit_midpoint_step(vel, force, q, p, h, guess=None, tol=IMID_TOL,
                           max_iter=IMID_MAX_ITER):
    """One implicit midpoint step of q' = vel(q, p), p' = force(q, vel(q, p)) in canonical
    coordinates (q, p): returns (q1, p1, iterations, F at the midpoint).  The stage
    Y = y_n + h/2 F(Y) is solved by fixed-point iteration from y_n + h/2 ``guess``
    (``guess`` = F at the previous midpoint; None: F(y_n), one extra evaluation)."""
    def F(qm, pm):
        v = vel(qm, pm)
        return v, force(qm, v)
    extra = 0
    if guess is None:
        guess, extra = F(q, p), 1
    dq, dp = guess
    qm, pm = q + 0.5 * h * dq, p + 0.5 * h * dp
    sq, sp = max(1.0, float(np.abs(q).max())), max(1.0, float(np.abs(p).max()))
    for it in range(1, max_iter + 1):
        dq, dp = F(qm, pm)
        qn, pn = q + 0.5 * h * dq, p + 0.5 * h * dp
        change = max(float(np.abs(qn - qm).max()) / sq, float(np.abs(pn - pm).max()) / sp)
        qm, pm = qn, pn
        if not math.isfinite(change):
            raise IterationError("implicit midpoint iteration gave a non-finite value")
        if change <= tol:
            return 2 * qm - q, 2 * pm - p, it + extra, (dq, dp)
    raise IterationError(f"implicit midpoint iteration did not converge in {max_iter} "
                         f"iterations (last change {change:.1e})")


class Plant:
    """The PUMA 560 with zero friction, zero torque, no wrench, through the generated C
    (CEvaluator's function pointers with prepared argument buffers); counts the calls."""

    def __init__(self, build_dir=BUILD):
        from hapgen.codegen import handle
        from hapgen.codegen.evaluate import CEvaluator
        spec = _JsonSpec(PLANT)
        self.ev = CEvaluator(spec, handle.library(PLANT, "", build_dir))
        self.params = {p.name: 0.0 for p in spec.params if p.name.startswith(FRICTION_PREFIXES)}
        if len(self.params) != 24:
            raise RuntimeError(f"expected 24 friction parameters, found {sorted(self.params)}")
        self._p = self.ev.params_struct(self.params)
        self._p_nograv = self.ev.params_struct({**self.params, "g0": 0.0})
        dp = C.POINTER(C.c_double)
        self._buf = {k: np.zeros(36 if k in ("H", "Hd") else 6)
                     for k in ("q", "qd", "x", "zero", "out", "H", "Hd", "P")}
        self._ptr = {k: v.ctypes.data_as(dp) for k, v in self._buf.items()}
        self._fn = {f: self.ev._fns[f] for f in ("forward_dynamics", "inertia", "inertia_dot",
                                                  "inverse_dynamics", "potential_energy")}
        self.calls = {f: 0 for f in PLANT_FUNCTIONS}

    def _call(self, name, params, *args):
        st = self._fn[name](C.byref(params), *[self._ptr[a] for a in args])
        if st:
            from hapgen.codegen.evaluate import DomainError
            raise DomainError(name, st, self.ev.lib.puma560_status_message(st).decode())

    def acc(self, q, qd):
        """qdd = forward_dynamics(q, qd, tau = 0, F_r = 0)."""
        b = self._buf
        b["q"][:], b["qd"][:] = q, qd
        self._call("forward_dynamics", self._p, "q", "qd", "zero", "zero", "out")
        self.calls["forward_dynamics"] += 1
        return b["out"].copy()

    def vel(self, q, p):
        """qd = H(q)^-1 p: forward_dynamics(q, 0, p, 0) with g0 = 0 (C qd and friction
        vanish at qd = 0)."""
        b = self._buf
        b["q"][:], b["x"][:] = q, p
        self._call("forward_dynamics", self._p_nograv, "q", "zero", "x", "zero", "out")
        self.calls["forward_dynamics"] += 1
        return b["out"].copy()

    def force(self, q, qd):
        """p' = dL/dq = Hdot qd - (C qd + g), the last from inverse_dynamics(q, qd, 0, 0)."""
        b = self._buf
        b["q"][:], b["qd"][:] = q, qd
        self._call("inertia_dot", self._p, "q", "qd", "Hd")
        self._call("inverse_dynamics", self._p, "q", "qd", "zero", "zero", "out")
        self.calls["inertia_dot"] += 1
        self.calls["inverse_dynamics"] += 1
        return b["Hd"].reshape(6, 6) @ qd - b["out"]

    def inertia(self, q):
        self._buf["q"][:] = q
        self._call("inertia", self._p, "q", "H")
        return self._buf["H"].reshape(6, 6).copy()

    def energy(self, q, qd) -> tuple[float, float]:
        """(T, V): 1/2 qd^T H qd and potential_energy(q) [J] (not counted as calls)."""
        H = self.inertia(q)
        self._call("potential_energy", self._p, "q", "P")
        return 0.5 * float(qd @ H @ qd), float(self._buf["P"][0])


def plant(build_dir=BUILD) -> Plant:
    """The per-process :class:`Plant` of ``build_dir``."""
    key = ("plant", str(build_dir))
    if key not in _CACHE:
        _CACHE[key] = Plant(build_dir)
    return _CACHE[key]


class _PlantStepper:
    """Advances (q, qd) by one method; implicit midpoint keeps p and its last midpoint F."""

    def __init__(self, pl: Plant, integrator: str, q, qd):
        self.pl, self.integrator = pl, integrator
        self.q, self.qd = np.array(q, float), np.array(qd, float)
        self.iterations = []
        if integrator == "implicit_midpoint":
            self.p = pl.inertia(self.q) @ self.qd
            self.guess = None
        elif integrator not in EXPLICIT:
            raise ValueError(f"integrator must be one of {PLANT_INTEGRATORS}, got {integrator!r}")

    def step(self, h, n=1):
        pl = self.pl
        if self.integrator != "implicit_midpoint":
            f, q, qd = EXPLICIT[self.integrator], self.q, self.qd
            for _ in range(n):
                q, qd = f(pl.acc, q, qd, h)
            if not (np.isfinite(q).all() and np.isfinite(qd).all()):
                raise FloatingPointError("state not finite")
            self.q, self.qd = q, qd
            return
        q, p, guess = self.q, self.p, self.guess
        for _ in range(n):
            q, p, it, guess = implicit_midpoint_step(pl.vel, pl.force, q, p, h, guess)
            self.iterations.append(it)
        self.q, self.p, self.guess = q, p, guess
        self.qd = pl.vel(q, p)


def plant_run(integrator: str, h: float, T: float, samples: int = 250, build_dir=BUILD,
              trace: bool = False) -> dict:
    """One PUMA run of T (no timing): final (q, qd), energy drift over [0, T] and
    [0, T/2], calls of the generated functions, iterations (implicit midpoint)."""
    from hapgen.codegen.evaluate import DomainError
    pl = plant(build_dir)
    for k in pl.calls:
        pl.calls[k] = 0
    st = _PlantStepper(pl, integrator, PLANT_Q0, PLANT_QD0)
    t0, v0 = pl.energy(st.q, st.qd)
    e0, t_max = t0 + v0, t0
    n = _n_steps(T, h)
    stride = max(1, int(round(T / (samples * h))))
    worst, half, done, status, tr = 0.0, 0.0, 0, "ok", []
    try:
        while done < n:
            m = min(stride, n - done)
            st.step(h, m)
            done += m
            t, v = pl.energy(st.q, st.qd)
            if not (math.isfinite(t) and math.isfinite(v)):
                raise FloatingPointError("energy not finite")
            t_max = max(t_max, t)
            worst = max(worst, abs(t + v - e0))
            if done * h <= T / 2 * (1 + 1e-9):
                half = worst
            if trace:
                tr.append((done * h, abs(t + v - e0)))
    except (IterationError, DomainError, FloatingPointError, np.linalg.LinAlgError) as e:
        status = f"failed at t = {done * h:.4g} s: {e}"
    ok = status == "ok"
    # calls made by the sampled run minus the output-only qd = H^-1 p at the samples
    calls = dict(pl.calls)
    if integrator == "implicit_midpoint":
        calls["forward_dynamics"] -= math.ceil(done / stride)
    its = st.iterations
    out = {"status": status, "steps": n,
           "final": np.concatenate([st.q, st.qd]).tolist() if ok else None,
           "energy_drift": worst / t_max if ok else math.nan,
           "energy_drift_half": half / t_max if ok else math.nan, "max_T": t_max,
           "gap": math.nan, "vel_residual": math.nan,
           "rhs_per_s": (float(np.mean(its)) / h if its else math.nan)
           if integrator == "implicit_midpoint" else RHS_PER_STEP["plant"][integrator] / h,
           "iterations_mean": float(np.mean(its)) if its else math.nan,
           "iterations_max": int(max(its)) if its else math.nan,
           "c_calls": {k: v / (done * h) for k, v in calls.items()} if ok else None}
    if trace:
        out["trace"] = [(t, d / t_max) for t, d in tr]
    return out


def plant_timing(integrator: str, h: float, T: float, s_cfg: Settings, build_dir=BUILD) -> dict:
    """Wall ns per step of the Python integrator (median of repeats)."""
    pl = plant(build_dir)
    m = min(_n_steps(T, h), s_cfg.py_timed_steps)
    ns = []
    try:
        for _ in range(s_cfg.repeats):
            st = _PlantStepper(pl, integrator, PLANT_Q0, PLANT_QD0)
            t0 = time.thread_time_ns()
            st.step(h, m)
            ns.append((time.thread_time_ns() - t0) / m)
    except Exception:   # noqa: BLE001  (a failing run has no timing figure)
        pass
    p = float(np.median(ns)) if ns else math.nan
    return {"py_ns_per_step": p, "py_s_per_s": p * 1e-9 / h, "c_source": "estimate",
            "c_ns_per_step": math.nan, "c_s_per_s": math.nan}


# -- tasks ------------------------------------------------------------------------------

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


def _order_for_chunks(tasks: list, workers: int) -> list[int]:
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


# -- collecting -----------------------------------------------------------------------

def collect(s_cfg: Settings, systems=SYSTEMS, build_dir=BUILD, scheduler=None, workers=None,
            integrators=None, log=print) -> dict:
    """Run every task and assemble rows, references, stability and summary (no files)."""
    from hapgen.runtime.studies.sweeps import run_tasks
    tasks = make_tasks(s_cfg, systems, build_dir, integrators)
    if scheduler is None and workers != 0:
        order = _order_for_chunks(tasks, workers or os.cpu_count() or 1)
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


# -- the report ---------------------------------------------------------------------------

def _g(v, fmt=".2g", none="-"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return format(v, fmt)


def _ms(v):
    return _g(None if v is None else v * 1e3, ".3g")


def summary_table(summary) -> str:
    lines = ["| system | integrator | observed order (fit; 2 smallest h) | "
             "h for err <= 1e-6 (rhs/s; C ms per sim. s) | "
             "h for err <= 1e-3 (rhs/s; C ms per sim. s) | "
             "largest stable h (first unstable: why) |", "|---|---|---|---|---|---|"]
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
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def reference_table(refs) -> str:
    lines = ["| system | h_ref (s) | reference step h_ref/2 (s) | ref(h_ref) - ref(h_ref/2) | "
             "converged | energy drift of the reference |", "|---|---|---|---|---|---|"]
    for r in refs:
        lines.append(f"| {r['system']} | {r['h_ref']:.3g} | {r['h_used']:.3g} | "
                     f"{_g(r['diff'], '.1e')} | {'yes' if r['converged'] else '**no**'} | "
                     f"{_g(r['energy_drift'], '.1e')} |")
    return "\n".join(lines)


def long_table(long_) -> str:
    if not long_:
        return ""
    ts = [t for t, _ in long_[0]["windows"]]
    lines = ["| integrator | h (s) | " + " | ".join(f"[0, {t:g} s]" for t in ts) + " |",
             "|---|---|" + "---|" * len(ts)]
    for r in long_:
        cells = ([_g(v, ".1e") for _, v in r["windows"]] if r["status"] == "ok"
                 else [r["status"]] + [""] * (len(ts) - 1))
        lines.append(f"| {r['integrator']} | {r['h']:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def system_table(rows, system) -> str:
    plant_ = system == PLANT
    head = ["integrator", "h (s)", "steps", "err (err_q; err_v)", "rhs evals / sim. s",
            "C ms / sim. s" + (" (est.)" if plant_ else " (C loop)"),
            "Python ms / sim. s" + (" (integrator)" if plant_ else " (ctypes loop)"),
            "energy drift T/2; T"]
    head += ["iterations mean/max"] if plant_ else ["gap (m); A u / max u"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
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
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


PLOTS = {"rhs_per_s": ("integrators_rhs.png",
                       "right-hand-side evaluations per simulated second"),
         "c_s_per_s": ("integrators_time.png",
                       "C seconds per simulated second (dumbbell: measured C loop of dbh_step; "
                       "PUMA: estimated, calls x bench ns)")}


def plot_grid(rows, systems, key: str, path: Path) -> Path:
    """Error against one cost figure, log-log: one panel per system, one line per
    integrator (one point per step h); dotted: the tolerances 1e-6 and 1e-3."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _safe(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_safe(x) for x in v]
    return v


def _csv_value(v):
    if v is None:
        return ""
    if isinstance(v, dict):
        return json.dumps(v, sort_keys=True)
    return v


def write_files(data: dict, out_dir: Path, meta: dict) -> Path:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = data["rows"]
    with open(out_dir / "integrators.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: _csv_value(_safe(r[k])) for k in FIELDS})
    doc = {"meta": {k: v for k, v in meta.items() if not k.startswith("_")},
           "summary": data["summary"], "references": data["references"],
           "stability": data["stability"], "long_energy": data["long_energy"],
           "bench_ns": data["bench_ns"],
           "rows": [{k: r[k] for k in FIELDS} for r in rows]}
    (out_dir / "integrators.json").write_text(json.dumps(_safe(doc), indent=1) + "\n")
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
    path = out_dir / "integrators.md"
    path.write_text("\n".join(md))
    return path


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
            "machine": platform.platform(), "cpus": os.cpu_count(),
            "python": sys.version.split()[0], "numpy": np.__version__,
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
    (Path(out_dir) / "integrators.json").write_text(json.dumps(doc, indent=1) + "\n")
    log(f"wrote {path} (+ integrators.csv, integrators.json, {len(PLOTS)} PNG) in "
        f"{meta['seconds']:.1f} s")
    return path


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``python3 -m hapgen.runtime.studies.integrators`` (``hapgen integrators``)."""
    ap.add_argument("--out", default="out/integrators", help="output directory")
    ap.add_argument("--build-dir", type=Path, default=BUILD,
                    help=f"CMake build directory (default {BUILD})")
    ap.add_argument("--quick", action="store_true",
                    help="short runs and a coarser step grid (about 20 s)")
    ap.add_argument("--scheduler", help="Dask scheduler address (default: local processes)")


def run_args(args: argparse.Namespace) -> int:
    path = write_report(args.out, build_dir=args.build_dir, quick=args.quick,
                        scheduler=args.scheduler)
    doc = json.loads((path.parent / "integrators.json").read_text())
    print(summary_table(doc["summary"]))
    print(f"\n{doc['meta']['tasks']} tasks, {doc['meta']['seconds']:.1f} s wall; wrote "
          f"{path} (+ integrators.csv, integrators.json, "
          f"{', '.join(name for name, _ in PLOTS.values())})")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m hapgen.runtime.studies.integrators",
                                 description="speed against error of the integrators: "
                                             "dumbbell modes and the PUMA 560 plant")
    add_arguments(ap)
    return run_args(ap.parse_args(argv))


if __name__ == "__main__":
    # Run the copy imported as hapgen.runtime.studies.integrators, so tasks pickle by that name.
    from hapgen.runtime.studies.integrators import main as _main
    sys.exit(_main())
