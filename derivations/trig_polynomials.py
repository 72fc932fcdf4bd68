"""Sparse polynomials with exact coefficients in the sines and cosines of six joint angles.

A polynomial is a dict {packed monomial: Fraction}; a monomial packs the exponents of
X_0..X_5, Y_0..Y_5, qd_0..qd_5 into one int, 8 bits each, so that multiplying monomials
is adding ints.  (X_i, Y_i) is the :class:`Basis` of joint i (sin and cos of q_i, or of
q_i about the centre of its interval); :class:`PolyRing` applies the basis identity that
removes X_i^2 on every product, so that each polynomial has one canonical form.
:func:`eval_polys` evaluates polynomials with float coefficients in numpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from hapgen.derivations.joint_workspace import NJ, Workspace
from hapgen.derivations.trig_bounds import (INFLATE, TWO_PI, cos_abs_max, cos_range,
                                            sin_abs_max, trig_monomial_max)

BASES = ("raw", "angles", "centred")
DEFAULT_BASIS = "angles"
BITS = 8                     # bits per exponent in a packed monomial
MASK = (1 << BITS) - 1
NVARS = 3 * NJ               # X_0..X_5, Y_0..Y_5, qd_0..qd_5
X_HIGH = sum(((MASK ^ 1) << (BITS * i)) for i in range(NJ))   # X exponent >= 2 somewhere


def var(k: int) -> int:
    return 1 << (BITS * k)


def exponents(m: int) -> list[int]:
    return [(m >> (BITS * k)) & MASK for k in range(NVARS)]


def clean(p: dict) -> dict:
    return {m: c for m, c in p.items() if c}


def add_polys(a: dict, b: dict, scale=1) -> dict:
    r = dict(a)
    for m, c in b.items():
        v = r.get(m, 0) + (c * scale if scale != 1 else c)
        if v:
            r[m] = v
        else:
            r.pop(m, None)
    return r


@dataclass(frozen=True)
class Basis:
    """Per joint the pair (X_i, Y_i) the polynomials are written in (see
    :mod:`hapgen.derivations.reduction`).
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
                wrapped = math.remainder(mid, TWO_PI)          # in [-pi, pi]
                half = max(min(wrapped / 2, 1.5), -1.5)        # keep tan finite
                ts.append(Fraction(round(math.tan(half) * 1024), 1024))
            return cls(kind, ws, t=tuple(ts))
        return cls(kind, ws)

    # centre angles (centred basis)
    def centre(self, i: int) -> float:
        """m_i in double, on the same 2 pi branch as the box."""
        m = 2.0 * math.atan(float(self.t[i]))
        mid = 0.5 * (self.workspace.lo[i] + self.workspace.hi[i])
        return m + TWO_PI * round((mid - m) / TWO_PI)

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
        X, Y = var(i), var(NJ + i)
        one = Fraction(1)
        if self.kind == "raw" or (self.kind == "angles" and self.small[i] == "c"):
            return {X: one}, {Y: one}
        if self.kind == "angles":
            return {Y: one}, {X: one}
        sm, cm = self.sin_cos_centre(i)     # sin(m + d) = sm cos d + cm sin d, cos d = 1 - Y
        return (clean({0: sm, Y: -sm, X: cm}), clean({0: cm, Y: -cm, X: -sm}))

    def derivatives(self, i: int):
        """(dX_i/dq_i, dY_i/dq_i) as polynomials."""
        X, Y = var(i), var(NJ + i)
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


class PolyRing:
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
        if not any(m & X_HIGH for m in p):
            return p
        out = {}
        for m, c in p.items():
            if not m & X_HIGH:
                out[m] = out.get(m, 0) + c
                continue
            terms = [(m, c)]
            for i in range(NJ):
                e = (m >> (BITS * i)) & MASK
                if e < 2:
                    continue
                k, sh = e // 2, BITS * i
                ysh = BITS * (NJ + i)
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
        sx, sy = BITS * i, BITS * (NJ + i)
        out = {}
        for m, c in p.items():
            a, b = (m >> sx) & MASK, (m >> sy) & MASK
            if a:
                base = m - (1 << sx)
                for mm, cc in dx.items():
                    out[base + mm] = out.get(base + mm, 0) + a * c * cc
            if b:
                base = m - (1 << sy)
                for mm, cc in dy.items():
                    out[base + mm] = out.get(base + mm, 0) + b * c * cc
        return self.reduce({m: c for m, c in out.items() if c})


def float_poly(p: dict) -> dict:
    return {m: float(c) for m, c in p.items()}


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
    plan = monomial_plan(monos)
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


def monomial_plan(monos) -> list[tuple[int, int, int]]:
    """[(monomial, parent, variable)]: each monomial is its parent times one variable,
    parents first; intermediate monomials are added where needed."""
    have = {0}
    plan = []

    def ensure(m):
        if m in have:
            return
        e = exponents(m)
        # the parent: remove one factor of the variable with the largest exponent, preferring
        # a parent we already have
        cands = [v for v in range(NVARS) if e[v]]
        v = next((v for v in cands if m - var(v) in have), None)
        if v is None:
            v = max(cands, key=lambda k: (e[k], -k))
        ensure(m - var(v))
        have.add(m)
        plan.append((m, m - var(v), v))
    for m in sorted(monos, key=lambda m: (sum(exponents(m)), m)):
        ensure(m)
    return plan
