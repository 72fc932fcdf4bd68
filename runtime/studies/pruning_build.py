"""The pruned model as C: emitted through the generator, compiled, and called on many points.

:func:`build_pruned` emits a pruned model's spec, header and C as ``hapgen regenerate``
would (from the spec file) and compiles it with ``cc``; :func:`full_library` compiles the
committed generated C of the full model the same way, so that both are timed alike.
:class:`Runner` calls a generated function through a C function pointer, many points per
ctypes call, and times it in C.  Compiled libraries are cached in directories named by
the spec hash.
"""
from __future__ import annotations

import ctypes
import subprocess
import time
from pathlib import Path

import numpy as np

from hapgen.derivations.joint_workspace import NJ
from hapgen.derivations.reduction import PrunedModel
from hapgen.derivations.spec import ModelSpec

C_FLAGS = ["-O2", "-std=c99", "-shared", "-fPIC"]


def emit(spec: ModelSpec, out_dir: Path) -> tuple[Path, Path, dict]:
    """Write <name>.spec.json, <name>.h and <name>.c into out_dir through the generator
    (the C is rendered from the spec file, as ``hapgen regenerate`` does); return the spec
    path, the C path and {function: operations after CSE} as the generator counts them."""
    from hapgen.codegen import c_backend, generate
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    spec_path = out_dir / f"{spec.name}.spec.json"
    spec_path.write_text(generate.spec_document(spec))
    loaded = generate.load_spec(spec_path)
    files = c_backend.render(loaded, loaded.hash(), f"{spec_path.name}")
    for name in (f"{spec.name}.h", f"{spec.name}.c"):      # the bench needs CasADi: skip
        (out_dir / name).write_text(files[name])
    c_path = out_dir / f"{spec.name}.c"
    return spec_path, c_path, operation_counts(c_path.read_text(), spec.name)


def operation_counts(c_text: str, model: str) -> dict:
    """{function: n} from the generator's '<model>_<f>: ...; n operations after CSE.'"""
    import re
    out = {}
    for m in re.finditer(rf"/\* {model}_(\w+): .*?; (\d+) operations after CSE\. \*/", c_text):
        out[m.group(1)] = int(m.group(2))
    return out


def compile_library(c_path: Path, lib_path: Path | None = None, log=None) -> Path:
    """cc -O2 -std=c99 -shared -fPIC; skipped when the library is newer than the source."""
    c_path = Path(c_path)
    lib = Path(lib_path) if lib_path else c_path.with_name(f"lib{c_path.stem}.so")
    if lib.exists() and lib.stat().st_mtime >= c_path.stat().st_mtime:
        return lib
    t0 = time.perf_counter()
    subprocess.run(["cc", *C_FLAGS, "-o", str(lib), str(c_path), "-lm"], check=True)
    if log:
        log(f"compiled {lib.name} in {time.perf_counter() - t0:.1f} s")
    return lib


def build_pruned(pm: PrunedModel, build_dir: Path, log=None):
    """Emit and compile; return (CEvaluator, ops, seconds to compile, spec path).  The
    directory is named by the spec hash, so an unchanged model is not rebuilt."""
    from hapgen.codegen.evaluate import CEvaluator
    spec = pm.spec()
    h = spec.hash()
    d = Path(build_dir) / f"{spec.name}_{h[:12]}"
    spec_path, c_path, ops = emit(spec, d)
    t0 = time.perf_counter()
    lib = compile_library(c_path, log=log)
    dt = time.perf_counter() - t0
    from hapgen.codegen.generate import load_spec
    return CEvaluator(load_spec(spec_path), lib), ops, dt, spec_path


def full_library(build_dir: Path, model: str = "puma560", spec: ModelSpec | None = None,
                 log=None):
    """The generated C of the full model (generated/<model>/<model>.c) compiled into
    build_dir/<model>_<hash>/ (once); returns (CEvaluator, {function: ops}, seconds spent
    compiling, 0 when cached)."""
    from hapgen.codegen import handle
    from hapgen.codegen.evaluate import CEvaluator
    from hapgen.codegen.paths import GENERATED
    spec = spec or handle.spec(model)
    d = Path(build_dir) / f"{model}_{spec.hash()[:12]}"
    d.mkdir(parents=True, exist_ok=True)
    src = GENERATED / model
    for ext in ("c", "h"):
        text = (src / f"{model}.{ext}").read_text()
        dst = d / f"{model}.{ext}"
        if not dst.exists() or dst.read_text() != text:
            dst.write_text(text)
    t0 = time.perf_counter()
    lib = compile_library(d / f"{model}.c", log=log)
    dt = time.perf_counter() - t0
    return (CEvaluator(spec, lib), operation_counts((d / f"{model}.c").read_text(), model),
            dt if dt > 0.5 else 0.0)


_HELPER = r"""
/* runtime/studies/pruning_build.py: call a generated function (by pointer) on many points,
   and time it. */
#define _POSIX_C_SOURCE 199309L
#include <stdlib.h>
#include <time.h>
typedef int (*fn1)(const void *, const double *, double *);
typedef int (*fn2)(const void *, const double *, const double *, double *);

int hd_eval(void *f, int arity, const double *p, const double *a, int na, const double *b,
            int nb, int n, double *out, int nout)
{
    int status = 0;
    for (int i = 0; i < n; ++i) {
        int s = arity == 1 ? ((fn1)f)(p, a + (size_t)i * na, out + (size_t)i * nout)
                           : ((fn2)f)(p, a + (size_t)i * na, b + (size_t)i * nb,
                                      out + (size_t)i * nout);
        if (s && !status) status = s;
    }
    return status;
}

static double now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}

/* ns per call of each of `batches` batches of `reps` calls cycling through n points. */
double hd_time(void *f, int arity, const double *p, const double *a, int na, const double *b,
               int nb, int n, int reps, int batches, double *ns, double *out)
{
    volatile double sink = 0.0;
    for (int k = 0; k < batches; ++k) {
        double t0 = now_ns();
        for (int r = 0; r < reps; ++r) {
            int i = r % n;
            if (arity == 1) ((fn1)f)(p, a + (size_t)i * na, out);
            else ((fn2)f)(p, a + (size_t)i * na, b + (size_t)i * nb, out);
            sink += out[0];
        }
        ns[k] = (now_ns() - t0) / reps;
    }
    return sink;
}
"""


class Runner:
    """Calls generated functions through C function pointers: many points per ctypes call
    (``evaluate``) and timing in C (``time``)."""

    def __init__(self, build_dir: Path):
        d = Path(build_dir)
        d.mkdir(parents=True, exist_ok=True)
        src = d / "hd_prune_helper.c"
        if not src.exists() or src.read_text() != _HELPER:
            src.write_text(_HELPER)
        self.lib = ctypes.CDLL(str(compile_library(src)))
        dp, ip, vp = ctypes.POINTER(ctypes.c_double), ctypes.c_int, ctypes.c_void_p
        self.lib.hd_eval.argtypes = [vp, ip, dp, dp, ip, dp, ip, ip, dp, ip]
        self.lib.hd_eval.restype = ctypes.c_int
        self.lib.hd_time.argtypes = [vp, ip, dp, dp, ip, dp, ip, ip, ip, ip, dp, dp]
        self.lib.hd_time.restype = ctypes.c_double

    @staticmethod
    def _args(ev, function, q, qd):
        f = ev.spec.function(function)
        ptr = ctypes.cast(getattr(ev.lib, f"{ev.spec.name}_{function}"), ctypes.c_void_p)
        p = np.ascontiguousarray(ev.param_vector(None))
        q = np.ascontiguousarray(np.atleast_2d(q), dtype=float)
        arity = len(f.inputs)
        if arity not in (1, 2) or f.inputs[0].name != "q" or (
                arity == 2 and f.inputs[1].name != "qd"):
            raise ValueError(f"{function}: only functions of (q) or (q, qd)")
        qd = np.ascontiguousarray(np.atleast_2d(qd if qd is not None else np.zeros_like(q)),
                                  dtype=float)
        return f, ptr, p, q, qd, arity

    def evaluate(self, ev, function: str, q, qd=None) -> np.ndarray:
        """(n, size) outputs of ``ev`` (a CEvaluator) at the rows of q [and qd]."""
        f, ptr, p, q, qd, arity = self._args(ev, function, q, qd)
        size = len(f.outputs[0].exprs)
        out = np.full((len(q), size), np.nan)
        dp = ctypes.POINTER(ctypes.c_double)
        st = self.lib.hd_eval(ptr, arity, p.ctypes.data_as(dp), q.ctypes.data_as(dp), NJ,
                              qd.ctypes.data_as(dp), NJ, len(q), out.ctypes.data_as(dp), size)
        if st:
            raise RuntimeError(f"{function}: status {st}")
        return out

    def time(self, ev, function: str, q, qd=None, reps: int = 2000,
             batches: int = 15) -> tuple[float, float, float]:
        """(median, fastest, slowest) ns per call over batches."""
        f, ptr, p, q, qd, arity = self._args(ev, function, q, qd)
        ns = np.zeros(batches)
        out = np.zeros(len(f.outputs[0].exprs))
        dp = ctypes.POINTER(ctypes.c_double)
        self.lib.hd_time(ptr, arity, p.ctypes.data_as(dp), q.ctypes.data_as(dp), NJ,
                         qd.ctypes.data_as(dp), NJ, len(q), max(reps // 10, 1), 1,
                         ns.ctypes.data_as(dp), out.ctypes.data_as(dp))      # warm up
        self.lib.hd_time(ptr, arity, p.ctypes.data_as(dp), q.ctypes.data_as(dp), NJ,
                         qd.ctypes.data_as(dp), NJ, len(q), reps, batches,
                         ns.ctypes.data_as(dp), out.ctypes.data_as(dp))
        return float(np.median(ns)), float(ns.min()), float(ns.max())


def default_build_dir() -> Path:
    """out/prune/build in the checkout: the cache of compiled models (named by spec hash)."""
    from hapgen.codegen.paths import ROOT
    return ROOT / "out" / "prune" / "build"


def full_evaluator(build_dir: Path | None = None, spec: ModelSpec | None = None, log=None):
    """The full puma560 C: the library `hapgen build` made, if it is there and built from
    the current spec (read only), else our own compile into ``build_dir``."""
    from hapgen.codegen import handle
    from hapgen.codegen.evaluate import CEvaluator
    spec = spec or handle.spec("puma560")
    try:
        return CEvaluator(spec, handle.library("puma560"))
    except (FileNotFoundError, RuntimeError, OSError):
        return full_library(build_dir or default_build_dir(), spec=spec, log=log)[0]
