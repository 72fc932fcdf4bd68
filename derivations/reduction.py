"""Model reduction by accuracy: the PUMA 560 dynamics pruned to a workspace.

Like the thesis' explicit PUMA model (APPENDIX), which dropped small terms, this module
drops the terms of H(q) (``inertia``), g(q) (``gravity``) and C(q, qd) qd
(``coriolis_vector``) whose bound over a workspace (a box of joint angles and rates,
:mod:`hapgen.derivations.joint_workspace`) is below a tolerance.  The rest is a model of its
own (``puma560_pruned``: same function names, inputs and outputs as ``puma560``), made a
ModelSpec for the generator by :mod:`hapgen.derivations.reduction_spec`.  The study that
emits, compiles, measures and checks it along a scene's run is
:mod:`hapgen.runtime.studies.pruning`.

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
   same job far more slowly (see
   :func:`hapgen.runtime.studies.pruning_measure.time_sympy_expand`).
3. **Basis** (``basis=``, :mod:`hapgen.derivations.trig_polynomials`), per joint i a pair
   (X_i, Y_i) and the identity that removes X_i^2, so that every element has one canonical
   expansion and terms that cancel through sin^2 + cos^2 = 1 are merged:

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
   interval of |X^a Y^b| (:mod:`hapgen.derivations.trig_bounds`) x qd_max^k for each qd
   factor.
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
   :func:`hapgen.runtime.studies.pruning_check.check_trajectory` reports how many samples
   of a trajectory leave the box.

Tolerances are absolute, in the output's units (kg m^2 = N m s^2 for H, N m for g and
C qd), or (``relative=True``) relative to the output's largest |element| sampled over the
workspace (seeded random points and the box corners; the sampled maximum is <= the true
one, so the absolute tolerance used is conservative).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Sequence

import numpy as np
import sympy as sp

from hapgen.derivations.joint_workspace import NJ, Workspace
from hapgen.derivations.reduction_spec import pruned_spec
from hapgen.derivations.spec import FunctionSpec, ModelSpec, Output
from hapgen.derivations.trig_bounds import INFLATE
from hapgen.derivations.trig_polynomials import (DEFAULT_BASIS, Basis, PolyRing, add_polys,
                                                 eval_polys, exponents, float_poly, var)

FUNCTIONS = ("inertia", "gravity", "coriolis_vector")
DEFAULT_TOLERANCES = (1e-1, 1e-2, 1e-3, 1e-4, 1e-6, 0.0)
PRUNED_NAME = "puma560_pruned"
COEF_ROUNDING = 2.0 ** -53    # relative rounding of a coefficient to a double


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
    ring = PolyRing(basis)
    env: dict = {}
    for s, v in _spec_params(spec, params).items():
        env[s] = {0: v} if v else {}
    for i in range(NJ):
        q = sp.Symbol(f"q_{i}", real=True)
        s, c = basis.sin_cos(i)
        env[sp.sin(q)], env[sp.cos(q)] = s, c
        env[sp.Symbol(f"qd_{i}", real=True)] = {var(2 * NJ + i): Fraction(1)}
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
                r = add_polys(r, conv(a))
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

    # only the locals the outputs need: the guards' (sums of |output|) are not polynomials
    needed = set().union(*(e.free_symbols for o in f.outputs for e in o.exprs))
    for name, e in reversed(f.locals):
        if name in needed:
            needed |= e.free_symbols
    for name, e in f.locals:
        if name in needed:
            env[name] = conv(e)
    return [conv(e) for o in f.outputs for e in o.exprs]


def christoffel_vector(h_polys: list[dict], basis: Basis) -> list[dict]:
    """C(q, qd) qd from the expanded H by the Christoffel symbols, as the spec defines C:
    (C qd)_k = sum_ij (dH_kj/dq_i - 1/2 dH_ij/dq_k) qd_i qd_j.  Exactly the polynomial that
    expanding the spec's coriolis_vector gives (tests check it), and much faster."""
    ring = PolyRing(basis)
    h = [[h_polys[r * NJ + c] for c in range(NJ)] for r in range(NJ)]
    dh = [[[ring.diff(h[r][c], i) for c in range(NJ)] for r in range(NJ)] for i in range(NJ)]
    qd = [var(2 * NJ + i) for i in range(NJ)]
    out = []
    half = Fraction(1, 2)
    for k in range(NJ):
        acc: dict = {}
        for i in range(NJ):
            for j in range(NJ):
                term = add_polys(dh[i][k][j], dh[k][i][j], -half)
                shift = qd[i] + qd[j]
                acc = add_polys(acc, {m + shift: c for m, c in term.items()})
        out.append(acc)
    return out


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


class TermBounder:
    def __init__(self, basis: Basis):
        self.basis = basis
        self._cache: dict = {}
        self.qd_max = basis.workspace.qd_max

    def monomial(self, m: int) -> float:
        b = self._cache.get(m)
        if b is None:
            e = exponents(m)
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


def prune_element(poly: dict, bounder: TermBounder, tol: float) -> PrunedElement:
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
        return eval_polys([float_poly(e.kept) for e in pf.elements], self.basis, q, qd)

    def call(self, function: str, *inputs, params=None):
        """Evaluator interface (hapgen.codegen.evaluate): one point; params are not used."""
        f = self.functions[function]
        q = np.asarray(inputs[0], float).reshape(1, NJ)
        qd = np.asarray(inputs[1], float).reshape(1, NJ) if len(inputs) > 1 else None
        return [self.evaluate(function, q, qd)[0].reshape(f.output.shape)]


def prune(spec: ModelSpec, workspace: Workspace, tol: float | dict = 1e-3,
          functions: Sequence[str] = FUNCTIONS,
          basis: str | Basis = DEFAULT_BASIS, relative: bool = False,
          expanded: dict | None = None, params: dict | None = None,
          coriolis: str = "spec", scale_points: int = 2000, seed: int = 0,
          log=None) -> PrunedModel:
    """Prune ``functions`` of ``spec`` (the puma560 spec) over ``workspace`` to ``tol``
    (absolute, or relative to each output's sampled max with ``relative``; a dict gives
    one per function).
    ``expanded``: the result of :func:`expand_model` for the same basis, to reuse."""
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
        bounder = TermBounder(b)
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
        polys = [float_poly(p) for p in expanded[fn][0]]
        q, qd = ws.sample(n, rng)
        qc, qdc = ws.corners(with_qd=fn == "coriolis_vector")
        y = eval_polys(polys, basis, np.vstack([q, qc]), np.vstack([qd, qdc]))
        out[fn] = float(np.abs(y).max())
    return out
