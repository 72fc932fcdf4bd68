"""Model only what a scene needs, by accuracy: prune the PUMA 560 dynamics to a workspace.

Like the thesis' explicit PUMA model (APPENDIX), which dropped small terms, this module
drops the terms of H(q) (``inertia``), g(q) (``gravity``) and C(q, qd) qd
(``coriolis_vector``) whose bound over a scene's workspace is below a tolerance, and emits
the rest as a model of its own (``puma560_pruned``: same function names, inputs and
outputs as ``puma560``) through the existing generator (:mod:`hapgen.codegen.c_backend`).

Method
------
1. **Bake in the parameters.**  Every parameter of the ``puma560`` spec takes its default
   value (the pruned model is for the default parameters only: Armstrong's inertial
   parameters, g0 = 9.81).  The values enter as the *exact* binary values of the doubles.
2. **Expand exactly.**  Each output element becomes a polynomial: a sum of terms
   ``coefficient x product of powers of the basis functions of each joint x qd monomial``.
   The expansion evaluates the spec's own expression graph (its ordered locals) in a sparse
   polynomial ring with exact rational coefficients (``fractions.Fraction``), so there is
   no cancellation error; each kept coefficient is rounded once to a double at emission.
   The spec's expressions hold sin(q_i) and cos(q_i) only (standard DH without offsets: no
   sums of angles appear, so no ``expand_trig`` is needed).  ``sympy.expand`` does the
   same job far more slowly (see :func:`time_sympy_expand`).
3. **Basis** (``basis=``), per joint i a pair (X_i, Y_i) and the identity that removes
   X_i^2, so that every element has one canonical expansion and terms that cancel through
   sin^2 + cos^2 = 1 are merged:

   * ``"raw"``: X = sin q, Y = cos q, no identity (what ``sympy.expand`` gives);
   * ``"angles"`` (default): X, Y = sin q, cos q with Y the one whose largest |value| over
     the joint's interval is the smaller (X^2 = 1 - Y^2 removed).  On the torus scene's
     box this has 256 terms for H where the raw expansion has 17781, and 730 for C qd
     where it has 100801;
   * ``"centred"``: X = sin(q - m), Y = 1 - cos(q - m) with m the centre of the joint's
     interval (X^2 = 2Y - Y^2 removed), an expansion about the box centre.  sin m and
     cos m are exact rationals (m = 2 atan(t), t a multiple of 2^-10), so the expansion is
     still exact; but sin(m + d) has three terms, and on the PUMA boxes tried this keeps
     more terms than ``"angles"`` at every tolerance (the report compares the bases).
4. **Bound each term rigorously over the box**: |coefficient| x max over the joint's
   interval of |X^a Y^b| (:func:`trig_monomial_max`, :func:`sin_range`, :func:`cos_range`)
   x qd_max^k for each qd factor.
5. **Drop** the terms of each element in increasing order of their bound while the *sum*
   of the dropped bounds, plus 2^-53 x the sum of all bounds (the rounding of the kept
   coefficients to doubles), stays <= tol.  Hence over the whole box

       |pruned(q, qd) - full(q, qd)| <= tol   for every element,

   where both sides are the exact functions (double parameter values, double
   coefficients); floating-point evaluation adds its own round-off (about 1e-15 relative
   here) to the *measured* differences.  The bounds themselves are computed in floats and
   inflated by a relative 1e-12 to cover their own rounding.  tol = 0 keeps every term
   (the exact expansion: the full model to round-off).
6. **Outside the box nothing is claimed**: there the dropped terms are unbounded by this
   analysis (their sin/cos factors can grow towards 1, and qd is unbounded).
   :func:`check_trajectory` reports how many samples of a trajectory leave the box.

Tolerances are absolute, in the output's units (kg m^2 = N m s^2 for H, N m for g and
C qd), or (``relative=True``) relative to the output's largest |element| sampled over the
workspace (seeded random points and the box corners; the sampled maximum is <= the true
one, so the absolute tolerance used is conservative).

    python3 -m hapgen.runtime.studies.pruning --out out/prune          # the torus scene's workspace
    python3 -m hapgen.runtime.studies.pruning --scene runtime/scenes/shift_wide.toml --tol 1e-3 --tol 0

:func:`write_report` writes prune.md, prune.csv, prune.json and prune.png;
:func:`check_trajectory` evaluates a pruned and a full model along a logged trajectory;
:func:`check_scene_log` does it for a servo log (columns q1[rad]..q6[rad],
qd1[rad/s]..qd6[rad/s]).
"""
from __future__ import annotations

import argparse
import csv
import ctypes
import json
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Sequence

import numpy as np
import sympy as sp

from hapgen.derivations.spec import Argument, FunctionSpec, ModelSpec, Output, Param

NJ = 6
FUNCTIONS = ("inertia", "gravity", "coriolis_vector")
DEFAULT_TOLERANCES = (1e-1, 1e-2, 1e-3, 1e-4, 1e-6, 0.0)
BASES = ("raw", "angles", "centred")
DEFAULT_BASIS = "angles"
DEFAULT_HALF_WIDTH = 0.6      # rad, round the scene's q0
DEFAULT_QD_MAX = 1.0          # rad/s
PRUNED_NAME = "puma560_pruned"
C_FLAGS = ["-O2", "-std=c99", "-shared", "-fPIC"]
INFLATE = 1.0 + 1e-12         # relative margin on every float bound
COEF_ROUNDING = 2.0 ** -53    # relative rounding of a coefficient to a double
TOL_FLOOR = 1e-9              # where tol = 0 is plotted
_BITS = 8                     # bits per exponent in a packed monomial
_MASK = (1 << _BITS) - 1
_NVARS = 3 * NJ               # X_0..X_5, Y_0..Y_5, qd_0..qd_5
_X_HIGH = sum(((_MASK ^ 1) << (_BITS * i)) for i in range(NJ))   # X exponent >= 2 somewhere


# -- interval bounds of sin and cos -----------------------------------------------------

_TWO_PI = 2.0 * math.pi
_WIDEN = 1e-15


def _hits(lo: float, hi: float, c: float, period: float) -> bool:
    """Whether c + k period lies in [lo, hi] for some integer k."""
    k = math.ceil((lo - c) / period - 1e-12)
    return c + k * period <= hi + 1e-12


def sin_range(lo: float, hi: float) -> tuple[float, float]:
    """(min, max) of sin over [lo, hi], widened outward by 1e-15 and clipped to [-1, 1]:
    the extremes are at the ends or at pi/2 + 2 k pi (max 1) and -pi/2 + 2 k pi (min -1)."""
    if hi < lo:
        raise ValueError(f"empty interval [{lo}, {hi}]")
    if hi - lo >= _TWO_PI:
        return -1.0, 1.0
    a, b = math.sin(lo), math.sin(hi)
    mx = 1.0 if _hits(lo, hi, math.pi / 2, _TWO_PI) else max(a, b) + _WIDEN
    mn = -1.0 if _hits(lo, hi, -math.pi / 2, _TWO_PI) else min(a, b) - _WIDEN
    return max(mn, -1.0), min(mx, 1.0)


def cos_range(lo: float, hi: float) -> tuple[float, float]:
    """(min, max) of cos over [lo, hi] (extremes at 2 k pi and pi + 2 k pi), widened
    outward by 1e-15 and clipped to [-1, 1]."""
    if hi < lo:
        raise ValueError(f"empty interval [{lo}, {hi}]")
    if hi - lo >= _TWO_PI:
        return -1.0, 1.0
    a, b = math.cos(lo), math.cos(hi)
    mx = 1.0 if _hits(lo, hi, 0.0, _TWO_PI) else max(a, b) + _WIDEN
    mn = -1.0 if _hits(lo, hi, math.pi, _TWO_PI) else min(a, b) - _WIDEN
    return max(mn, -1.0), min(mx, 1.0)


def sin_abs_max(lo: float, hi: float) -> float:
    mn, mx = sin_range(lo, hi)
    return max(abs(mn), abs(mx))


def cos_abs_max(lo: float, hi: float) -> float:
    mn, mx = cos_range(lo, hi)
    return max(abs(mn), abs(mx))


def trig_monomial_max(a: int, b: int, lo: float, hi: float) -> float:
    """max over theta in [lo, hi] of |sin theta|^a |cos theta|^b (a, b >= 0 integers),
    inflated by a relative 1e-12.  The maximum of this smooth function is at an end of the
    interval or where its derivative vanishes: sin = 0 (the value 1 if a = 0, else 0),
    cos = 0 (1 if b = 0, else 0) or tan^2 = a / b (the global maximum
    (a/(a+b))^(a/2) (b/(a+b))^(b/2)), each repeating with period pi."""
    if a < 0 or b < 0:
        raise ValueError("exponents must be >= 0")
    if a == 0 and b == 0:
        return 1.0
    if hi < lo:
        raise ValueError(f"empty interval [{lo}, {hi}]")

    def f(t):
        return abs(math.sin(t)) ** a * abs(math.cos(t)) ** b
    best = max(f(lo), f(hi))
    if a == 0:
        if hi - lo >= math.pi or _hits(lo, hi, 0.0, math.pi):
            best = 1.0
    elif b == 0:
        if hi - lo >= math.pi or _hits(lo, hi, math.pi / 2, math.pi):
            best = 1.0
    else:
        top = (a / (a + b)) ** (a / 2) * (b / (a + b)) ** (b / 2)
        c = math.atan(math.sqrt(a / b))
        if hi - lo >= math.pi or _hits(lo, hi, c, math.pi) or _hits(lo, hi, -c, math.pi):
            best = top
        best = min(best, top)      # f <= top everywhere; only rounding could exceed it
    return min(best * INFLATE, 1.0)


# -- the workspace ----------------------------------------------------------------------

@dataclass(frozen=True)
class Workspace:
    """A box of joint angles, lo_i <= q_i <= hi_i (rad), and joint-rate bounds
    |qd_i| <= qd_max_i (rad/s)."""
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    qd_max: tuple[float, ...]
    label: str = ""

    def __post_init__(self):
        for name in ("lo", "hi", "qd_max"):
            v = getattr(self, name)
            if len(v) != NJ:
                raise ValueError(f"workspace {name}: expected {NJ} values, got {len(v)}")
        for i in range(NJ):
            if not self.lo[i] <= self.hi[i]:
                raise ValueError(f"workspace: joint {i + 1} has lo {self.lo[i]} > hi "
                                 f"{self.hi[i]}")
            if not self.qd_max[i] >= 0:
                raise ValueError(f"workspace: qd_max[{i}] must be >= 0")

    @classmethod
    def around(cls, q0, half_width=DEFAULT_HALF_WIDTH, lower=None, upper=None,
               qd_max=DEFAULT_QD_MAX, label: str = "") -> "Workspace":
        """q0 +- half_width (a number or one per joint), clipped to [lower, upper]."""
        hw = np.broadcast_to(np.asarray(half_width, float), (NJ,))
        q0 = np.asarray(q0, float)
        lo, hi = q0 - hw, q0 + hw
        if lower is not None:
            lo = np.maximum(lo, np.asarray(lower, float))
        if upper is not None:
            hi = np.minimum(hi, np.asarray(upper, float))
        qd = np.broadcast_to(np.asarray(qd_max, float), (NJ,))
        return cls(tuple(map(float, lo)), tuple(map(float, hi)), tuple(map(float, qd)),
                   label)

    @classmethod
    def from_scene(cls, scene=None, half_width=DEFAULT_HALF_WIDTH,
                   qd_max=DEFAULT_QD_MAX) -> "Workspace":
        """The scene's robot.q0 +- half_width clipped to its joint limits.  ``scene``: a
        path to a scene TOML, a :class:`hapgen.runtime.scene.Scene`, a flat config dict, or None
        (the default scene, runtime/scenes/torus.toml)."""
        from hapgen.runtime import scene as scenes
        if scene is None or isinstance(scene, (str, Path)):
            scene = scenes.load_scene(scene or scenes.DEFAULT_SCENE)
        cfg = scene if isinstance(scene, dict) else scene.config
        name = getattr(scene, "name", None) or cfg.get("name", "scene")
        return cls.around(cfg["robot.q0"], half_width, cfg["robot.joint_lower"],
                          cfg["robot.joint_upper"], qd_max,
                          f"{name}: q0 +- {_fmt_num(half_width)} rad clipped to the joint "
                          f"limits, |qd| <= {_fmt_num(qd_max)} rad/s")

    @classmethod
    def from_trajectory(cls, q_log, qd_log, margin: float = 0.05, qd_margin: float = 0.1,
                        label: str = "") -> "Workspace":
        """The smallest box holding a logged trajectory, widened by ``margin`` rad and the
        rate bounds by ``qd_margin`` rad/s (the box a scene's own runs need)."""
        q, qd = np.atleast_2d(q_log), np.atleast_2d(qd_log)
        return cls(tuple(map(float, q.min(0) - margin)), tuple(map(float, q.max(0) + margin)),
                   tuple(map(float, np.abs(qd).max(0) + qd_margin)),
                   label or f"trajectory hull + {margin:g} rad, |qd| + {qd_margin:g} rad/s")

    def sample(self, n: int, rng) -> tuple[np.ndarray, np.ndarray]:
        """n uniform random points (q, qd) in the box, arrays (n, 6)."""
        q = rng.uniform(self.lo, self.hi, (n, NJ))
        qd = rng.uniform(-np.asarray(self.qd_max), self.qd_max, (n, NJ))
        return q, qd

    def corners(self, with_qd: bool) -> tuple[np.ndarray, np.ndarray]:
        """Every corner of the q box (64), times every corner of the qd box (64) if
        ``with_qd`` (else qd = 0)."""
        bits = (np.arange(2 ** NJ)[:, None] >> np.arange(NJ)) & 1
        qc = np.where(bits, self.hi, self.lo)
        if not with_qd:
            return qc, np.zeros_like(qc)
        qdc = np.where(bits, self.qd_max, -np.asarray(self.qd_max))
        return np.repeat(qc, len(qdc), 0), np.tile(qdc, (len(qc), 1))

    def contains(self, q, qd=None, slack: float = 0.0) -> np.ndarray:
        q = np.atleast_2d(q)
        ok = np.all((q >= np.asarray(self.lo) - slack) & (q <= np.asarray(self.hi) + slack), 1)
        if qd is not None:
            ok &= np.all(np.abs(np.atleast_2d(qd)) <= np.asarray(self.qd_max) + slack, 1)
        return ok

    def to_dict(self) -> dict:
        return {"lo": list(self.lo), "hi": list(self.hi), "qd_max": list(self.qd_max),
                "label": self.label}

    @classmethod
    def from_dict(cls, d: dict) -> "Workspace":
        return cls(tuple(d["lo"]), tuple(d["hi"]), tuple(d["qd_max"]), d.get("label", ""))


def _fmt_num(v) -> str:
    a = np.asarray(v, float)
    return f"{float(a):g}" if a.ndim == 0 else "[" + ", ".join(f"{x:g}" for x in a) + "]"


# -- the basis of each joint ------------------------------------------------------------

@dataclass(frozen=True)
class Basis:
    """Per joint the pair (X_i, Y_i) the polynomials are written in (see the module doc).
    ``small[i]`` ("angles"): "s" if Y_i = sin q_i, "c" if Y_i = cos q_i; ``t[i]``
    ("centred"): tan(m_i / 2) as an exact rational, m_i the centre angle."""
    kind: str
    workspace: Workspace
    small: tuple[str, ...] = ()
    t: tuple[Fraction, ...] = ()

    @classmethod
    def make(cls, kind: str, ws: Workspace) -> "Basis":
        if kind not in BASES:
            raise ValueError(f"basis must be one of {BASES}, got {kind!r}")
        if kind == "angles":
            small = tuple("s" if sin_abs_max(lo, hi) <= cos_abs_max(lo, hi) else "c"
                          for lo, hi in zip(ws.lo, ws.hi))
            return cls(kind, ws, small=small)
        if kind == "centred":
            ts = []
            for lo, hi in zip(ws.lo, ws.hi):
                mid = 0.5 * (lo + hi)
                wrapped = math.remainder(mid, _TWO_PI)          # in [-pi, pi]
                half = max(min(wrapped / 2, 1.5), -1.5)        # keep tan finite
                ts.append(Fraction(round(math.tan(half) * 1024), 1024))
            return cls(kind, ws, t=tuple(ts))
        return cls(kind, ws)

    # centre angles (centred basis)
    def centre(self, i: int) -> float:
        """m_i in double, on the same 2 pi branch as the box."""
        m = 2.0 * math.atan(float(self.t[i]))
        mid = 0.5 * (self.workspace.lo[i] + self.workspace.hi[i])
        return m + _TWO_PI * round((mid - m) / _TWO_PI)

    def sin_cos_centre(self, i: int) -> tuple[Fraction, Fraction]:
        t = self.t[i]
        return 2 * t / (1 + t * t), (1 - t * t) / (1 + t * t)

    def offsets(self, i: int) -> tuple[float, float]:
        m = self.centre(i)
        return self.workspace.lo[i] - m - 1e-12, self.workspace.hi[i] - m + 1e-12

    # the identity X^2 = alpha + beta Y + gamma Y^2
    def rule(self):
        if self.kind == "angles":
            return (1, 0, -1)
        if self.kind == "centred":
            return (0, 2, -1)
        return None

    # sin q_i, cos q_i and their derivatives in the basis: lists of (monomial, coef)
    def sin_cos(self, i: int):
        X, Y = _var(i), _var(NJ + i)
        one = Fraction(1)
        if self.kind == "raw" or (self.kind == "angles" and self.small[i] == "c"):
            return {X: one}, {Y: one}
        if self.kind == "angles":
            return {Y: one}, {X: one}
        sm, cm = self.sin_cos_centre(i)     # sin(m + d) = sm cos d + cm sin d, cos d = 1 - Y
        return (_clean({0: sm, Y: -sm, X: cm}), _clean({0: cm, Y: -cm, X: -sm}))

    def derivatives(self, i: int):
        """(dX_i/dq_i, dY_i/dq_i) as polynomials."""
        X, Y = _var(i), _var(NJ + i)
        one = Fraction(1)
        if self.kind == "raw" or (self.kind == "angles" and self.small[i] == "c"):
            return {Y: one}, {X: -one}                    # X = sin, Y = cos
        if self.kind == "angles":
            return {Y: -one}, {X: one}                    # X = cos, Y = sin
        return {0: one, Y: -one}, {X: one}                # X = sin d, Y = 1 - cos d

    def factor_bound(self, i: int, a: int, b: int) -> float:
        """max over joint i's interval of |X_i^a Y_i^b|."""
        lo, hi = self.workspace.lo[i], self.workspace.hi[i]
        if self.kind == "raw" or (self.kind == "angles" and self.small[i] == "c"):
            return trig_monomial_max(a, b, lo, hi)
        if self.kind == "angles":
            return trig_monomial_max(b, a, lo, hi)
        dlo, dhi = self.offsets(i)
        v = 1.0 - cos_range(dlo, dhi)[0]
        return (sin_abs_max(dlo, dhi) ** a) * (v ** b) * INFLATE

    def variables(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """X, Y (arrays like q) at joint angles q (..., 6)."""
        q = np.asarray(q, float)
        if self.kind == "centred":
            d = q - np.array([self.centre(i) for i in range(NJ)])
            return np.sin(d), 1.0 - np.cos(d)
        s, c = np.sin(q), np.cos(q)
        if self.kind == "raw":
            return s, c
        small_s = np.array([k == "s" for k in self.small])
        return np.where(small_s, c, s), np.where(small_s, s, c)

    def describe(self) -> str:
        if self.kind == "raw":
            return "raw: X_i = sin q_i, Y_i = cos q_i (no identity applied)"
        if self.kind == "angles":
            return ("angles: (X_i, Y_i) = sin and cos of q_i, Y_i the smaller over the box "
                    f"({''.join(self.small)}); X_i^2 = 1 - Y_i^2 removed")
        return ("centred: X_i = sin(q_i - m_i), Y_i = 1 - cos(q_i - m_i), m_i = "
                + ", ".join(f"{self.centre(i):.6g}" for i in range(NJ))
                + " rad; X_i^2 = 2 Y_i - Y_i^2 removed")

    def to_dict(self) -> dict:
        d = {"kind": self.kind}
        if self.kind == "angles":
            d["small"] = "".join(self.small)
        if self.kind == "centred":
            d["centre"] = [self.centre(i) for i in range(NJ)]
            d["tan_half_centre"] = [str(t) for t in self.t]
        return d


# -- sparse polynomials with exact coefficients -------------------------------------------
# A polynomial is a dict {packed monomial: Fraction}; a monomial packs the exponents of
# X_0..X_5, Y_0..Y_5, qd_0..qd_5 into one int, 8 bits each, so that multiplying monomials
# is adding ints.

def _var(k: int) -> int:
    return 1 << (_BITS * k)


def _exps(m: int) -> list[int]:
    return [(m >> (_BITS * k)) & _MASK for k in range(_NVARS)]


def _clean(p: dict) -> dict:
    return {m: c for m, c in p.items() if c}


def _padd(a: dict, b: dict, scale=1) -> dict:
    r = dict(a)
    for m, c in b.items():
        v = r.get(m, 0) + (c * scale if scale != 1 else c)
        if v:
            r[m] = v
        else:
            r.pop(m, None)
    return r


class _Ring:
    """Multiplication with the basis identity applied (canonical form: X_i exponents <= 1)."""

    def __init__(self, basis: Basis):
        self.basis = basis
        self.rule = basis.rule()
        self._pow = {}

    def _rule_pow(self, k: int) -> list[tuple[int, Fraction]]:
        """(alpha + beta Y + gamma Y^2)^k as [(power of Y, coefficient)]."""
        if k not in self._pow:
            al, be, ga = self.rule
            poly = {0: Fraction(1)}
            for _ in range(k):
                nxt = {}
                for e, c in poly.items():
                    for de, cc in ((0, al), (1, be), (2, ga)):
                        if cc:
                            nxt[e + de] = nxt.get(e + de, 0) + c * cc
                poly = {e: c for e, c in nxt.items() if c}
            self._pow[k] = sorted(poly.items())
        return self._pow[k]

    def reduce(self, p: dict) -> dict:
        if self.rule is None:
            return p
        if not any(m & _X_HIGH for m in p):
            return p
        out = {}
        for m, c in p.items():
            if not m & _X_HIGH:
                out[m] = out.get(m, 0) + c
                continue
            terms = [(m, c)]
            for i in range(NJ):
                e = (m >> (_BITS * i)) & _MASK
                if e < 2:
                    continue
                k, sh = e // 2, _BITS * i
                ysh = _BITS * (NJ + i)
                nxt = []
                for mm, cc in terms:
                    base = mm - ((2 * k) << sh)
                    for ye, rc in self._rule_pow(k):
                        nxt.append((base + (ye << ysh), cc * rc))
                terms = nxt
            for mm, cc in terms:
                out[mm] = out.get(mm, 0) + cc
        return {m: c for m, c in out.items() if c}

    def mul(self, a: dict, b: dict) -> dict:
        if not a or not b:
            return {}
        if len(a) < len(b):
            a, b = b, a
        r = {}
        get = r.get
        for mb, cb in b.items():
            for ma, ca in a.items():
                m = ma + mb
                r[m] = get(m, 0) + ca * cb
        return self.reduce({m: c for m, c in r.items() if c})

    def diff(self, p: dict, i: int) -> dict:
        """d/dq_i of a polynomial (chain rule through X_i(q_i), Y_i(q_i))."""
        dx, dy = self.basis.derivatives(i)
        sx, sy = _BITS * i, _BITS * (NJ + i)
        out = {}
        for m, c in p.items():
            a, b = (m >> sx) & _MASK, (m >> sy) & _MASK
            if a:
                base = m - (1 << sx)
                for mm, cc in dx.items():
                    out[base + mm] = out.get(base + mm, 0) + a * c * cc
            if b:
                base = m - (1 << sy)
                for mm, cc in dy.items():
                    out[base + mm] = out.get(base + mm, 0) + b * c * cc
        return self.reduce({m: c for m, c in out.items() if c})


def _spec_params(spec: ModelSpec, params: dict | None) -> dict:
    params = dict(params or {})
    unknown = set(params) - {p.name for p in spec.params}
    if unknown:
        raise KeyError(f"unknown parameter(s) {sorted(unknown)} of {spec.name}")
    return {p.symbol: Fraction(float(params.get(p.name, p.default))) for p in spec.params}


def expand_function(spec: ModelSpec, function: str, basis: Basis,
                    params: dict | None = None) -> list[dict]:
    """The outputs of ``function`` (flattened, row-major) as exact polynomials in the basis,
    the parameters at their defaults (or ``params``), by evaluating the spec's locals and
    outputs in order in the polynomial ring."""
    f = spec.function(function)
    ring = _Ring(basis)
    env: dict = {}
    for s, v in _spec_params(spec, params).items():
        env[s] = {0: v} if v else {}
    for i in range(NJ):
        q = sp.Symbol(f"q_{i}", real=True)
        s, c = basis.sin_cos(i)
        env[sp.sin(q)], env[sp.cos(q)] = s, c
        env[sp.Symbol(f"qd_{i}", real=True)] = {_var(2 * NJ + i): Fraction(1)}
    memo: dict = {}
    one = {0: Fraction(1)}

    def conv(e):
        r = env.get(e)
        if r is not None:
            return r
        r = memo.get(e)
        if r is not None:
            return r
        if e.is_Number:
            if not e.is_Rational:
                raise ValueError(f"{function}: non-rational constant {e} (a Float in the "
                                 "spec would be taken as its exact binary value; refuse)")
            r = {0: Fraction(int(e.p), int(e.q))} if e != 0 else {}
        elif e.is_Add:
            r = {}
            for a in e.args:
                r = _padd(r, conv(a))
        elif e.is_Mul:
            r = one
            for a in e.args:
                r = ring.mul(r, conv(a))
        elif e.is_Pow and e.exp.is_Integer and e.exp > 0:
            base, r = conv(e.base), one
            for _ in range(int(e.exp)):
                r = ring.mul(r, base)
        else:
            raise ValueError(f"{function}: {type(e).__name__} {e} is not a polynomial in "
                             "sin q, cos q and qd; cannot prune it")
        memo[e] = r
        return r

    for name, e in f.locals:
        env[name] = conv(e)
    return [conv(e) for o in f.outputs for e in o.exprs]


def christoffel_vector(h_polys: list[dict], basis: Basis) -> list[dict]:
    """C(q, qd) qd from the expanded H by the Christoffel symbols, as the spec defines C:
    (C qd)_k = sum_ij (dH_kj/dq_i - 1/2 dH_ij/dq_k) qd_i qd_j.  Exactly the polynomial that
    expanding the spec's coriolis_vector gives (tests check it), and much faster."""
    ring = _Ring(basis)
    h = [[h_polys[r * NJ + c] for c in range(NJ)] for r in range(NJ)]
    dh = [[[ring.diff(h[r][c], i) for c in range(NJ)] for r in range(NJ)] for i in range(NJ)]
    qd = [_var(2 * NJ + i) for i in range(NJ)]
    out = []
    half = Fraction(1, 2)
    for k in range(NJ):
        acc: dict = {}
        for i in range(NJ):
            for j in range(NJ):
                term = _padd(dh[i][k][j], dh[k][i][j], -half)
                shift = qd[i] + qd[j]
                acc = _padd(acc, {m + shift: c for m, c in term.items()})
        out.append(acc)
    return out


# -- bounds and pruning -----------------------------------------------------------------

class _Bounder:
    def __init__(self, basis: Basis):
        self.basis = basis
        self._cache: dict = {}
        self.qd_max = basis.workspace.qd_max

    def monomial(self, m: int) -> float:
        b = self._cache.get(m)
        if b is None:
            e = _exps(m)
            b = 1.0
            for i in range(NJ):
                if e[i] or e[NJ + i]:
                    b *= self.basis.factor_bound(i, e[i], e[NJ + i])
            for i in range(NJ):
                if e[2 * NJ + i]:
                    b *= self.qd_max[i] ** e[2 * NJ + i]
            b *= INFLATE
            self._cache[m] = b
        return b

    def terms(self, p: dict) -> list[tuple[float, int]]:
        return [(abs(float(c)) * self.monomial(m) * INFLATE, m) for m, c in p.items()]


@dataclass
class PrunedElement:
    kept: dict                  # monomial -> exact coefficient
    n_terms: int                # terms of the exact expansion
    dropped_bound: float        # sum of the bounds of the dropped terms
    rounding_bound: float       # 2^-53 x sum of all bounds (coefficient rounding)
    total_bound: float          # sum of all bounds (>= max |element| over the box)

    @property
    def bound(self) -> float:
        """Certified max |pruned - full| over the box (exact functions)."""
        return self.dropped_bound + (self.rounding_bound if self.kept else 0.0)


def prune_element(poly: dict, bounder: _Bounder, tol: float) -> PrunedElement:
    """Drop the terms of smallest bound while the dropped bounds plus the coefficient
    rounding allowance sum to <= tol; tol = 0 keeps everything.  The float sums are
    inflated by n 2^-52 + 1e-12 (relative) to cover their own rounding."""
    terms = sorted(bounder.terms(poly))
    total = math.fsum(b for b, _ in terms)
    infl = INFLATE + len(terms) * 2.3e-16
    rounding = COEF_ROUNDING * total * infl
    dropped, n_drop = 0.0, 0
    if tol > 0:
        for b, _ in terms:
            rest = rounding if n_drop + 1 < len(terms) else 0.0   # none left to round
            if (dropped + b) * infl + rest > tol:
                break
            dropped += b
            n_drop += 1
    kept = {m: poly[m] for _, m in terms[n_drop:]}
    return PrunedElement(kept, len(terms), dropped * infl, rounding, total)


@dataclass
class PrunedFunction:
    name: str
    tol: float                       # absolute, output units
    elements: list[PrunedElement]
    full: FunctionSpec
    expand_seconds: float = 0.0
    prune_seconds: float = 0.0

    @property
    def n_terms(self) -> int:
        return sum(e.n_terms for e in self.elements)

    @property
    def n_kept(self) -> int:
        return sum(len(e.kept) for e in self.elements)

    @property
    def bound(self) -> float:
        return max(e.bound for e in self.elements)

    @property
    def output(self) -> Output:
        return self.full.outputs[0]


@dataclass
class PrunedModel:
    """The pruned functions, their workspace and basis, and the spec they came from."""
    functions: dict[str, PrunedFunction]
    workspace: Workspace
    basis: Basis
    full_spec: ModelSpec
    tol: float | dict
    relative: bool = False
    scales: dict = field(default_factory=dict)
    name: str = PRUNED_NAME

    def spec(self) -> ModelSpec:
        return pruned_spec(self)

    def evaluate(self, function: str, q, qd=None) -> np.ndarray:
        """The pruned function (double coefficients) at the rows of q (n, 6) [and qd],
        in numpy; returns (n, size)."""
        pf = self.functions[function]
        return eval_polys([_float_poly(e.kept) for e in pf.elements], self.basis, q, qd)

    def call(self, function: str, *inputs, params=None):
        """Evaluator interface (hapgen.codegen.evaluate): one point; params are not used."""
        f = self.functions[function]
        q = np.asarray(inputs[0], float).reshape(1, NJ)
        qd = np.asarray(inputs[1], float).reshape(1, NJ) if len(inputs) > 1 else None
        return [self.evaluate(function, q, qd)[0].reshape(f.output.shape)]


def _float_poly(p: dict) -> dict:
    return {m: float(c) for m, c in p.items()}


def expand_model(spec: ModelSpec, functions: Sequence[str], basis: Basis,
                 params: dict | None = None, coriolis: str = "spec", log=None) -> dict:
    """{function: (polynomials, seconds)}.  ``coriolis``: "spec" expands the spec's own
    coriolis_vector graph; "christoffel" builds it from the expanded H (same polynomial)."""
    out = {}
    for fn in functions:
        t0 = time.perf_counter()
        if fn == "coriolis_vector" and coriolis == "christoffel":
            h = out["inertia"][0] if "inertia" in out else expand_function(spec, "inertia",
                                                                           basis, params)
            polys = christoffel_vector(h, basis)
        else:
            polys = expand_function(spec, fn, basis, params)
        dt = time.perf_counter() - t0
        out[fn] = (polys, dt)
        if log:
            log(f"expanded {fn}: {sum(len(p) for p in polys)} terms in {dt:.1f} s")
    return out


def prune(spec: ModelSpec | None = None, workspace: Workspace | None = None,
          tol: float | dict = 1e-3, functions: Sequence[str] = FUNCTIONS,
          basis: str | Basis = DEFAULT_BASIS, relative: bool = False,
          expanded: dict | None = None, params: dict | None = None,
          coriolis: str = "spec", scale_points: int = 2000, seed: int = 0,
          log=None) -> PrunedModel:
    """Prune ``functions`` of the puma560 spec over ``workspace`` (default: the torus
    scene's q0 +- 0.6 rad, |qd| <= 1 rad/s) to ``tol`` (absolute, or relative to each
    output's sampled max with ``relative``; a dict gives one per function).
    ``expanded``: the result of :func:`expand_model` for the same basis, to reuse."""
    if spec is None:
        from hapgen.codegen import handle
        spec = handle.spec("puma560")
    workspace = workspace or Workspace.from_scene()
    b = basis if isinstance(basis, Basis) else Basis.make(basis, workspace)
    if b.workspace != workspace:
        raise ValueError("the basis was made for another workspace")
    if expanded is None:
        expanded = expand_model(spec, functions, b, params, coriolis, log)
    scales = {}
    if relative:
        scales = output_scales(expanded, b, functions, scale_points, seed)
    out = {}
    for fn in functions:
        polys, dt = expanded[fn]
        t = tol[fn] if isinstance(tol, dict) else tol
        if t < 0:
            raise ValueError(f"tolerance must be >= 0, got {t}")
        t_abs = t * scales[fn] if relative else t
        t0 = time.perf_counter()
        bounder = _Bounder(b)
        elems = [prune_element(p, bounder, t_abs) for p in polys]
        out[fn] = PrunedFunction(fn, t_abs, elems, spec.function(fn), dt,
                                 time.perf_counter() - t0)
    return PrunedModel(out, workspace, b, spec, tol, relative, scales)


def output_scales(expanded: dict, basis: Basis, functions, n: int, seed: int) -> dict:
    """Largest |element| of each output at n seeded random points and the box corners."""
    rng = np.random.default_rng(seed)
    ws = basis.workspace
    out = {}
    for fn in functions:
        polys = [_float_poly(p) for p in expanded[fn][0]]
        q, qd = ws.sample(n, rng)
        qc, qdc = ws.corners(with_qd=fn == "coriolis_vector")
        y = eval_polys(polys, basis, np.vstack([q, qc]), np.vstack([qd, qdc]))
        out[fn] = float(np.abs(y).max())
    return out


def eval_polys(polys: list[dict], basis: Basis, q, qd=None, chunk: int = 256) -> np.ndarray:
    """Float polynomials (monomial -> float) at the rows of q [and qd]: (n, len(polys))."""
    q = np.atleast_2d(np.asarray(q, float))
    qd = np.zeros_like(q) if qd is None else np.atleast_2d(np.asarray(qd, float))
    monos = sorted({m for p in polys for m in p})
    index = {m: k for k, m in enumerate(monos)}
    coef = np.zeros((len(monos), len(polys)))
    for j, p in enumerate(polys):
        for m, c in p.items():
            coef[index[m], j] = c
    plan = _monomial_plan(monos)
    out = np.zeros((len(q), len(polys)))
    for s in range(0, len(q), chunk):
        x, y = basis.variables(q[s:s + chunk])
        base = np.hstack([x, y, qd[s:s + chunk]])       # (n, 18) in variable order
        vals = {0: np.ones(len(base))}
        for m, parent, v in plan:
            vals[m] = vals[parent] * base[:, v]
        mat = np.stack([vals[m] for m in monos], 1) if monos else np.zeros((len(base), 0))
        out[s:s + chunk] = mat @ coef
    return out


def _monomial_plan(monos) -> list[tuple[int, int, int]]:
    """[(monomial, parent, variable)]: each monomial is its parent times one variable,
    parents first; intermediate monomials are added where needed."""
    have = {0}
    plan = []

    def ensure(m):
        if m in have:
            return
        e = _exps(m)
        # the parent: remove one factor of the variable with the largest exponent, preferring
        # a parent we already have
        cands = [v for v in range(_NVARS) if e[v]]
        v = next((v for v in cands if m - _var(v) in have), None)
        if v is None:
            v = max(cands, key=lambda k: (e[k], -k))
        ensure(m - _var(v))
        have.add(m)
        plan.append((m, m - _var(v), v))
    for m in sorted(monos, key=lambda m: (sum(_exps(m)), m)):
        ensure(m)
    return plan


# -- the pruned spec --------------------------------------------------------------------

_PREFIX = {"inertia": "h", "gravity": "g", "coriolis_vector": "c"}


def _function_spec(pm: PrunedModel, pf: PrunedFunction) -> FunctionSpec:
    b, ws = pm.basis, pm.workspace
    pre = _PREFIX.get(pf.name, pf.name[:2])
    q = [sp.Symbol(f"q_{i}", real=True) for i in range(NJ)]
    qd = [sp.Symbol(f"qd_{i}", real=True) for i in range(NJ)]
    polys = [_float_poly(e.kept) for e in pf.elements]
    used = sorted({m for p in polys for m in p})
    need = [False] * _NVARS
    for m in used:
        for v, e in enumerate(_exps(m)):
            need[v] = need[v] or e > 0
    locals_: list = []
    var_sym: dict[int, sp.Expr] = {}
    for i in range(NJ):
        if not (need[i] or need[NJ + i]):
            continue
        if b.kind == "centred":
            d = sp.Symbol(f"{pre}d{i}", real=True)
            locals_.append((d, q[i] - sp.Float(b.centre(i), 17)))
            xs, ys = sp.sin(d), 1 - sp.cos(d)
        else:
            s, c = sp.sin(q[i]), sp.cos(q[i])
            small_s = b.kind == "angles" and b.small[i] == "s"
            xs, ys = (c, s) if small_s else (s, c)
        for v, e in ((i, xs), (NJ + i, ys)):
            if need[v]:
                sym = sp.Symbol(f"{pre}{'xy'[v // NJ]}{i}", real=True)
                locals_.append((sym, e))
                var_sym[v] = sym
    for i in range(NJ):
        var_sym[2 * NJ + i] = qd[i]
    mono_sym: dict[int, sp.Expr] = {0: sp.Integer(1)}
    for v, sym in var_sym.items():
        mono_sym[_var(v)] = sym
    k = 0
    for m, parent, v in _monomial_plan(used):
        if m in mono_sym:
            continue
        sym = sp.Symbol(f"{pre}m{k}", real=True)
        k += 1
        locals_.append((sym, mono_sym[parent] * var_sym[v]))
        mono_sym[m] = sym
    exprs, seen = [], {}
    for j, p in enumerate(polys):
        key = tuple(sorted(p.items()))
        if not p:
            exprs.append(sp.Integer(0))
            continue
        if key in seen:                      # H is symmetric: emit each entry once
            exprs.append(seen[key])
            continue
        e = sp.Add(*[sp.Float(c, 17) * mono_sym[m] for m, c in sorted(p.items())])
        if isinstance(e, sp.Symbol) or e.is_Number:
            exprs.append(e)
            continue
        sym = sp.Symbol(f"{pre}e{j}", real=True)
        locals_.append((sym, e))
        seen[key] = sym
        exprs.append(sym)
    o = pf.output
    tol_txt = f"{pf.tol:.3g} {o.unit}" if pf.tol > 0 else "0 (every term kept)"
    doc = (f"{pf.full.doc} Pruned: terms whose summed bound over the workspace is <= "
           f"{tol_txt} dropped ({pf.n_kept} of {pf.n_terms} terms kept); default "
           "parameters baked in.")
    return FunctionSpec(pf.name, doc, pf.full.equations, list(pf.full.inputs),
                        [Output(o.name, o.shape, o.unit, o.doc + f"; |error| <= {tol_txt} "
                                "over the workspace", exprs)],
                        [], locals_)


def pruned_spec(pm: PrunedModel) -> ModelSpec:
    """The pruned functions as a ModelSpec (``puma560_pruned``): same names, inputs and
    outputs as the full spec; every parameter baked in (the struct holds one informational
    field, ``tol``, that the functions do not read)."""
    ws = pm.workspace
    box = "; ".join(f"q{i + 1} in [{ws.lo[i]:.4g}, {ws.hi[i]:.4g}]" for i in range(NJ))
    qd = ", ".join(f"{v:g}" for v in ws.qd_max)
    tol = pm.tol if not isinstance(pm.tol, dict) else max(pm.tol.values())
    kind = "relative to each output's max over the workspace" if pm.relative else \
        "absolute, in each output's units"
    doc = (f"PUMA 560 dynamics pruned to a workspace by accuracy: {box} rad; |qd_i| <= "
           f"[{qd}] rad/s. Valid for the DEFAULT parameters of {pm.full_spec.name} only; "
           f"within the box |pruned - full| <= tol ({kind}) for every output element; "
           f"outside it nothing is claimed. Basis: {pm.basis.describe()}.")
    source = (f"{pm.full_spec.name} spec {pm.full_spec.hash()[:12]} pruned by "
              "runtime/studies/pruning.py")
    params = [Param("tol", "output units" if not pm.relative else "1",
                    "tolerance this model was pruned to (informational: the functions do "
                    "not read it)", float(tol))]
    return ModelSpec(pm.name, doc, source, params,
                     [_function_spec(pm, pm.functions[fn]) for fn in pm.functions])


# -- emitting and compiling -------------------------------------------------------------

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
/* runtime/studies/pruning.py: call a generated function (by pointer) on many points, and time it. */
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


# -- checking along a trajectory ---------------------------------------------------------

def _outputs(model, function: str, q: np.ndarray, qd: np.ndarray, runner=None) -> np.ndarray:
    """(n, size) outputs of any evaluator-like ``model`` along the rows of q, qd."""
    if isinstance(model, PrunedModel):
        return model.evaluate(function, q, qd)
    f = model.spec.function(function)
    if runner is not None and hasattr(model, "lib"):
        return runner.evaluate(model, function, q, qd if len(f.inputs) > 1 else None)
    rows = []
    for k in range(len(q)):
        ins = {"q": q[k], "qd": qd[k]}
        rows.append(np.asarray(model.call(function, *[ins[a.name] for a in f.inputs])[0])
                    .reshape(-1))
    return np.array(rows)


def check_trajectory(pruned, full, q_log, qd_log, tol=None, functions=None,
                     workspace: Workspace | None = None, runner: Runner | None = None) -> dict:
    """Evaluate ``pruned`` and ``full`` along a logged trajectory (arrays (n, 6) of joint
    angles [rad] and rates [rad/s]) and return, per function, the largest |pruned - full|
    over the samples and elements, the tolerance and whether it is met.

    ``pruned``, ``full``: a :class:`PrunedModel` or any evaluator of hapgen.codegen.evaluate
    (CEvaluator, SympyEvaluator, ...).  ``tol``: a number, {function: number}, or None (the
    PrunedModel's absolute tolerances).  ``workspace`` (default: the PrunedModel's): samples
    outside it are counted, and their worst error reported apart - the bound is claimed
    only inside.  ``runner``: evaluate CEvaluators in C, many points per call."""
    q = np.atleast_2d(np.asarray(q_log, float))
    qd = np.atleast_2d(np.asarray(qd_log, float))
    if q.shape[1] != NJ or qd.shape != q.shape:
        raise ValueError(f"q_log and qd_log must both be (n, {NJ}); got {q.shape}, {qd.shape}")
    if isinstance(pruned, PrunedModel):
        functions = functions or list(pruned.functions)
        workspace = workspace or pruned.workspace
    else:
        functions = functions or [f.name for f in pruned.spec.functions if f.name in FUNCTIONS]
    inside = workspace.contains(q, qd) if workspace is not None else np.ones(len(q), bool)
    result = {"n_points": int(len(q)), "n_outside": int((~inside).sum()), "functions": {}}
    all_ok = True
    for fn in functions:
        if tol is None:
            if not isinstance(pruned, PrunedModel):
                raise ValueError("tol is needed when pruned is not a PrunedModel")
            t = pruned.functions[fn].tol
        else:
            t = tol[fn] if isinstance(tol, dict) else float(tol)
        err = np.abs(_outputs(pruned, fn, q, qd, runner) - _outputs(full, fn, q, qd, runner))
        per_point = err.max(1) if err.size else np.zeros(len(q))
        e_in = float(per_point[inside].max()) if inside.any() else 0.0
        e_out = float(per_point[~inside].max()) if (~inside).any() else None
        ok = bool(e_in <= t) if t > 0 else True
        all_ok &= ok
        worst = int(np.argmax(np.where(inside, per_point, -1.0))) if inside.any() else None
        result["functions"][fn] = {"max_abs_error": e_in, "tol": t, "ok": ok,
                                   "worst_sample": worst, "max_abs_error_outside": e_out,
                                   "ratio": e_in / t if t > 0 else None}
    result["ok"] = bool(all_ok)
    return result


def load_log(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, q, qd) from a servo CSV log with the columns q1[rad]..q6[rad] and
    qd1[rad/s]..qd6[rad/s] (and t[s], else t = row index); other columns are ignored."""
    import re
    path = Path(path)
    with path.open() as fh:
        header = fh.readline()
    names = [re.sub(r"\[.*\]$", "", h.strip()) for h in header.strip().split(",")]
    need = [f"q{i}" for i in range(1, NJ + 1)] + [f"qd{i}" for i in range(1, NJ + 1)]
    missing = [c for c in need if c not in names]
    if missing:
        raise ValueError(f"{path}: the log lacks the columns {', '.join(missing)}")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    col = {n: k for k, n in enumerate(names)}
    q = data[:, [col[f"q{i}"] for i in range(1, NJ + 1)]]
    qd = data[:, [col[f"qd{i}"] for i in range(1, NJ + 1)]]
    t = data[:, col["t"]] if "t" in col else np.arange(len(data), dtype=float)
    return t, q, qd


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


def check_scene_log(log_path, tol: float = 1e-3, scene=None,
                    workspace: Workspace | str | None = None,
                    functions: Sequence[str] = FUNCTIONS, basis: str = DEFAULT_BASIS,
                    relative: bool = False, build_dir: Path | None = None,
                    stride: int = 1, full=None, log=None) -> dict:
    """Prune for a scene and check its servo log: the pruned model's declared tolerance is
    met along the scene's own run.  Workspace: ``workspace`` (a Workspace; "trajectory":
    the hull of the log itself, +0.05 rad and +0.1 rad/s), else the scene's (path, Scene
    or flat config; None: the default scene) q0 +- 0.6 rad with |qd| <= 1 rad/s.  Builds
    the pruned C into ``build_dir`` (default out/prune/build, cached by spec hash); the
    full model: ``full`` (an evaluator), else :func:`full_evaluator`."""
    t0 = time.perf_counter()
    _, q, qd = load_log(log_path)
    q, qd = q[::stride], qd[::stride]
    if isinstance(workspace, str):
        if workspace != "trajectory":
            raise ValueError(f"workspace: a Workspace or 'trajectory', got {workspace!r}")
        ws = Workspace.from_trajectory(q, qd)
    else:
        ws = workspace or Workspace.from_scene(scene)
    build_dir = Path(build_dir or default_build_dir())
    pm = prune(workspace=ws, tol=tol, functions=functions, basis=basis, relative=relative,
               log=log)
    ev, _, _, spec_path = build_pruned(pm, build_dir, log)
    full = full or full_evaluator(build_dir, pm.full_spec, log)
    runner = Runner(build_dir)
    res = check_trajectory(ev, full, q, qd, {fn: pm.functions[fn].tol for fn in functions},
                           functions, ws, runner)
    res.update({"log": str(log_path), "workspace": ws.to_dict(), "basis": basis,
                "relative": relative, "requested_tol": tol, "pruned_spec": str(spec_path),
                "bound": {fn: pm.functions[fn].bound for fn in functions},
                "terms": {fn: [pm.functions[fn].n_kept, pm.functions[fn].n_terms]
                          for fn in functions},
                "seconds": round(time.perf_counter() - t0, 1)})
    return res


def trajectory_markdown(res: dict) -> str:
    """A check_scene_log / check_trajectory result as a markdown table (for summary.md)."""
    lines = [f"Pruned model along the run: {res['n_points']} samples, {res['n_outside']} "
             "outside the workspace box (no bound claimed there).", "",
             "| function | terms kept | tol | max abs error (inside) | error / tol | met |",
             "|---|---|---|---|---|---|"]
    for fn, r in res["functions"].items():
        terms = res.get("terms", {}).get(fn)
        lines.append(f"| {fn} | {f'{terms[0]} / {terms[1]}' if terms else '-'} | "
                     f"{r['tol']:.3g} | {r['max_abs_error']:.3g} | "
                     f"{_fmt(r['ratio'], '.2g')} | {'yes' if r['ok'] else 'NO'} |")
    return "\n".join(lines)


# -- timing sympy's expand --------------------------------------------------------------

_SYMPY_EXPAND = r"""
import json, sys, time
import sympy as sp
from hapgen.codegen import handle
spec = handle.spec("puma560")
f = spec.function(sys.argv[1])
env = {p.symbol: sp.Float(p.default, 17) for p in spec.params}
for n, e in f.locals:
    env[n] = e.xreplace(env)
exprs = [e.xreplace(env) for o in f.outputs for e in o.exprs]
t0 = time.perf_counter()
terms = 0
for k, e in enumerate(exprs):
    x = sp.expand(e)
    terms += 0 if x == 0 else len(sp.Add.make_args(x))
    print(json.dumps({"done": k + 1, "of": len(exprs), "seconds": time.perf_counter() - t0,
                      "terms": terms}), flush=True)
"""


def time_sympy_expand(function: str, limit: float = 120.0) -> dict:
    """Seconds ``sympy.expand`` takes on the outputs of ``function`` (locals inlined,
    parameters as 17-digit Floats), in a subprocess stopped after ``limit`` s."""
    from hapgen.codegen.paths import ROOT
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", _SYMPY_EXPAND, function], cwd=str(ROOT),
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    last = None
    try:
        out, _ = proc.communicate(timeout=limit)
        finished = proc.returncode == 0
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        finished = False
    for line in out.splitlines():
        try:
            last = json.loads(line)
        except ValueError:
            pass
    return {"function": function, "finished": finished, "limit": limit,
            "wall_seconds": round(time.perf_counter() - t0, 1),
            "elements_done": last["done"] if last else 0,
            "elements": last["of"] if last else None,
            "expand_seconds": round(last["seconds"], 1) if last else None,
            "terms": last["terms"] if last else None}


# -- the report -------------------------------------------------------------------------

FIELDS = ["tol", "function", "tol_abs", "unit", "terms_kept", "terms_full", "ops",
          "full_ops", "ns_median", "ns_min", "ns_max", "full_ns", "bound", "dropped_bound",
          "err_random",
          "err_corners", "err_max", "ratio_bound", "ratio_tol", "ok", "compile_seconds"]


def _fmt(v, spec=".3g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def write_report(out_dir, tolerances=DEFAULT_TOLERANCES, workspace: Workspace | None = None,
                 functions: Sequence[str] = FUNCTIONS, basis: str = DEFAULT_BASIS,
                 relative: bool = False, points: int = 2000, seed: int = 0,
                 reps: int = 2000, build_dir: Path | None = None, coriolis: str = "spec",
                 sympy_expand: bool = False, sympy_limit: float = 120.0,
                 trajectory=None, compare_bases: bool = True, compare_folded: bool = True,
                 log=print) -> Path:
    """Prune ``functions`` at each tolerance, emit and compile each pruned model, and
    measure terms kept, operations after CSE, ns per call (in C, against the full model in
    the same run) and the max error against the full model's C at ``points`` seeded random
    points and every corner of the box (which must be <= the certified bound <= tol).
    Writes prune.md, prune.csv, prune.json and prune.png into ``out_dir``; returns
    prune.md.  ``trajectory``: a servo CSV log to check every pruned model along;
    ``sympy_expand``: also time sympy.expand on each function (subprocess, ``sympy_limit``
    s each); ``compare_bases``: count the terms of the other bases (tables only);
    ``compare_folded``: also compile and time puma560_folded as a reference."""
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    build_dir = Path(build_dir or default_build_dir())
    from hapgen.codegen import handle
    ws = workspace or Workspace.from_scene()
    t0 = time.perf_counter()
    spec = handle.spec("puma560")
    load_s = time.perf_counter() - t0
    b = Basis.make(basis, ws)
    expanded = expand_model(spec, functions, b, coriolis=coriolis, log=log)
    if coriolis == "spec" and "coriolis_vector" in functions and "inertia" in functions:
        t0 = time.perf_counter()
        same = christoffel_vector(expanded["inertia"][0], b) == expanded["coriolis_vector"][0]
        christ_s = time.perf_counter() - t0
    else:
        same, christ_s = None, None

    full, full_ops, full_s = full_library(build_dir, spec=spec, log=log)
    runner = Runner(build_dir)
    rng = np.random.default_rng(seed)
    q_r, qd_r = ws.sample(points, rng)
    sets = {}
    for fn in functions:
        with_qd = len(spec.function(fn).inputs) > 1
        qc, qdc = ws.corners(with_qd)
        y_r = runner.evaluate(full, fn, q_r, qd_r if with_qd else None)
        y_c = runner.evaluate(full, fn, qc, qdc if with_qd else None)
        sets[fn] = (with_qd, qc, qdc, y_r, y_c)
    q_t, qd_t = ws.sample(16, np.random.default_rng(seed + 1))
    full_ns = {fn: runner.time(full, fn, q_t, qd_t, reps) for fn in functions}
    references = []
    if compare_folded:
        # puma560_folded has the numbers folded in too (g0, v_s stay in its struct): the
        # fair reference for what baking in the parameters alone gains
        folded, folded_ops, folded_s = full_library(build_dir, "puma560_folded", log=log)
        for fn in functions:
            with_qd, qc, qdc, y_r, y_c = sets[fn]
            diff = float(np.abs(runner.evaluate(folded, fn, q_r, qd_r if with_qd else None)
                                - y_r).max())
            references.append({
                "function": fn, "puma560_ops": full_ops.get(fn), "puma560_ns": full_ns[fn],
                "folded_ops": folded_ops.get(fn),
                "folded_ns": runner.time(folded, fn, q_t, qd_t, reps),
                "folded_vs_full": diff})

    traj = None
    if trajectory is not None:
        _, tq, tqd = load_log(trajectory)
        traj = (str(trajectory), tq, tqd)

    rows, traj_rows, models = [], [], []
    for tol in tolerances:
        t0 = time.perf_counter()
        pm = prune(spec, ws, tol, functions, b, relative, expanded, seed=seed)
        prune_s = time.perf_counter() - t0
        ev, ops, cc_s, spec_path = build_pruned(pm, build_dir, log)
        models.append({"tol": tol, "spec": str(spec_path), "library": str(ev.lib._name),
                       "prune_seconds": round(prune_s, 2), "compile_seconds": round(cc_s, 1)})
        for fn in functions:
            pf = pm.functions[fn]
            with_qd, qc, qdc, y_r, y_c = sets[fn]
            e_r = float(np.abs(runner.evaluate(ev, fn, q_r, qd_r if with_qd else None)
                               - y_r).max())
            e_c = float(np.abs(runner.evaluate(ev, fn, qc, qdc if with_qd else None)
                               - y_c).max())
            ns = runner.time(ev, fn, q_t, qd_t, reps)
            err = max(e_r, e_c)
            rows.append({
                "tol": tol, "function": fn, "tol_abs": pf.tol, "unit": pf.output.unit,
                "terms_kept": pf.n_kept, "terms_full": pf.n_terms, "ops": ops.get(fn),
                "full_ops": full_ops.get(fn), "ns_median": ns[0], "ns_min": ns[1],
                "ns_max": ns[2], "full_ns": full_ns[fn][0], "bound": pf.bound,
                "err_random": e_r, "err_corners": e_c, "err_max": err,
                "dropped_bound": max(e.dropped_bound for e in pf.elements),
                "ratio_bound": err / pf.bound if pf.bound > 0 and any(
                    e.dropped_bound > 0 for e in pf.elements) else None,
                "ratio_tol": err / pf.tol if pf.tol > 0 else None,
                "ok": bool(err <= pf.tol) if pf.tol > 0 else None,
                "compile_seconds": round(cc_s, 1)})
            log(f"tol {tol:g} {fn}: {pf.n_kept}/{pf.n_terms} terms, {ops.get(fn)} ops, "
                f"{ns[0]:.0f} ns, err {err:.3g} (bound {pf.bound:.3g})")
        if traj is not None:
            res = check_trajectory(ev, full, traj[1], traj[2],
                                   {fn: pm.functions[fn].tol for fn in functions}, functions,
                                   ws, runner)
            traj_rows.append({"tol": tol, **res})

    bases = {}
    if compare_bases:
        for other in BASES:
            if other == basis:
                continue
            ob = Basis.make(other, ws)
            ex = expand_model(spec, [f for f in functions if f != "coriolis_vector"], ob)
            if "coriolis_vector" in functions:
                h = ex["inertia"][0] if "inertia" in ex else expand_function(spec, "inertia",
                                                                             ob)
                tc = time.perf_counter()
                ex["coriolis_vector"] = (christoffel_vector(h, ob), time.perf_counter() - tc)
            counts = {}
            for tol in tolerances:
                pm = prune(spec, ws, tol, functions, ob, relative, ex, seed=seed)
                counts[str(tol)] = {fn: pm.functions[fn].n_kept for fn in functions}
            bases[other] = counts
        bases[basis] = {str(r["tol"]): {} for r in rows}
        for r in rows:
            bases[basis][str(r["tol"])][r["function"]] = r["terms_kept"]

    sym = [time_sympy_expand(fn, sympy_limit) for fn in functions] if sympy_expand else []
    seconds = round(time.perf_counter() - t_start, 1)
    meta = {
        "model": PRUNED_NAME, "from": f"puma560 spec {spec.hash()}",
        "workspace": ws.to_dict(), "basis": b.to_dict(), "basis_text": b.describe(),
        "relative": relative, "tolerances": list(tolerances), "functions": list(functions),
        "points": points, "corners": {fn: int(len(sets[fn][1])) for fn in functions},
        "seed": seed, "reps": reps, "c_flags": C_FLAGS,
        "expand_seconds": {fn: round(expanded[fn][1], 2) for fn in functions},
        "spec_load_seconds": round(load_s, 1),
        "christoffel_equals_spec": same,
        "christoffel_seconds": round(christ_s, 2) if christ_s is not None else None,
        "full_compile_seconds": round(full_s, 1), "sympy_expand": sym,
        "references": references,
        "terms_by_basis": bases, "models": models, "trajectory": traj_rows,
        "machine": platform.platform(), "cpus": os.cpu_count(), "seconds": seconds,
    }
    with open(out_dir / "prune.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r[k] is None else r[k]) for k in FIELDS})
    (out_dir / "prune.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1,
                                                   default=str) + "\n")
    plot(rows, out_dir / "prune.png", functions, ws.label)
    md = report_markdown(rows, meta)
    path = out_dir / "prune.md"
    path.write_text(md)
    log(f"wrote {path} (+ prune.csv, prune.json, prune.png) in {seconds} s")
    return path


def report_table(rows) -> str:
    head = ["tol", "function", "tol (abs)", "terms kept / full", "ops (full)",
            "ns/call (min-max)", "full ns", "certified bound", "measured max err",
            "measured / bound", "<= tol"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        ok = "yes" if r["ok"] else ("round-off" if r["ok"] is None else "NO")
        lines.append("| " + " | ".join([
            _fmt(r["tol"], "g"), r["function"], f"{_fmt(r['tol_abs'])} {r['unit']}",
            f"{r['terms_kept']} / {r['terms_full']}", f"{r['ops']} ({r['full_ops']})",
            f"{r['ns_median']:.0f} ({r['ns_min']:.0f}-{r['ns_max']:.0f})",
            f"{r['full_ns']:.0f}", _fmt(r["bound"]),
            f"{_fmt(r['err_max'])} (random {_fmt(r['err_random'])}, corners "
            f"{_fmt(r['err_corners'])})", _fmt(r["ratio_bound"], ".2g"), ok]) + " |")
    return "\n".join(lines)


def report_markdown(rows, meta) -> str:
    ws = Workspace.from_dict(meta["workspace"])
    box = "\n".join(f"| q{i + 1} | {ws.lo[i]:.4g} | {ws.hi[i]:.4g} | {ws.qd_max[i]:g} |"
                    for i in range(NJ))
    md = [f"# Pruned PUMA 560 dynamics ({meta['model']})", "",
          f"{meta['machine']}, {meta['cpus']} CPUs; {meta['seconds']} s in all. From "
          f"{meta['from'][:26]}...; C compiled with `cc {' '.join(meta['c_flags'])}`.", "",
          f"**Workspace**: {ws.label or 'box'}", "",
          "| joint | q lo [rad] | q hi [rad] | qd max [rad/s] |", "|---|---|---|---|", box, "",
          "**Valid for the default parameters only** (they are baked into the "
          "coefficients). **Guarantee**: inside the box, for every output element, "
          "|pruned - full| <= certified bound <= tol, for the exact functions (double "
          "parameter values; the bound includes the rounding of the kept coefficients to "
          "doubles, 2^-53 relative each). The measured errors also contain the "
          "floating-point round-off of evaluating both C functions (~1e-14 here), which is "
          "what tol = 0 shows. **Outside the box nothing is claimed.**", "",
          f"**Basis**: {meta['basis_text']}.", "",
          f"**Measured**: max over elements of |pruned C - full C| at {meta['points']} "
          "seeded random points in the box and at every corner ("
          + ", ".join(f"{fn} {n}" for fn, n in meta["corners"].items())
          + "); ns per call: median (fastest-slowest) of 15 batches of "
          f"{meta['reps']} calls cycling through 16 points in the box, timed in C through a "
          "function pointer, the full model in the same run. ops: the generator's count "
          "after CSE (`N operations after CSE` in the C). certified bound: the largest over the "
          "elements of (sum of the dropped terms' bounds + the coefficient-rounding "
          "allowance); measured / bound is shown only where terms were dropped (elsewhere "
          "the bound is the rounding allowance alone and the measured figure is evaluation "
          "round-off).", "",
          report_table(rows), ""]
    if meta["references"]:
        md += ["## Reference models", "",
               "The full model (parameters in the struct) and puma560_folded (the parameter "
               "values folded in by the derivation, g0 and v_s left in the struct), compiled "
               "and timed the same way: how much of the gain is baking in the numbers.", "",
               "| function | puma560 ops | puma560 ns (min-max) | puma560_folded ops | "
               "puma560_folded ns (min-max) | max abs folded - full |", "|---|---|---|---|---|---|"]
        for r in meta["references"]:
            a, b = r["puma560_ns"], r["folded_ns"]
            md.append(f"| {r['function']} | {r['puma560_ops']} | {a[0]:.0f} ({a[1]:.0f}-"
                      f"{a[2]:.0f}) | {r['folded_ops']} | {b[0]:.0f} ({b[1]:.0f}-{b[2]:.0f}) | "
                      f"{r['folded_vs_full']:.2g} |")
        md.append("")
    md += ["## Wall times", "",
           f"- loading the puma560 spec: {meta['spec_load_seconds']} s; compiling the full "
           "model's C (once, cached by spec hash): "
           + (f"{meta['full_compile_seconds']} s" if meta["full_compile_seconds"] else
              "cached"),
           "- exact expansion (this module, Fraction coefficients, the spec's own graph): "
           + ", ".join(f"{fn} {s} s" for fn, s in meta["expand_seconds"].items())]
    if meta["christoffel_equals_spec"] is not None:
        md.append(f"- C qd from the expanded H by the Christoffel symbols: "
                  f"{meta['christoffel_seconds']} s, identical to the spec's expansion: "
                  f"{meta['christoffel_equals_spec']}")
    md.append("- pruning, emitting and compiling per tolerance: " + ", ".join(
        f"{m['tol']:g}: {m['prune_seconds']} s + cc {m['compile_seconds']} s"
        for m in meta["models"]))
    for s in meta["sympy_expand"]:
        if s["finished"]:
            md.append(f"- `sympy.expand` of {s['function']} (locals inlined, Float "
                      f"parameters): {s['expand_seconds']} s, {s['terms']} terms")
        else:
            md.append(f"- `sympy.expand` of {s['function']}: stopped after {s['limit']:g} s "
                      f"with {s['elements_done']} of {s['elements']} elements done"
                      + (f" ({s['expand_seconds']} s for those)" if s['expand_seconds']
                         else "") + ": too slow, not used")
    if meta["terms_by_basis"]:
        md += ["", "## Terms kept by basis", "",
               "Same tolerances and workspace; the raw basis is what sympy.expand gives.", ""]
        bases = meta["terms_by_basis"]
        fns = meta["functions"]
        head = ["tol"] + [f"{k}: {fn}" for k in bases for fn in fns]
        md += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for tol in meta["tolerances"]:
            cells = [f"{tol:g}"] + [str(bases[k].get(str(tol), {}).get(fn, "")) for k in bases
                                    for fn in fns]
            md.append("| " + " | ".join(cells) + " |")
    if meta["trajectory"]:
        md += ["", "## Along a logged trajectory", "",
               "| tol | samples (outside the box) | " + " | ".join(
                   f"{fn} max err / tol" for fn in meta["functions"]) + " | met |",
               "|" + "---|" * (3 + len(meta["functions"]))]
        for t in meta["trajectory"]:
            cells = [f"{t['tol']:g}", f"{t['n_points']} ({t['n_outside']})"]
            for fn in meta["functions"]:
                r = t["functions"][fn]
                cells.append(f"{r['max_abs_error']:.3g} / {r['tol']:.3g}")
            cells.append("yes" if t["ok"] else "NO")
            md.append("| " + " | ".join(cells) + " |")
    md += ["", "![ops, ns per call and measured error against tol](prune.png)", ""]
    return "\n".join(md)


def plot(rows, path: Path, functions, title: str = "") -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4))
    colours = dict(zip(FUNCTIONS, ("tab:blue", "tab:orange", "tab:green")))
    for fn in functions:
        sel = [r for r in rows if r["function"] == fn]
        if not sel:
            continue
        c = colours.get(fn, None)
        x = np.array([max(r["tol"], TOL_FLOOR) if r["tol"] > 0 else TOL_FLOOR for r in sel])
        o = np.argsort(x)
        x = x[o]
        sel = [sel[k] for k in o]
        axes[0].plot(x, [r["ops"] for r in sel], "o-", color=c, label=fn)
        axes[0].axhline(sel[0]["full_ops"], color=c, ls="--", lw=1)
        axes[1].plot(x, [r["ns_median"] for r in sel], "o-", color=c, label=fn)
        axes[1].axhline(sel[0]["full_ns"], color=c, ls="--", lw=1)
        xa = np.array([r["tol_abs"] if r["tol_abs"] > 0 else TOL_FLOOR for r in sel])
        axes[2].plot(xa, [max(r["err_max"], 1e-18) for r in sel], "o-", color=c,
                     label=f"{fn} measured")
        axes[2].plot(xa, [max(r["bound"], 1e-18) for r in sel], "x:", color=c,
                     label=f"{fn} certified bound")
    lim = [TOL_FLOOR, max(r["tol_abs"] for r in rows) * 2]
    axes[2].plot(lim, lim, "k-", lw=0.8, label="error = tol")
    for ax, ylabel in zip(axes, ("operations after CSE (dashed: full model)",
                                 "ns per call (dashed: full model)",
                                 "max |pruned - full| over the box")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"tol (0 plotted at {TOL_FLOOR:g})" if ax is not axes[2] else
                      f"absolute tol (0 at {TOL_FLOOR:g})")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[2].legend(fontsize=6)
    fig.suptitle(f"{PRUNED_NAME}: {title}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# -- command line -----------------------------------------------------------------------

def add_arguments(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    from hapgen.codegen.cli_args import nonnegative_float, positive_float, positive_int
    ap.add_argument("--out", default="out/prune", help="output directory (default out/prune)")
    ap.add_argument("--tol", type=nonnegative_float, action="append",
                    help="tolerance (repeatable; default 1e-1 1e-2 1e-3 1e-4 1e-6 0): absolute "
                         "in the output's units, or relative with --relative")
    ap.add_argument("--relative", action="store_true",
                    help="tolerances relative to each output's max over the workspace")
    ap.add_argument("--function", action="append", choices=FUNCTIONS,
                    help="only this function (repeatable; default all three)")
    ap.add_argument("--scene", help="scene TOML whose robot.q0 and joint limits give the box "
                    "(default runtime/scenes/torus.toml)")
    ap.add_argument("--half-width", type=positive_float, default=DEFAULT_HALF_WIDTH,
                    help=f"box half-width round q0, rad (default {DEFAULT_HALF_WIDTH})")
    ap.add_argument("--qd-max", type=positive_float, default=DEFAULT_QD_MAX,
                    help=f"joint-rate bound, rad/s (default {DEFAULT_QD_MAX})")
    ap.add_argument("--box", type=float, nargs=2 * NJ, metavar="Q",
                    help="explicit box instead of a scene: lo1 hi1 lo2 hi2 ... lo6 hi6 (rad)")
    ap.add_argument("--from-log", metavar="CSV", help="box: the hull of this servo log's "
                    "trajectory (+0.05 rad, |qd| + 0.1 rad/s)")
    ap.add_argument("--basis", choices=BASES, default=DEFAULT_BASIS,
                    help=f"expansion basis (default {DEFAULT_BASIS})")
    ap.add_argument("--points", type=positive_int, default=2000,
                    help="seeded random points for the measured error (default 2000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reps", type=positive_int, default=2000, help="calls per timing batch")
    ap.add_argument("--build-dir", type=Path, help="where to compile (default "
                    "out/prune/build, a cache named by spec hash)")
    ap.add_argument("--check-log", metavar="CSV",
                    help="also check every pruned model along this servo log")
    ap.add_argument("--sympy-expand", action="store_true",
                    help="also time sympy.expand on each function (subprocess, --sympy-limit)")
    ap.add_argument("--sympy-limit", type=float, default=120.0)
    ap.add_argument("--no-compare-bases", action="store_true",
                    help="skip counting the terms the other bases keep")
    ap.add_argument("--no-folded", action="store_true",
                    help="skip compiling and timing puma560_folded as a reference")
    return ap


def workspace_from_args(args) -> Workspace:
    if args.box:
        lo, hi = args.box[0::2], args.box[1::2]
        return Workspace(tuple(lo), tuple(hi), (args.qd_max,) * NJ,
                         f"explicit box, |qd| <= {args.qd_max:g} rad/s")
    if args.from_log:
        _, q, qd = load_log(args.from_log)
        return Workspace.from_trajectory(q, qd)
    return Workspace.from_scene(args.scene, args.half_width, args.qd_max)


def run_args(args) -> int:
    ws = workspace_from_args(args)
    path = write_report(args.out, tuple(args.tol) if args.tol else DEFAULT_TOLERANCES, ws,
                        tuple(args.function) if args.function else FUNCTIONS, args.basis,
                        args.relative, args.points, args.seed, args.reps, args.build_dir,
                        sympy_expand=args.sympy_expand, sympy_limit=args.sympy_limit,
                        trajectory=args.check_log,
                        compare_bases=not args.no_compare_bases,
                        compare_folded=not args.no_folded)
    rows = json.loads((path.parent / "prune.json").read_text())["rows"]
    print(report_table(rows))
    return 0 if all(r["ok"] is not False for r in rows) else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m hapgen.runtime.studies.pruning", description=(
        "prune the PUMA 560's H, g and C qd to a scene's workspace by accuracy; emit, "
        "compile and measure the pruned models"))
    add_arguments(ap)
    return run_args(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
