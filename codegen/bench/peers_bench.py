"""Building and timing the peers of the robot dynamics (codegen/bench/peers.py) beside our C.

* :func:`build_sx_peer` - the CasADi SX peers (RNEA, C qd, g, CRBA, ABA) of a robot model
  through CasADi's C generator, compiled like the bench (``cc -std=c99 -O3 -DNDEBUG``) into
  ``<out>/libpeers_<model>.so``, its parameter vector the model's struct (``puma560``:
  the parameters, ``puma560_folded``: g0 and v_s, the rest folded in), so that the same
  ``<model>_params`` serves our C and the peer;
* :func:`build_harness` - one C executable that links ``libhapgen_<model>.so`` (our C, as
  ``bench_<model>`` does) and the peer library, and times both at the same input,
  interleaved batch by batch (15 batches of REPS calls, median, fastest, slowest);
* :func:`build_pinocchio` - ``runtime/reference/pinocchio_bench.cpp`` compiled (``g++
  -O3 -DNDEBUG``, header-only) against the headers of the ``pin`` wheel (its
  ``cmeel.prefix``: Pinocchio, boost) and Eigen; returns ``(None, reason)`` where it cannot
  be built, so that the report says why instead of failing;
* :func:`pinocchio_run` - outputs and ns per call of the Pinocchio C++ binary at points.
"""
from __future__ import annotations


import hashlib
import importlib.util
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np

from hapgen.codegen.bench import peers
from hapgen.codegen.paths import ROOT

C_FLAGS = ["-std=c99", "-O3", "-DNDEBUG"]          # the CMake Release flags of the bench
CXX_FLAGS = ["-std=c++17", "-O3", "-DNDEBUG"]
# pinocchio::pinocchio_headers' interface definitions (lib/cmake/pinocchio/pinocchioTargets.cmake)
PIN_DEFINES = ["-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
               "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12"]
PIN_SOURCE = ROOT / "runtime" / "reference" / "pinocchio_bench.cpp"
PEER_MODELS = ("puma560", "puma560_folded")       # the DH-robot models with peers


def struct_names(model: str) -> list[str]:
    """The parameter names of the generated ``<model>_params`` struct, in order."""
    from hapgen.codegen import handle
    return [p.name for p in handle.spec(model).params]


def robot_of(model: str):
    from hapgen.derivations import puma560
    if model not in PEER_MODELS:
        raise KeyError(f"model: expected one of {sorted(PEER_MODELS)} (a DH robot), got "
                       f"{model!r}")
    return puma560.robot()


def _stale(target: Path, stamp: str) -> bool:
    s = target.with_suffix(target.suffix + ".stamp")
    return not target.exists() or not s.exists() or s.read_text() != stamp


def _mark(target: Path, stamp: str) -> None:
    target.with_suffix(target.suffix + ".stamp").write_text(stamp)


# -- the CasADi SX peer ----------------------------------------------------------------

def build_sx_peer(model: str, out_dir: Path) -> tuple[Path, dict]:
    """(library, {function: casadi.Function}) of the SX peer of ``model``."""
    import casadi
    fns = peers.casadi_functions(robot_of(model), model, struct_names(model))
    out_dir = Path(out_dir)
    lib = out_dir / f"libpeers_{model}.so"
    stamp = hashlib.sha256(("".join(f.serialize() for f in fns.values()) + casadi.__version__
                            + " ".join(C_FLAGS)).encode()).hexdigest()
    if _stale(lib, stamp):
        src, _ = peers.emit_c(fns, out_dir, f"peers_{model}")
        subprocess.run([os.environ.get("CC", "cc"), *C_FLAGS, "-shared", "-fPIC", "-o",
                        str(lib), str(src), "-lm"], check=True)
        _mark(lib, stamp)
    return lib, fns


_HARNESS_HEAD = r"""/* Our C (lib%(lib)s) against the CasADi SX peer (peers_%(model)s.c), same flags, same
 * run, interleaved batch by batch; written by codegen/bench/peers_bench.py.
 *     harness REPS < lines "FUNCTION x_1 ... x_(3n+6)", x = [q; qd; qdd or tau; F_r] */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "%(model)s.h"
#include "peers_%(model)s.h"
#define BATCHES 15
#define N %(n)d
static double now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}
static int cmp(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}
int main(int argc, char **argv)
{
    const int reps = argc > 1 ? atoi(argv[1]) : 2000;
    %(model)s_params p = %(upper)s_PARAMS_DEFAULT;
    static double w[1 << 16];
    static casadi_int iw[1 << 10];
    const double *arg[8];
    double *res[8];
    char fn[64];
    double x[3 * N + 6];
    volatile double sink = 0.0;
    while (scanf("%%63s", fn) == 1) {
        for (int i = 0; i < 3 * N + 6; ++i)
            if (scanf("%%lf", &x[i]) != 1) return 2;
        const double *q = x, *qd = x + N, *x3 = x + 2 * N, *F_r = x + 3 * N;
        double ours[N * N], peer[N * N], t_o[BATCHES], t_p[BATCHES];
        int m = N, status = 0;
        const double *in[5] = {q, qd, x3, F_r, (const double *)&p};
        int which = -1, nin = 0;
"""

_HARNESS_CASES = [
    ("inverse_dynamics", 4, "status |= {model}_inverse_dynamics(&p, q, qd, x3, F_r, ours)", "N"),
    ("coriolis_vector", 2, "status |= {model}_coriolis_vector(&p, q, qd, ours)", "N"),
    ("gravity", 1, "status |= {model}_gravity(&p, q, ours)", "N"),
    ("inertia", 1, "status |= {model}_inertia(&p, q, ours)", "N * N"),
    ("forward_dynamics", 4, "status |= {model}_forward_dynamics(&p, q, qd, x3, F_r, ours)", "N"),
]

_HARNESS_TAIL = r"""        if (which < 0) { printf("{\"function\": \"%%s\", \"error\": \"unknown\"}\n", fn); continue; }
        for (int j = 0; j < nin; ++j) arg[j] = in[j];       /* set once, outside the loop */
        arg[nin] = in[4];
        res[0] = peer;
        for (int b = -1; b < BATCHES; ++b) {
            double t0 = now_ns();
            for (int r = 0; r < reps; ++r) { OURS(which); sink = sink + ours[0]; }
            if (b >= 0) t_o[b] = (now_ns() - t0) / reps;
            t0 = now_ns();
            for (int r = 0; r < reps; ++r) { PEER(which); sink = sink + peer[0]; }
            if (b >= 0) t_p[b] = (now_ns() - t0) / reps;
        }
        OURS(which);
        PEER(which);
        double diff = 0.0, scale = 0.0;
        for (int i = 0; i < m; ++i) {
            diff = fmax(diff, fabs(ours[i] - peer[i]));   /* H symmetric: layouts agree */
            scale = fmax(scale, fabs(ours[i]));
        }
        qsort(t_o, BATCHES, sizeof *t_o, cmp);
        qsort(t_p, BATCHES, sizeof *t_p, cmp);
        printf("{\"function\": \"%%s\", \"status\": %%d, \"ours_ns\": %%.1f, \"ours_ns_min\": %%.1f, "
               "\"ours_ns_max\": %%.1f, \"peer_ns\": %%.1f, \"peer_ns_min\": %%.1f, "
               "\"peer_ns_max\": %%.1f, \"max_abs_diff\": %%.3e, \"max_abs_output\": %%.3e}\n",
               fn, status, t_o[BATCHES / 2], t_o[0], t_o[BATCHES - 1], t_p[BATCHES / 2], t_p[0],
               t_p[BATCHES - 1], diff, scale);
        fflush(stdout);
    }
    return 0;
}
"""


def _harness_source(model: str, n: int) -> str:
    ours, peer, sel = [], [], []
    for k, (fname, nin, call, size) in enumerate(_HARNESS_CASES):
        sel.append(f'        if (!strcmp(fn, "{fname}")) '
                   f'{{ which = {k}; m = {size}; nin = {nin}; }}')
        ours.append(f"    case {k}: {call.format(model=model)}; break;")
        peer.append(f"    case {k}: {model}_{fname}_peer(arg, res, iw, w, 0); break;")
    macros = ("#define OURS(k) do { switch (k) {\\\n" + "\\\n".join(ours) + "\\\n} } while (0)\n"
              "#define PEER(k) do { switch (k) {\\\n" + "\\\n".join(peer)
              + "\\\n} } while (0)\n")
    head = _HARNESS_HEAD % {"model": model, "upper": model.upper(), "n": n,
                            "lib": f"hapgen_{model}.so"}
    return head + "\n".join(sel) + "\n" + macros + _HARNESS_TAIL % {}


def build_harness(model: str, build_dir: Path, out_dir: Path) -> Path:
    """The timing executable of our C against the SX peer (see the module docstring)."""
    from hapgen.codegen.paths import GENERATED
    lib, _ = build_sx_peer(model, out_dir)
    out_dir, build_dir = Path(out_dir), Path(build_dir).resolve()
    src = out_dir / f"peers_bench_{model}.c"
    text = _harness_source(model, robot_of(model).n)
    exe = out_dir / f"peers_bench_{model}"
    ours = build_dir / f"libhapgen_{model}.so"
    stamp = hashlib.sha256((text + lib.with_suffix(".so.stamp").read_text()
                            + str(ours.stat().st_mtime)).encode()).hexdigest()
    if _stale(exe, stamp):
        src.write_text(text)
        subprocess.run([os.environ.get("CC", "cc"), *C_FLAGS, "-o", str(exe), str(src),
                        f"-I{GENERATED / model}", f"-I{out_dir}", str(ours), str(lib),
                        f"-Wl,-rpath,{build_dir}:{out_dir.resolve()}", "-lm"], check=True)
        _mark(exe, stamp)
    return exe


def _lines(function_points) -> str:
    return "".join(f"{fn} " + " ".join(repr(float(v)) for v in x) + "\n"
                   for fn, x in function_points)


def pack(n: int, inputs) -> np.ndarray:
    """[q; qd; qdd or tau; F_r] (3n + 6) from the spec inputs of a peer function."""
    x = np.zeros(3 * n + 6)
    for k, a in enumerate(inputs):
        a = np.asarray(a, float).reshape(-1)
        x[k * n:k * n + a.size] = a
    return x


def harness_run(exe: Path, function_points, reps: int) -> list[dict]:
    run = subprocess.run([str(exe), str(reps)], input=_lines(function_points), check=True,
                         capture_output=True, text=True)
    return [json.loads(s) for s in run.stdout.splitlines() if s.strip()]


# -- Pinocchio C++ ------------------------------------------------------------------------

def cmeel_prefix() -> Path | None:
    """The ``cmeel.prefix`` directory the ``pin`` wheel installs into, or None."""
    spec = importlib.util.find_spec("pinocchio")
    if spec is None or not spec.origin:
        return None
    for parent in Path(spec.origin).resolve().parents:
        if parent.name == "cmeel.prefix":
            return parent
    return None


def _eigen_include(prefix: Path) -> Path | None:
    for d in (prefix / "include" / "eigen3", Path("/usr/include/eigen3"),
              Path("/usr/local/include/eigen3")):
        if (d / "Eigen" / "Core").exists():
            return d
    return None


def model_file_text(robot) -> str:
    """The robot in the format pinocchio_bench.cpp reads (its header): joint placements
    from peers.tree, each link's COM and inertia moved into its joint frame."""
    joints, (rf, pf) = peers.tree(robot)
    rows = [str(robot.n)]
    for i, (r, p, r_link, p_link) in enumerate(joints):
        c = r_link @ np.array(robot.com[i], float) + np.array(p_link, float)
        ic = r_link @ peers._inertia_matrix(robot.inertia[i]) @ r_link.T
        six = [ic[0, 0], ic[1, 1], ic[2, 2], ic[0, 1], ic[1, 2], ic[0, 2]]
        nums = [*np.ravel(r), *p, robot.mass[i], *c, *six, robot.armature[i],
                robot.viscous_pos[i], robot.viscous_neg[i], robot.coulomb_pos[i],
                robot.coulomb_neg[i]]
        rows.append(" ".join(repr(float(v)) for v in nums))
    rows.append(" ".join(repr(float(v)) for v in [*np.ravel(rf), *pf]))
    rows.append(f"{float(robot.gravity)!r} {float(robot.friction_velocity)!r}")
    return "\n".join(rows) + "\n"


def build_pinocchio(out_dir: Path) -> tuple[Path | None, str]:
    """(executable, "") or (None, the reason it is not built)."""
    prefix = cmeel_prefix()
    if prefix is None:
        return None, "the pin wheel (pinocchio, cmeel.prefix) is not installed"
    if not (prefix / "include" / "pinocchio" / "algorithm" / "aba.hpp").exists():
        return None, f"no Pinocchio C++ headers under {prefix}/include"
    if not (prefix / "include" / "boost").exists():
        return None, f"no boost headers under {prefix}/include (cmeel-boost)"
    eigen = _eigen_include(prefix)
    if eigen is None:
        return None, "no Eigen headers (cmeel.prefix/include/eigen3 or /usr/include/eigen3)"
    cxx = os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")
    if not cxx:
        return None, "no C++ compiler (g++ or c++) on PATH"
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    exe = out_dir / "pinocchio_bench"
    cmd = [cxx, *CXX_FLAGS, *PIN_DEFINES, f"-I{prefix / 'include'}",
           f"-I{prefix / 'include' / 'pinocchio' / 'deprecated'}", f"-I{eigen}",
           str(PIN_SOURCE), "-o", str(exe)]
    stamp = hashlib.sha256((PIN_SOURCE.read_text() + " ".join(cmd)).encode()).hexdigest()
    if _stale(exe, stamp):
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode:
            first = next((s for s in run.stderr.splitlines() if "error" in s),
                         run.stderr.strip()[:200])
            return None, f"{Path(cxx).name} failed: {first.strip()[:300]}"
        _mark(exe, stamp)
    return exe, ""


def pinocchio_run(exe: Path, robot, function_points, reps: int, out_dir: Path) -> list[dict]:
    """One dict per (function, x): ns, ns_min, ns_max (None when reps is 0) and ``out``
    (the spec's output, H as n x n)."""
    path = Path(out_dir) / f"pinocchio_{robot.name}.model"
    path.write_text(model_file_text(robot))
    run = subprocess.run([str(exe), str(path), str(max(reps, 1))],
                         input=_lines(function_points), check=True, capture_output=True,
                         text=True)
    rows = [json.loads(s) for s in run.stdout.splitlines() if s.strip()]
    n = robot.n
    for r in rows:
        out = np.array(r["out"], float)
        r["out"] = out.reshape(n, n).T if r["function"] == "inertia" else out   # column-major
    return rows


# -- rows of the speed-against-error report (codegen/bench/measure.py) ---------------------

SX_BACKEND, PIN_BACKEND = "SX peer (C)", "Pinocchio C++"
TIMING = {
    SX_BACKEND: "CasADi SX RNEA / CRBA / ABA (codegen/bench/peers.py; its parameter vector the "
                "model's struct, the other parameters folded in) through CasADi's C generator, cc -O3 "
                "-DNDEBUG; timed by peers_bench_<model> interleaved batch by batch with our C "
                "(linked as bench_<model> links it) at the first error point: 15 batches of "
                "REPS calls; median, fastest, slowest batch",
    PIN_BACKEND: "runtime/reference/pinocchio_bench.cpp (g++ -O3 -DNDEBUG, header-only "
                 "Pinocchio of the pin wheel): rnea (+ friction, flange wrench as fext), "
                 "rnea at qdd = 0 without gravity, computeGeneralizedGravity, crba (+ lower "
                 "triangle), aba (fext); 15 batches of REPS calls at the first error point; "
                 "errors from the same binary's outputs",
}


class Peers:
    """The two peers of one robot model, built once; :meth:`rows` measures one function."""

    def __init__(self, model: str, build_dir: Path, log=print):
        self.model, self.robot = model, robot_of(model)
        out = Path(build_dir) / "peers"
        self.out = out
        self.exe = build_harness(model, build_dir, out)
        lib, self.fns = build_sx_peer(model, out)
        self.sx = peers.CasadiPeer(self.robot, model, struct_names(model), library=lib)
        self.pin_exe, self.pin_reason = build_pinocchio(out)
        if self.pin_exe is None:
            log(f"{model}: Pinocchio C++ not built: {self.pin_reason}")

    def rows(self, f, pts, refs, skipped, reps) -> list[dict]:
        from hapgen.codegen.bench.rows import rel_error, row as _row, worst_error as _worst
        nan3 = (float("nan"),) * 3
        n, fname = self.robot.n, f.name
        if not pts:
            return [_row(self.model, fname, b, note="no error point") for b in
                    (SX_BACKEND, PIN_BACKEND)]
        err, refused = _worst(self.sx.call, fname, pts, refs)
        h = harness_run(self.exe, [(fname, pack(n, pts[0]))], reps)[0]
        fn = self.fns[fname]
        sx = _row(self.model, fname, SX_BACKEND, (h["peer_ns"], h["peer_ns_min"],
                                                  h["peer_ns_max"]), err, arithmetic(fn),
                  len(pts), skipped, refused, 15 * reps,
                  f"{fn.n_instructions()} CasADi instructions")
        sx["ours_ns_same_run"], sx["ours_ns_same_run_min"] = h["ours_ns"], h["ours_ns_min"]
        if self.pin_exe is None:
            pin = _row(self.model, fname, PIN_BACKEND, nan3, note=f"not built: "
                       f"{self.pin_reason}")
        else:
            outs = pinocchio_run(self.pin_exe, self.robot, [(fname, pack(n, x)) for x in pts],
                                 1, self.out)
            worst = max(rel_error([o["out"]], y) for o, y in zip(outs, refs))
            t = pinocchio_run(self.pin_exe, self.robot, [(fname, pack(n, pts[0]))], reps,
                              self.out)[0]
            pin = _row(self.model, fname, PIN_BACKEND, (t["ns"], t["ns_min"], t["ns_max"]),
                       worst, None, len(pts), skipped, 0, 15 * reps)
            pin["ours_ns_same_run"], pin["ours_ns_same_run_min"] = h["ours_ns"], h["ours_ns_min"]
        return [sx, pin]


def arithmetic(fn) -> int:
    return peers.arithmetic_ops(fn)


def _ratio(a, b) -> str:
    return f"{a / b:.3g}" if a == a and b == b and b > 0 else "-"


def peers_table(rows: list[dict], model: str) -> str:
    """Markdown: per function, our C against the SX peer and Pinocchio C++ (ns, ratio
    ours / peer with ours from the same harness run as the SX peer, operation counts,
    errors)."""
    sel = [r for r in rows if r["model"] == model]
    by = {(r["function"], r["backend"]): r for r in sel}
    funcs = [f for f in peers.FUNCTIONS if (f, SX_BACKEND) in by]
    if not funcs:
        return ""
    lines = ["| function | our form | ours ns (same run) | SX peer ns | Pinocchio C++ ns | "
             "ours / SX peer | ours / Pinocchio | same, fastest batches | ours ops | SX peer "
             "ops | ours err | SX peer err | Pinocchio err |", "|" + "---|" * 13]
    notes = []
    for f in funcs:
        o, s, p = by.get((f, "our C")), by[(f, SX_BACKEND)], by[(f, PIN_BACKEND)]
        ours = s.get("ours_ns_same_run", float("nan"))
        fast = s.get("ours_ns_same_run_min", float("nan"))    # least disturbed by load
        fmt = (lambda v: "-" if v != v else f"{v:.4g}")
        err = (lambda r: "-" if r is None or r["worst_rel_err"] != r["worst_rel_err"]
               else f"{r['worst_rel_err']:.1e}")
        lines.append(f"| {f} | {form(model, f)} | {fmt(ours)} | {fmt(s['ns_median'])} | "
                     f"{fmt(p['ns_median'])} | "
                     f"{_ratio(ours, s['ns_median'])} | {_ratio(ours, p['ns_median'])} | "
                     f"{_ratio(fast, s['ns_min'])}, {_ratio(fast, p['ns_min'])} | "
                     f"{(o or {}).get('ops') or '-'} | {s['ops']} | {err(o)} | {err(s)} | "
                     f"{err(p)} |")
        if p["note"]:
            notes.append(f"{f} (Pinocchio C++): {p['note']}")
    return "\n".join(lines + ([""] + [f"- {n}" for n in sorted(set(notes))] if notes else []))


def bench_rows(model: str, build_dir: Path, reps: int, seed: int = 0, log=print) -> list[dict]:
    """`hapgen bench`: per peer function at one seeded domain point (q in [-pi, pi] rad,
    qd in [-2, 2] rad/s, qdd in [-5, 5] rad/s^2, tau and F_r in [-20, 20]): ns of our C and
    the SX peer (same harness, interleaved) and of Pinocchio C++, operation counts, and the
    largest output differences from our C."""
    pe = Peers(model, build_dir, log)
    n = pe.robot.n
    rng = np.random.default_rng(seed)
    x = np.concatenate([rng.uniform(-np.pi, np.pi, n), rng.uniform(-2, 2, n),
                        rng.uniform(-5, 5, n), rng.uniform(-20, 20, 6)])
    x3 = {f: x if "qdd" in ins else np.concatenate([x[:2 * n], 4 * x[2 * n:3 * n], x[3 * n:]])
          for f, ins in peers.FUNCTIONS.items()}          # tau in [-20, 20] for FD
    pts = [(f, x3[f]) for f in peers.FUNCTIONS]
    h = {r["function"]: r for r in harness_run(pe.exe, pts, reps)}
    p = ({r["function"]: r for r in pinocchio_run(pe.pin_exe, pe.robot, pts, reps, pe.out)}
         if pe.pin_exe is not None else {})
    from hapgen.codegen import handle
    ours = handle.load(model, build_dir, rebuild=False)
    rows = []
    for f, ins in peers.FUNCTIONS.items():
        args = [x3[f][k * n:(k + 1) * n] if k < 3 else x3[f][3 * n:] for k in range(len(ins))]
        y = ours.call(f, *args)[0]
        r = {"model": model, "function": f, "ours_ns": h[f]["ours_ns"],
             "sx_ns": h[f]["peer_ns"], "sx_ops": arithmetic(pe.fns[f]),
             "sx_diff": h[f]["max_abs_diff"], "max_abs_output": h[f]["max_abs_output"],
             "pin_ns": p[f]["ns"] if p else None,
             "pin_diff": float(np.abs(p[f]["out"] - y).max()) if p else None,
             "pin_note": "" if p else f"not built: {pe.pin_reason}"}
        rows.append(r)
    return rows


def form(model: str, function: str) -> str:
    """The computational form of our generated function, from its spec's documentation
    ("by recursive Newton-Euler", "by the composite-rigid-body algorithm", ...)."""
    from hapgen.codegen import handle
    doc = handle.spec(model).function(function).doc
    m = re.search(r"(?:, | )(by|from) (.+?)\.(?:\s|$)", doc)
    return f"{m.group(1)} {m.group(2)}" if m else "closed form"


def bench_table(rows: list[dict], ours_ops=None) -> str:
    """Markdown of :func:`bench_rows`; ``ours_ops``: {(model, function): our op count}."""
    ours_ops = ours_ops or {}
    lines = ["| model | function | our form | ours ns | SX peer ns | Pinocchio C++ ns | "
             "ours / SX | ours / Pinocchio | ours ops | SX peer ops | max abs diff SX | max "
             "abs diff Pinocchio | max abs output |", "|" + "---|" * 13]
    for r in rows:
        pin_ns = r["pin_ns"] if r["pin_ns"] is not None else float("nan")
        pin_cell = f"{pin_ns:.0f}" if r["pin_ns"] is not None else r["pin_note"]
        pdiff = f"{r['pin_diff']:.1e}" if r["pin_diff"] is not None else "-"
        lines.append(f"| {r['model']} | {r['function']} | {form(r['model'], r['function'])} | "
                     f"{r['ours_ns']:.0f} | "
                     f"{r['sx_ns']:.0f} | {pin_cell} | {_ratio(r['ours_ns'], r['sx_ns'])} | "
                     f"{_ratio(r['ours_ns'], pin_ns)} | "
                     f"{ours_ops.get((r['model'], r['function']), '-')} | {r['sx_ops']} | "
                     f"{r['sx_diff']:.1e} | "
                     f"{pdiff} | {r['max_abs_output']:.1e} |")
    return "\n".join(lines)
