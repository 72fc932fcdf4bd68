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


def symbolic_zero(m) -> float:
    """0 if sympy simplifies every entry to zero, inf otherwise (not proved)."""
    m = sp.Matrix(m).applyfunc(lambda e: sp.simplify(sp.expand_trig(e)))
    return 0.0 if m.is_zero_matrix else float("inf")
