"""The dumbbell's runs: each constraint mode as a model of its own on the hybrid C module
(bilateral, drift correction off, drift()'s seeded start), one run of T with its energy and
constraint drift, and the C-loop and ctypes timings of dbh_step."""
from __future__ import annotations

import copy
import ctypes as C
import math
import time

import numpy as np

from hapgen.codegen.paths import BUILD

from .build import timing_loop
from .settings import DRIFT_SEED, G_CONTACT, RHS_PER_STEP, Settings, n_steps

_CACHE: dict = {}     # per process: the base Hybrid and evaluator, the starts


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
    loop = timing_loop(build_dir)
    contact = bool(DMODES[mode].contacts)
    n = n_steps(T, h)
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
    loop = timing_loop(build_dir)
    n = n_steps(T, h)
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

