"""The PUMA 560 plant: the generated forward dynamics, H, Hdot, inverse dynamics and
potential energy through ctypes (friction zero, zero torque, no wrench), one run of T with
its energy drift and the calls of each generated function, and the Python loop's timing."""
from __future__ import annotations

import ctypes as C
import json
import math
import time
from types import SimpleNamespace

import numpy as np

from hapgen.codegen.paths import BUILD, GENERATED

from .methods import EXPLICIT, IterationError, implicit_midpoint_step
from .settings import (FRICTION_PREFIXES, PLANT, PLANT_FUNCTIONS, PLANT_INTEGRATORS,
                       PLANT_Q0, PLANT_QD0, RHS_PER_STEP, Settings, n_steps)

_CACHE: dict = {}     # per process: the Plant of each build directory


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
    n = n_steps(T, h)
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
    m = min(n_steps(T, h), s_cfg.py_timed_steps)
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

