"""Speed against error: every generated function of every model, on every backend.

For each function and backend, one figure of speed (ns per call: median over batches, with
the fastest and slowest batch) and one figure of error (the worst relative error against a
50-digit mpmath evaluation of the spec at seeded random points in the function's domain),
in the same row.  Backends:

* ``our C``     - our generated C, timed by ``<build>/bench_<model>`` (same binary, same
  flags and same run as CasADi's C); error through ctypes;
* ``CasADi C``  - CasADi's generated C of the same functions, timed by the same executable;
* ``CasADi VM`` - the saved Functions (``Function.load``) run by CasADi's virtual machine,
  timed as ``fn.map(N, "serial")`` on a batch of N points (one Python call per batch);
* ``numpy``     - the spec's expressions printed by sympy's NumPyPrinter
  (:class:`hapgen.codegen.evaluate.SympyEvaluator`), called once on arrays of N points;
* ``RNEA (C)``  - for the PUMA models: a plain numeric recursive Newton-Euler in C
  (``runtime/reference/rnea.c``), for inverse dynamics, H, g, C qd and forward dynamics;
* ``SX peer (C)``, ``Pinocchio C++`` - for the PUMA models, the peers of those five
  functions (codegen/bench/peers.py, codegen/bench/peers_bench.py): CasADi SX RNEA / CRBA / ABA through
  CasADi's C, timed in one harness interleaved with our C, and Pinocchio in C++ (a row
  "not built: <reason>" where the pin wheel's headers cannot be compiled here).

Error: for each output array y (spec shape) at a point, ``max|y - y_ref| / max(max|y_ref|,
1e-300)`` (normwise in the max norm, so that structural zeros do not divide by zero); the
worst over the outputs and the points.  The reference evaluates the spec's locals, guards
and outputs in mpmath at 50 significant digits, with the exact binary values of the double
inputs (:class:`Mpmath50`; ~100x faster than the ``evalf`` of
:class:`hapgen.codegen.evaluate.ReferenceEvaluator`, which tests/test_bench_report.py checks it
against).  Points that a guard of the reference refuses (DomainError) are skipped and
counted.

The report of these rows (report.md, bench.csv, bench.json, one PNG per model) is written
by :mod:`hapgen.codegen.bench.report`:

    python3 -m hapgen.codegen.bench.report --out out/bench --model torus --points 10
"""
from __future__ import annotations

import ctypes
import json
import math
import shutil
import subprocess
import time
import zlib
from pathlib import Path

import numpy as np

from hapgen.codegen.evaluate import CasadiEvaluator, CEvaluator, DomainError, SympyEvaluator, _Base
from hapgen.codegen.paths import ROOT
from hapgen.codegen.bench.peers_bench import TIMING as PEER_TIMING
from hapgen.codegen.bench.rows import rel_error, row as _row, worst_error as _worst  # noqa: F401

BACKENDS = ("our C", "CasADi C", "CasADi VM", "numpy", "RNEA (C)", "SX peer (C)",
            "Pinocchio C++")
ROBOT_MODELS = ("puma560", "puma560_folded")
# spec function -> rnea_bench `which` (runtime/reference/rnea.h)
RNEA_FUNCTIONS = {"inverse_dynamics": 0, "inertia": 1, "gravity": 2, "coriolis_vector": 3,
                  "forward_dynamics": 4}
C_FLAGS = ["-std=c99", "-O3", "-DNDEBUG"]     # the CMake Release flags of the bench

TIMING = {
    "our C": "bench_<model> REPS: 15 batches of REPS calls at one fixed pseudo-random input "
             "in [-1, 1] (rotation inputs from a unit quaternion); median, fastest, slowest "
             "batch",
    "CasADi C": "the same executable and input, interleaved with ours batch by batch",
    "CasADi VM": "Function.load(...).map(N, 'serial') called once on DM inputs of N domain "
                 "points (converted before timing), time / N; median, min, max over batches",
    "numpy": "the SympyEvaluator function called once on float64 arrays of N domain points "
             "(parameters as scalars), time / N; median, min, max over batches",
    "RNEA (C)": "rnea_bench in runtime/reference/rnea.c (same flags as the bench, called "
                "through a volatile pointer): batches of REPS calls at one domain point; "
                "median, fastest, slowest batch",
}
TIMING.update(PEER_TIMING)


# -- building ---------------------------------------------------------------------------

def build(build_dir: Path, models) -> None:
    """Configure (once) and build only the libraries and bench executables of ``models``,
    and the RNEA library if a PUMA model is among them."""
    build_dir = Path(build_dir)
    if not (build_dir / "CMakeCache.txt").exists():
        gen = ["-G", "Ninja"] if shutil.which("ninja") else []
        subprocess.run(["cmake", "-S", str(ROOT), "-B", str(build_dir), *gen,
                        "-DCMAKE_BUILD_TYPE=Release"], check=True, stdout=subprocess.DEVNULL)
    targets = [t for m in models for t in (f"hapgen_{m}", f"hapgen_{m}_casadi", f"bench_{m}")]
    subprocess.run(["cmake", "--build", str(build_dir), "--target", *targets], check=True,
                   stdout=subprocess.DEVNULL)
    if any(m in ROBOT_MODELS for m in models):
        build_rnea(build_dir / "reference")


def build_rnea(out_dir: Path) -> Path:
    """Compile runtime/reference/rnea.c into ``out_dir/librnea.so`` (if out of date)."""
    src = ROOT / "runtime" / "reference" / "rnea.c"
    lib = Path(out_dir) / "librnea.so"
    deps = [src, src.with_suffix(".h")]
    if not lib.exists() or lib.stat().st_mtime < max(p.stat().st_mtime for p in deps):
        lib.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(["cc", *C_FLAGS, "-shared", "-fPIC", "-o", str(lib), str(src), "-lm"],
                       check=True)
    return lib


# -- the numeric RNEA through ctypes ------------------------------------------------------

_NJ = 8   # RNEA_MAX_JOINTS
_d = ctypes.c_double


class _Robot(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("a", _d * _NJ), ("d", _d * _NJ), ("alpha", _d * _NJ),
                ("mass", _d * _NJ), ("com", (_d * 3) * _NJ), ("inertia", (_d * 9) * _NJ),
                ("armature", _d * _NJ), ("B_pos", _d * _NJ), ("B_neg", _d * _NJ),
                ("Tc_pos", _d * _NJ), ("Tc_neg", _d * _NJ), ("gravity", _d * 3), ("v_s", _d)]


class Rnea:
    """The C RNEA (runtime/reference/rnea.c) of a standard-DH ``hapgen.derivations.dh_robot.DHRobot``
    (default: the PUMA 560), with the spec's function names and output shapes."""

    def __init__(self, library: Path, robot=None):
        if robot is None:
            from hapgen.derivations import puma560
            robot = puma560.robot()
        if robot.convention != "standard" or any(robot.offset):
            raise ValueError("the C RNEA takes standard DH without joint offsets")
        self.n = n = robot.n
        r = _Robot(n=n)
        for i in range(n):
            r.a[i], r.d[i], r.alpha[i] = robot.a[i], robot.d[i], robot.alpha[i]
            r.mass[i], r.armature[i] = robot.mass[i], robot.armature[i]
            r.com[i][:] = list(robot.com[i])
            ixx, iyy, izz, ixy, iyz, ixz = robot.inertia[i]
            r.inertia[i][:] = [ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz]
            r.B_pos[i], r.B_neg[i] = robot.viscous_pos[i], robot.viscous_neg[i]
            r.Tc_pos[i], r.Tc_neg[i] = robot.coulomb_pos[i], robot.coulomb_neg[i]
        r.gravity[:] = [0.0, 0.0, -robot.gravity]
        r.v_s = robot.friction_velocity
        self.robot = r
        self.lib = ctypes.CDLL(str(library))
        dp = ctypes.POINTER(_d)
        self.lib.rnea_bench.argtypes = [ctypes.POINTER(_Robot), ctypes.c_int, dp, ctypes.c_int,
                                        ctypes.c_int, dp]
        self.lib.rnea_forward_dynamics.restype = ctypes.c_int

    def _pack(self, function, inputs):
        n = self.n
        x = np.zeros(3 * n + 6)
        slots = {"inverse_dynamics": 4, "forward_dynamics": 4, "inertia": 1, "gravity": 1,
                 "coriolis_vector": 2}[function]
        flat = [np.asarray(a, float).reshape(-1) for a in inputs]
        if len(flat) != slots:
            raise TypeError(f"RNEA {function} takes {slots} inputs, got {len(flat)}")
        for k, a in enumerate(flat):
            x[k * n:k * n + a.size] = a
        return x

    def call(self, function: str, *inputs) -> list[np.ndarray]:
        """Outputs like the spec's: H (n, n) row-major, the others (n,)."""
        n = self.n
        x = self._pack(function, inputs)
        dp = ctypes.POINTER(_d)
        xp = [x[k * n:].ctypes.data_as(dp) for k in range(4)]
        out = np.zeros(n * n if function == "inertia" else n)
        o = out.ctypes.data_as(dp)
        r = ctypes.byref(self.robot)
        if function == "inverse_dynamics":
            self.lib.rnea_inverse_dynamics(r, xp[0], xp[1], xp[2], xp[3], o)
        elif function == "forward_dynamics":
            if self.lib.rnea_forward_dynamics(r, xp[0], xp[1], xp[2], xp[3], o):
                raise DomainError(function, 1, "H not positive definite")
        elif function == "inertia":
            self.lib.rnea_inertia(r, xp[0], o)
            return [out.reshape(n, n)]
        elif function == "gravity":
            self.lib.rnea_gravity(r, xp[0], o)
        else:
            self.lib.rnea_coriolis_vector(r, xp[0], xp[1], o)
        return [out]

    def bench(self, function: str, inputs, reps: int, batches: int) -> np.ndarray:
        """ns per call of each batch of ``reps`` calls, timed in C."""
        x = self._pack(function, inputs)
        ns = np.zeros(batches)
        dp = ctypes.POINTER(_d)
        self.lib.rnea_bench(ctypes.byref(self.robot), RNEA_FUNCTIONS[function],
                            x.ctypes.data_as(dp), reps, batches, ns.ctypes.data_as(dp))
        return ns


# -- the high-precision reference --------------------------------------------------------

class Mpmath50(_Base):
    """The spec's locals, guards and outputs printed by sympy's MpmathPrinter and evaluated
    in order with ``mpmath.mp.dps = digits``; inputs and parameters enter as the exact
    binary values of the doubles.  Same interface as the evaluators of hapgen.codegen.evaluate."""
    name = "mpmath"

    def __init__(self, spec, digits: int = 50):
        import mpmath
        from sympy.printing.pycode import MpmathPrinter

        from hapgen.derivations.spec import input_symbols, param_symbols

        super().__init__(spec)
        self.digits, self._mp = digits, mpmath
        printer = MpmathPrinter({"fully_qualified_modules": True, "order": "none"})
        printed, self._fns = {}, {}
        for f in spec.functions:
            args = [str(s) for s in input_symbols(f) + param_symbols(spec.params)]
            body = []
            for n, e in f.locals:
                if (n, e) not in printed:
                    printed[(n, e)] = f"    {n} = {printer.doprint(e)}"
                body.append(printed[(n, e)])
            guards = ", ".join(printer.doprint(g.expr) for g in f.guards)
            outs = ", ".join(printer.doprint(e) for o in f.outputs for e in o.exprs)
            src = "\n".join([f"def _f({', '.join(args)}):", *body,
                             f"    return [{guards}], [{outs}]"])
            namespace = {"mpmath": mpmath}
            exec(compile(src, f"<mpmath {spec.name}_{f.name}>", "exec"), namespace)  # noqa: S102
            self._fns[f.name] = namespace["_f"]

    def call(self, function: str, *inputs, params=None):
        f = self.spec.function(function)
        mpf = self._mp.mpf
        x = [mpf(float(v)) for v in np.concatenate(self._inputs(f, inputs))]
        x += [mpf(float(v)) for v in self.param_vector(params)]
        with self._mp.workdps(self.digits):
            guards, outs = self._fns[function](*x)
            self._raise_guard(f, guards)
            flat = np.array([float(v) for v in outs])
        out, k = [], 0
        for o in f.outputs:
            out.append(flat[k:k + len(o.exprs)].reshape(o.shape))
            k += len(o.exprs)
        return out


# -- sampling the domain -----------------------------------------------------------------

_ROBOT_RANGES = {"q": np.pi, "qd": 2.0, "qdd": 5.0, "tau": 20.0, "F_r": 20.0}
_DUMBBELL_RANGES = {"v": 3.0, "u": 3.0, "force": 20.0, "moment": 2.0, "omega": 3.0}


def sample_inputs(model: str, f, rng, params: dict) -> list[np.ndarray]:
    """One random point in the domain of function ``f`` of ``model`` at ``params``:
    torus: theta in (-pi, pi]^2, x_r in a box 3 (L1 + L2) wide round the centre;
    robots: q in [-pi, pi], qd in [-2, 2] rad/s, qdd in [-5, 5] rad/s^2, tau and F_r in
    [-20, 20] (as tests/test_robot.py); dumbbell: the pose on the mode's contact manifold
    (hapgen.derivations.dumbbell_identities.manifold_pose; 'free' for functions of no mode), speeds
    in [-3, 3], force in [-20, 20] N, moment in [-2, 2] N m, Euler angles with |beta| < 1.5,
    quaternions normal."""
    out = []
    if model == "torus":
        c = np.array([params["x_C"], params["y_C"], params["z_C"]])
        for a in f.inputs:
            if a.name == "theta":
                out.append(rng.uniform(-np.pi, np.pi, a.size))
            else:
                out.append(c + rng.uniform(-1.5, 1.5, 3) * (params["L1"] + params["L2"]))
        return out
    if model == "dumbbell":
        from hapgen.derivations.dumbbell import MODES
        from hapgen.derivations.dumbbell_identities import manifold_pose

        mode = next((m for m in MODES if f.name.startswith(m + "_")), "free")
        rot, pos = manifold_pose(mode, params, rng)
        for a in f.inputs:
            if a.kind == "rotation":
                out.append(rot.reshape(-1))
            elif a.name == "pos":
                # off the manifold by up to 5 cm: on it the gaps are 0 up to the rounding
                # of the inputs, and their relative error would be meaningless
                out.append(pos + np.array([0.0, 0.0, rng.uniform(-0.05, 0.05)]))
            elif a.name == "euler":
                out.append(np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 1.5),
                                     rng.uniform(-np.pi, np.pi)]))
            elif a.name == "quat":
                out.append(rng.normal(size=4))
            else:
                h = _DUMBBELL_RANGES.get(a.name, 1.0)
                out.append(rng.uniform(-h, h, a.size))
        return out
    for a in f.inputs:     # the robots, and the fallback [-1, 1] of any other model
        h = _ROBOT_RANGES.get(a.name, 1.0)
        out.append(rng.uniform(-h, h, a.size))
    return out


# -- timing in Python --------------------------------------------------------------------

def _time_batches(call, n_points: int, batches: int) -> tuple[float, float, float]:
    """(median, min, max) ns per point of ``call()`` that evaluates n_points points."""
    call()                                   # warm up
    t = []
    for _ in range(batches):
        t0 = time.perf_counter_ns()
        call()
        t.append((time.perf_counter_ns() - t0) / n_points)
    return float(np.median(t)), float(min(t)), float(max(t))


def _numpy_batch(ev: SympyEvaluator, f, points, pvec, outputs=True):
    """The vectorised numpy call on a list of points: (callable, guards passed per point,
    outputs per point if ``outputs``)."""
    cols = [np.ascontiguousarray(c) for c in np.array([np.concatenate(p) for p in points]).T]
    fn, params = ev._fns[f.name], [float(v) for v in pvec]   # the printed numpy function

    def call():
        return fn(*cols, *params)

    with np.errstate(all="ignore"):
        guards, outs = call()
    n = len(points)
    ok = np.ones(n, bool)
    for g in guards:
        ok &= np.broadcast_to(np.asarray(g) > 0, (n,))
    if not outputs:
        return call, ok, None
    # constant expressions come back as scalars: broadcast, then (points, size) per output
    stacked = [np.stack([np.broadcast_to(np.asarray(e, float), (n,)) for e in vals], axis=1)
               for vals in outs]
    per_point = [[a[k].reshape(o.shape) for a, o in zip(stacked, f.outputs)] for k in range(n)]
    return call, ok, per_point


def _casadi_vm_call(fn, f, points, pvec):
    """``fn.map(N, 'serial')`` on DM inputs prepared before timing."""
    import casadi as ca
    fmap = fn.map(len(points), "serial")
    args = [ca.DM(np.array([p[i] for p in points]).T) for i in range(len(f.inputs))]
    args.append(ca.DM(pvec))
    return lambda: fmap.call(args)


# -- measuring one model -----------------------------------------------------------------

def _bench_executable(build_dir: Path, model: str, reps: int) -> dict:
    run = subprocess.run([str(Path(build_dir) / f"bench_{model}"), str(reps)], check=True,
                         capture_output=True, text=True)
    rows = [json.loads(line) for line in run.stdout.splitlines() if line.strip()]
    return {r["function"]: r for r in rows}


def measure_model(model: str, build_dir: Path, reps: int, points: int, batch: int,
                  batches: int, seed: int, digits: int = 50, log=print) -> list[dict]:
    """All rows (function x backend) of one model; see the module docstring."""
    from hapgen.codegen import handle

    t0 = time.perf_counter()
    spec = handle.spec(model)
    pvec = np.array([p.default for p in spec.params], float)
    params = {p.name: p.default for p in spec.params}
    evs = {"our C": CEvaluator(spec, handle.library(model, "", build_dir)),
           "CasADi C": CasadiEvaluator(spec, route="c",
                                       library=handle.library(model, "_casadi", build_dir)),
           "CasADi VM": CasadiEvaluator(spec, route="load", build_dir=build_dir)}
    numpy_ev, ref = SympyEvaluator(spec), Mpmath50(spec, digits)
    rnea = (Rnea(build_rnea(Path(build_dir) / "reference"))
            if model in ROBOT_MODELS else None)
    peer = None
    if model in ROBOT_MODELS:
        from hapgen.codegen.bench.peers_bench import Peers
        peer = Peers(model, build_dir, log)
    bench = _bench_executable(build_dir, model, reps)
    log(f"{model}: {len(spec.functions)} functions, set-up {time.perf_counter() - t0:.1f} s")

    rows = []
    rng = np.random.default_rng([seed, zlib.crc32(model.encode())])
    for f in spec.functions:
        # error points, accepted by the reference's guards
        pts, refs, skipped = [], [], 0
        while len(pts) < points and skipped < 10 * points + 10:
            x = sample_inputs(model, f, rng, params)
            try:
                refs.append(ref.call(f.name, *x))
                pts.append(x)
            except DomainError:
                skipped += 1
        # timing points for the batched backends (numpy's guards filter them)
        tpts = [sample_inputs(model, f, rng, params) for _ in range(batch)]

        errs = {name: _worst(ev.call, f.name, pts, refs) for name, ev in evs.items()}

        b = bench.get(f.name)
        bad = b is None or b["status"] != 0
        note = ("" if not bad else "bench input refused by a guard" if b
                else "missing from the bench output")
        fn = evs["CasADi VM"]._fns[f.name]                   # the loaded casadi.Function
        for name, key, ops in (("our C", "ours", b and b["ours_ops"]),
                               ("CasADi C", "casadi", int(fn.n_instructions()))):
            ns = (math.nan,) * 3 if bad else (b[f"{key}_ns"], b[f"{key}_ns_min"],
                                               b[f"{key}_ns_max"])
            rows.append(_row(model, f.name, name, ns, errs[name][0], ops, len(pts), skipped,
                             errs[name][1], 0 if bad else 15 * reps, note))

        _, ok, _ = _numpy_batch(numpy_ev, f, tpts, pvec, outputs=False)
        tgood = [x for x, k in zip(tpts, ok) if k] or tpts
        vm_ns = _time_batches(_casadi_vm_call(fn, f, tgood, pvec), len(tgood), batches)
        rows.append(_row(model, f.name, "CasADi VM", vm_ns, errs["CasADi VM"][0],
                         int(fn.n_instructions()), len(pts), skipped, errs["CasADi VM"][1],
                         len(tgood) * batches))

        np_ns = _time_batches(_numpy_batch(numpy_ev, f, tgood, pvec, False)[0], len(tgood),
                              batches)
        np_err, np_refused = 0.0, 0
        if pts:
            _, ok_e, got = _numpy_batch(numpy_ev, f, pts, pvec)
            for k, (g, y) in enumerate(zip(got, refs)):
                if ok_e[k]:
                    np_err = max(np_err, rel_error(g, y))
                else:
                    np_refused += 1
        rows.append(_row(model, f.name, "numpy", np_ns,
                         np_err if len(pts) > np_refused else math.nan, None, len(pts),
                         skipped, np_refused, len(tgood) * batches))

        if rnea is not None and f.name in RNEA_FUNCTIONS:
            r_err, r_refused = _worst(rnea.call, f.name, pts, refs)
            ns = rnea.bench(f.name, pts[0] if pts else tpts[0], reps, 15)
            rows.append(_row(model, f.name, "RNEA (C)",
                             (float(np.median(ns)), float(ns.min()), float(ns.max())), r_err,
                             None, len(pts), skipped, r_refused, 15 * reps,
                             "H by n recursions" if f.name == "inertia" else
                             "Cholesky of H from n recursions" if f.name == "forward_dynamics"
                             else ""))
        if peer is not None and f.name in RNEA_FUNCTIONS:
            rows += peer.rows(f, pts, refs, skipped, reps)
    log(f"{model}: done in {time.perf_counter() - t0:.1f} s")
    return rows
