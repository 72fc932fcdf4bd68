"""Rigorous bounds of sin and cos over an interval of angles.

The extremes of sin and cos over [lo, hi] are at the ends or at the critical angles
(sin: +-pi/2 + 2 k pi, cos: 0 and pi + 2 k pi), those of |sin|^a |cos|^b also where
tan^2 = a / b.  Every bound is widened outward (1e-15 absolute, or 1e-12 relative) so that
the rounding of its float evaluation cannot make it too small.
:mod:`hapgen.derivations.reduction` bounds the terms of a model over a workspace with them.
"""
from __future__ import annotations

import math

INFLATE = 1.0 + 1e-12         # relative margin on every float bound
TWO_PI = 2.0 * math.pi
_WIDEN = 1e-15                # absolute outward margin of sin_range and cos_range


def _hits(lo: float, hi: float, c: float, period: float) -> bool:
    """Whether c + k period lies in [lo, hi] for some integer k."""
    k = math.ceil((lo - c) / period - 1e-12)
    return c + k * period <= hi + 1e-12


def sin_range(lo: float, hi: float) -> tuple[float, float]:
    """(min, max) of sin over [lo, hi], widened outward by 1e-15 and clipped to [-1, 1]:
    the extremes are at the ends or at pi/2 + 2 k pi (max 1) and -pi/2 + 2 k pi (min -1)."""
    if hi < lo:
        raise ValueError(f"empty interval [{lo}, {hi}]")
    if hi - lo >= TWO_PI:
        return -1.0, 1.0
    a, b = math.sin(lo), math.sin(hi)
    mx = 1.0 if _hits(lo, hi, math.pi / 2, TWO_PI) else max(a, b) + _WIDEN
    mn = -1.0 if _hits(lo, hi, -math.pi / 2, TWO_PI) else min(a, b) - _WIDEN
    return max(mn, -1.0), min(mx, 1.0)


def cos_range(lo: float, hi: float) -> tuple[float, float]:
    """(min, max) of cos over [lo, hi] (extremes at 2 k pi and pi + 2 k pi), widened
    outward by 1e-15 and clipped to [-1, 1]."""
    if hi < lo:
        raise ValueError(f"empty interval [{lo}, {hi}]")
    if hi - lo >= TWO_PI:
        return -1.0, 1.0
    a, b = math.cos(lo), math.cos(hi)
    mx = 1.0 if _hits(lo, hi, 0.0, TWO_PI) else max(a, b) + _WIDEN
    mn = -1.0 if _hits(lo, hi, math.pi, TWO_PI) else min(a, b) - _WIDEN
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
