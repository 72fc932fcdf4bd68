"""`hapgen bench` for the URDF models: our C against the CasADi SX recursion of the same
robot through CasADi's C (``urdf_peers.casadi_functions``: RNEA, C qd, g, CRBA, ABA, and
CasADi's AD of RNEA and ABA for the derivatives) and Pinocchio C++
(``runtime/reference/pinocchio_bench.cpp``: rnea, crba, aba, computeRNEADerivatives,
computeABADerivatives), same flags (``cc -O3 -DNDEBUG``), same machine, same input.

Ours and the SX peer are timed by one harness, interleaved batch by batch (15 batches of
REPS calls; median, fastest, slowest); Pinocchio by its own binary at the same point.  The
two binaries run alternately ROUNDS times per function and each figure is the fastest of
its rounds' medians: on a shared machine a slow spell then slows one round of one binary,
not the ratio.
Errors: the worst over seeded states of max|y - y_ref| / max|y_ref| against Pinocchio's
Python bindings on the same URDF (``urdf_peers.PinocchioURDF``).
"""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
from pathlib import Path

import numpy as np

from hapgen.codegen.bench import peers, peers_bench, urdf_peers
from hapgen.codegen.paths import GENERATED
from hapgen.codegen.reports import markdown_table, write_json

ROUNDS = 3          # alternating runs of our harness and Pinocchio's, per function

# function: (spec inputs after the parameters, output sizes in units of n)
CASES = {
    "inverse_dynamics": (("q", "qd", "qdd", "F_r"), ("N",)),
    "coriolis_vector": (("q", "qd"), ("N",)),
    "gravity": (("q",), ("N",)),
    "inertia": (("q",), ("N * N",)),
    "forward_dynamics": (("q", "qd", "tau", "F_r"), ("N",)),
    "inverse_dynamics_derivatives": (("q", "qd", "qdd", "F_r"), ("N * N", "N * N")),
    "forward_dynamics_derivatives": (("q", "qd", "tau", "F_r"), ("N * N", "N * N", "N * N")),
}
_C_NAME = {"q": "q", "qd": "qd", "qdd": "x3", "tau": "x3", "F_r": "F_r"}

_HEAD = r"""/* Our C (libhapgen_%(model)s.so) against the CasADi SX peer (peers_%(model)s.c), same
 * flags, same run, interleaved batch by batch; written by codegen/bench/urdf_bench.py.
 *     harness REPS < lines "FUNCTION x_1 ... x_(3n+6)", x = [q; qd; qdd or tau; F_r] */
#define _POSIX_C_SOURCE 199309L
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
static double w[1 << 20];
static casadi_int iw[1 << 12];
int main(int argc, char **argv)
{
    const int reps = argc > 1 ? atoi(argv[1]) : 2000;
    %(model)s_params p = %(upper)s_PARAMS_DEFAULT;
    const double *arg[8];
    double *res[8];
    char fn[64];
    double x[3 * N + 6];
    static double o0[N * N], o1[N * N], o2[N * N], r0[N * N], r1[N * N], r2[N * N];
    volatile double sink = 0.0;
    res[0] = r0; res[1] = r1; res[2] = r2;
    while (scanf("%%63s", fn) == 1) {
        for (int i = 0; i < 3 * N + 6; ++i)
            if (scanf("%%lf", &x[i]) != 1) return 2;
        const double *q = x, *qd = x + N, *x3 = x + 2 * N, *F_r = x + 3 * N;
        double t_o[BATCHES], t_p[BATCHES];
        int status = 0, which = -1;
"""

_TAIL = r"""        if (which < 0) { printf("{\"function\": \"%%s\", \"error\": \"unknown\"}\n", fn); continue; }
        for (int b = -1; b < BATCHES; ++b) {
            double t0 = now_ns();
            for (int r = 0; r < reps; ++r) { OURS(which); sink = sink + o0[0]; }
            if (b >= 0) t_o[b] = (now_ns() - t0) / reps;
            t0 = now_ns();
            for (int r = 0; r < reps; ++r) { PEER(which); sink = sink + r0[0]; }
            if (b >= 0) t_p[b] = (now_ns() - t0) / reps;
        }
        qsort(t_o, BATCHES, sizeof *t_o, cmp);
        qsort(t_p, BATCHES, sizeof *t_p, cmp);
        printf("{\"function\": \"%%s\", \"status\": %%d, \"ours_ns\": %%.1f, \"ours_ns_min\": %%.1f, "
               "\"ours_ns_max\": %%.1f, \"peer_ns\": %%.1f, \"peer_ns_min\": %%.1f, "
               "\"peer_ns_max\": %%.1f}\n", fn, status, t_o[BATCHES / 2], t_o[0],
               t_o[BATCHES - 1], t_p[BATCHES / 2], t_p[0], t_p[BATCHES - 1]);
        fflush(stdout);
    }
    return 0;
}
"""


def harness_source(model: str, n: int) -> str:
    sel, ours, peer = [], [], []
    for k, (fname, (inputs, outs)) in enumerate(CASES.items()):
        sel.append(f'        if (!strcmp(fn, "{fname}")) which = {k};')
        args = ", ".join(_C_NAME[a] for a in inputs)
        res = ", ".join(f"o{i}" for i in range(len(outs)))
        ours.append(f"    case {k}: status |= {model}_{fname}(&p, {args}, {res}); break;")
        sets = " ".join(f"arg[{i}] = {_C_NAME[a]};" for i, a in enumerate(inputs))
        peer.append(f"    case {k}: {sets} arg[{len(inputs)}] = (const double *)&p; "
                    f"{model}_{fname}_peer(arg, res, iw, w, 0); break;")
    macros = ("#define OURS(k) do { switch (k) {\\\n" + "\\\n".join(ours) + "\\\n} } while (0)\n"
              "#define PEER(k) do { switch (k) {\\\n" + "\\\n".join(peer)
              + "\\\n} } while (0)\n")
    return (_HEAD % {"model": model, "upper": model.upper(), "n": n} + "\n".join(sel) + "\n"
            + macros + _TAIL % {})


def chain_of(model: str):
    from hapgen.derivations import urdf_model, urdf_robot
    entry = urdf_model.registry()[model.removesuffix("_folded")]
    return entry["urdf"], urdf_robot.load(entry["urdf"], entry["tip"])


def build(model: str, build_dir: Path, out_dir: Path):
    """(harness executable, SX peer library, {function: casadi.Function})."""
    import casadi
    _, uc = chain_of(model)
    fns = urdf_peers.casadi_functions(uc, model, peers_bench.struct_names(model))
    out_dir, build_dir = Path(out_dir), Path(build_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    lib = out_dir / f"libpeers_{model}.so"
    stamp = hashlib.sha256(("".join(f.serialize() for f in fns.values()) + casadi.__version__
                            + " ".join(peers_bench.C_FLAGS)).encode()).hexdigest()
    if peers_bench._stale(lib, stamp):
        src, _ = peers.emit_c(fns, out_dir, f"peers_{model}")
        subprocess.run([os.environ.get("CC", "cc"), *peers_bench.C_FLAGS, "-shared", "-fPIC",
                        "-o", str(lib), str(src), "-lm"], check=True)
        peers_bench._mark(lib, stamp)
    text = harness_source(model, uc.n)
    exe = out_dir / f"urdf_bench_{model}"
    ours = build_dir / f"libhapgen_{model}.so"
    stamp = hashlib.sha256((text + lib.with_suffix(".so.stamp").read_text()
                            + str(ours.stat().st_mtime)).encode()).hexdigest()
    if peers_bench._stale(exe, stamp):
        src = out_dir / f"urdf_bench_{model}.c"
        src.write_text(text)
        subprocess.run([os.environ.get("CC", "cc"), *peers_bench.C_FLAGS, "-o", str(exe),
                        str(src), f"-I{GENERATED / model}", f"-I{out_dir}", str(ours), str(lib),
                        f"-Wl,-rpath,{build_dir}:{out_dir.resolve()}", "-lm"], check=True)
        peers_bench._mark(exe, stamp)
    return exe, lib, fns


def _pin_run(exe, model_file, n, function_points, reps) -> list[dict]:
    run = subprocess.run([str(exe), str(model_file), str(max(reps, 1))],
                         input=peers_bench._lines(function_points), check=True,
                         capture_output=True, text=True)
    return [json.loads(s) for s in run.stdout.splitlines() if s.strip()]


def model_file_text(uc) -> str:
    """The chain in the format of pinocchio_bench.cpp (revolute-z joints)."""
    rows = [str(uc.n)]
    for i in range(uc.n):
        b = uc.bodies[i]
        ii = b.inertia
        six = [ii[0, 0], ii[1, 1], ii[2, 2], ii[0, 1], ii[1, 2], ii[0, 2]]
        nums = [*np.ravel(uc.rots[i]), *uc.poss[i], b.mass, *b.com, *six, 0.0, uc.damping[i],
                uc.damping[i], uc.friction[i], -uc.friction[i]]
        rows.append(" ".join(repr(float(v)) for v in nums))
    rows.append(" ".join(repr(float(v)) for v in [*np.ravel(uc.flange_rot), *uc.flange_pos]))
    rows.append("9.81 0.001")
    return "\n".join(rows) + "\n"


def _pin_outputs(out, fname, n):
    """Pinocchio C++'s matrices (in Data's storage order: H column-major, the derivatives
    row-major) as the spec's outputs."""
    out = np.asarray(out, float)
    if fname == "inertia":
        return [out.reshape(n, n).T]
    if fname.endswith("_derivatives"):
        return [m.reshape(n, n) for m in np.split(out, len(out) // (n * n))]
    return [out]


def states(n_states, n, seed=5):
    rng = np.random.default_rng(seed)
    return [{"q": rng.uniform(-np.pi, np.pi, n), "qd": rng.uniform(-2, 2, n),
             "qdd": rng.uniform(-5, 5, n), "tau": rng.uniform(-20, 20, n),
             "F_r": rng.uniform(-20, 20, 6)} for _ in range(n_states)]


def bench_rows(model: str, build_dir: Path, reps: int, n_err: int = 50) -> list[dict]:
    """Per function: ns of ours / SX peer (same run) / Pinocchio C++, operation counts,
    and the worst relative error of each against Pinocchio (Python) on the same URDF."""
    import casadi as ca

    from hapgen.codegen import handle
    urdf, uc = chain_of(model)
    n = uc.n
    out = Path(build_dir) / "peers"
    exe, lib, fns = build(model, build_dir, out)
    pin_exe, reason = peers_bench.build_pinocchio(out)
    model_file = out / f"pinocchio_{model}.model"
    model_file.write_text(model_file_text(uc))
    ref = urdf_peers.PinocchioURDF(urdf, uc)
    ours = handle.load(model, build_dir, rebuild=False)
    spec = ours.spec
    sx = {k: ca.external(f.name(), str(lib)) for k, f in fns.items()}
    pvec = np.array([p.default for p in spec.params], float)
    pts = states(n_err, n)
    rows = []
    for fname, (inputs, _) in CASES.items():
        packed = [peers_bench.pack(n, [x[a] for a in inputs]) for x in pts]
        h, t_pin = _timed_rounds(exe, pin_exe, model_file, n, fname, packed[0], reps)
        err_o = err_s = err_p = 0.0
        pin_rows = (_pin_run(pin_exe, model_file, n,
                                                   [(fname, x) for x in packed], 1)
                    if pin_exe else None)
        for k, x in enumerate(pts):
            args = [x[a] for a in inputs]
            y = ref.call(fname, *args)
            o = ours.call(fname, *args)
            res = sx[fname](*args, pvec)
            s = [v.full() if v.size2() > 1 else v.full().reshape(-1)
                 for v in (res if isinstance(res, (list, tuple)) else [res])]
            err_o = max(err_o, *(peers_bench_rel(a, b) for a, b in zip(o, y)))
            err_s = max(err_s, *(peers_bench_rel(a, b) for a, b in zip(s, y)))
            if pin_rows:
                p_out = _pin_outputs(pin_rows[k]["out"], fname, n)
                err_p = max(err_p, *(peers_bench_rel(a, b) for a, b in zip(p_out, y)))
        rows.append({
            "model": model, "function": fname, "status": h["status"],
            "ours_ns": h["ours_ns"], "ours_ns_min": h["ours_ns_min"],
            "peer_ns": h["peer_ns"], "peer_ns_min": h["peer_ns_min"],
            "pin_ns": t_pin["ns"] if t_pin else float("nan"),
            "pin_ns_min": t_pin["ns_min"] if t_pin else float("nan"),
            "ours_ops": ours_ops(spec, fname), "peer_ops": peers.arithmetic_ops(fns[fname]),
            "ours_err": err_o, "peer_err": err_s, "pin_err": err_p if pin_exe else float("nan"),
            "pin_note": reason})
    return rows


def _timed_rounds(exe, pin_exe, model_file, n, fname, point, reps):
    """Our harness (ours and the SX peer) and Pinocchio's, run alternately ROUNDS times at
    ``point``: each figure the fastest of its rounds (the harness's row with the fastest
    median of ours, the SX peer's fastest median beside it)."""
    rounds, pins = [], []
    for _ in range(ROUNDS):
        rounds.append(peers_bench.harness_run(exe, [(fname, point)], reps)[0])
        if pin_exe:
            pins.append(_pin_run(pin_exe, model_file, n, [(fname, point)], reps)[0])
    h = dict(min(rounds, key=lambda r: r["ours_ns"]))
    for key in ("peer_ns", "peer_ns_min", "ours_ns_min"):
        h[key] = min(r[key] for r in rounds)
    t_pin = None
    if pins:
        t_pin = {"ns": min(p["ns"] for p in pins), "ns_min": min(p["ns_min"] for p in pins)}
    return h, t_pin


def peers_bench_rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def ours_ops(spec, fname) -> int:
    import sympy as sp
    f = spec.function(fname)
    return int(sum(sp.count_ops(e) for _, e in f.locals)
               + sum(sp.count_ops(e) for o in f.outputs for e in o.exprs))


def table(rows: list[dict]) -> str:
    head = ["model", "function", "ours ns", "SX peer ns", "Pinocchio C++ ns", "ours / SX",
            "Pinocchio / ours", "ours ops", "SX ops", "ours err", "SX err", "Pinocchio err"]
    return markdown_table(head, (
        [r["model"], r["function"], f"{r['ours_ns']:.0f}", f"{r['peer_ns']:.0f}",
         f"{r['pin_ns']:.0f}", f"{r['ours_ns'] / r['peer_ns']:.2f}",
         f"{r['pin_ns'] / r['ours_ns']:.1f}", r["ours_ops"], r["peer_ops"],
         f"{r['ours_err']:.1e}", f"{r['peer_err']:.1e}", f"{r['pin_err']:.1e}"]
        for r in rows)) + "\n"


def main(argv=None) -> int:
    """``python3 -m hapgen.codegen.bench.urdf_bench --model ur5 [--reps R]``."""
    import argparse

    from hapgen.codegen import handle
    from hapgen.codegen.paths import BUILD
    ap = argparse.ArgumentParser(prog="hapgen.codegen.bench.urdf_bench", description=main.__doc__)
    ap.add_argument("--model", action="append", required=True)
    ap.add_argument("--reps", type=int, default=2000)
    args = ap.parse_args(argv)
    handle.build(targets=[f"hapgen_{m}" for m in args.model])
    rows = [r for m in args.model for r in bench_rows(m, BUILD, args.reps)]
    (BUILD / "bench").mkdir(parents=True, exist_ok=True)
    write_json(BUILD / "bench" / "urdf_peers.json", rows)     # no Pinocchio: null
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
