"""What every identity check shares: the identity, its result, running it, a proof by sympy.

A numeric identity is a residual function evaluated at seeded random points through an
evaluator (any backend: sympy, our C, CasADi); it passes when its worst residual is
<= its tolerance.  A symbolic one passes when sympy simplifies it to zero.  The identities
of each model (:mod:`hapgen.derivations.identities` for the torus and the registry,
robot_identities, dumbbell_identities, derivative_identities, recursive_identities) are
built on this module, which imports none of them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import sympy as sp

TOL = 1e-12


@dataclass
class Result:
    identity: str
    equation: str
    where: str
    points: int
    residual: float
    tolerance: float

    @property
    def passed(self) -> bool:
        return bool(np.isfinite(self.residual) and self.residual <= self.tolerance)


@dataclass
class NumericIdentity:
    name: str
    equation: str
    residual: Callable  # (evaluator, sample) -> float
    tolerance: float = TOL


def run_numeric(identities, evaluator, samples, where=None) -> list[Result]:
    results = []
    for ident in identities:
        worst = 0.0
        for s in samples:
            try:
                r = float(ident.residual(evaluator, s))
            except Exception:  # a crash or domain error is a failure, not a pass
                r = float("inf")
            worst = r if not np.isfinite(r) else max(worst, r)
            if not np.isfinite(worst):
                break
        results.append(Result(ident.name, ident.equation, where or evaluator.name,
                              len(samples), worst, ident.tolerance))
    return results


def _polynomial_like(e) -> bool:
    """e is built of +, *, integer powers, rationals, symbols and undefined functions of
    symbols (with their derivatives), each of which is then an independent value."""
    if e.is_Rational or e.is_Symbol or isinstance(e, (sp.core.function.AppliedUndef,
                                                       sp.Derivative)):
        return True
    if e.is_Pow:
        return e.exp.is_Integer and _polynomial_like(e.base)
    return (e.is_Add or e.is_Mul) and all(_polynomial_like(a) for a in e.args)


def _trig_polynomial_zero(e) -> bool | None:
    """Decide e == 0 exactly where e is a rational function of symbols (and undefined
    functions of them) and of sines and cosines of symbols: with s_i = sin(a_i),
    c_i = cos(a_i), e = 0 for every real value iff its numerator lies in the ideal
    (s_i^2 + c_i^2 - 1), i.e. iff its remainder on division by s_i^2 + c_i^2 - 1 in each
    s_i (a Groebner basis: the leading terms s_i^2 are coprime) is the zero polynomial; a
    non-zero remainder A(c) + s B(c) is non-zero somewhere on the circles.  None where e
    is outside that class (radicals, atan2, floats): the caller simplifies."""
    if any(not p.exp.is_Integer for p in e.atoms(sp.Pow)) or e.has(sp.Float):
        return None                     # a radical or a float: before the costly together()
    angles = sorted({t.args[0] for t in e.atoms(sp.sin, sp.cos)}, key=str)
    if not all(a.is_Symbol for a in angles):
        return None
    sc = [(sp.Dummy("s"), sp.Dummy("c")) for _ in angles]
    e = e.xreplace({f(a): d for a, pair in zip(angles, sc) for f, d in zip((sp.sin, sp.cos), pair)})
    num, den = sp.fraction(sp.together(e))
    if not (_polynomial_like(num) and _polynomial_like(den)):
        return None
    rem = []
    for x in (num, den):
        x = sp.expand(x)
        for s, c in sc:
            if x.has(s):
                x = sp.expand(sp.rem(x, s**2 + c**2 - 1, s))
        rem.append(x)
    if rem[1] == 0:        # undefined on the circles: not this method's to decide
        return None
    return rem[0] == 0


def symbolic_zero(m) -> float:
    """0 if every entry is proved zero, inf otherwise (not proved).  Trigonometric
    polynomials and rational functions by reduction modulo sin^2 + cos^2 = 1 (exact, and
    fast); anything else by sympy's simplify."""
    def zero(e):
        e = sp.expand_trig(e)
        decided = _trig_polynomial_zero(e)
        return decided if decided is not None else sp.simplify(e) == 0
    return 0.0 if all(zero(e) for e in sp.Matrix(m)) else float("inf")
