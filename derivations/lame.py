"""The Lamé-curve walls of the shift mechanism (thesis 4.3, (4.23)-(4.29)).

A Lamé curve L(a, b): |(x - x0)/a|^n + |(y - y0)/b|^n = 1.  A point P that went through
the wall lies on a similar curve L1 (a1/b1 = a2/b2, (4.25)); it is pushed back to the point
of the wall L2 where the slope equals L1's slope at P (4.26)-(4.27), which (4.28) shows is
on the ray from the centre through P.  On that ray the point of L2 is

    P_d = P0 + (P - P0) rho^(-1/n),   rho = |(x_p - x0)/a2|^n + |(y_p - y0)/b2|^n,

i.e. y_pd = y0 + a2 b2 (y_p - y0) / (b2^n (x_p - x0)^n + a2^n (y_p - y0)^n)^(1/n).
The print of (4.29) has the exponent n - 1 instead of 1/n (see ERRATA.md).  The servo
controller (runtime/servo/servo.cpp) uses the derived form; ``checks()`` proves it here.
"""
from __future__ import annotations

import numpy as np
import sympy as sp

from hapgen.derivations.torus_printed import Comparison


def push_back(p, centre, a2, b2, n):
    """The derived push-back point on L2 (numpy): P_d = P0 + (P - P0) rho^(-1/n) with
    rho = |dx/a2|^n + |dy/b2|^n.  The powers are taken of the ratios to their largest,
    m = max(|dx/a2|, |dy/b2|), so rho^(-1/n) = (1/m) (sum of ratios^n)^(-1/n) with the sum
    in [1, 2]: no overflow or underflow even for n = 1e4."""
    if not (np.isfinite(n) and n > 1):
        raise ValueError(f"Lame exponent n = {n}: must be finite and > 1 (a smooth convex "
                         "curve)")
    d = np.asarray(p, float) - np.asarray(centre, float)
    u = np.abs([d[0] / a2, d[1] / b2])
    m = u.max()
    if not m > 0:
        raise ValueError(f"P = {tuple(p)} is at the curve's centre: no ray to push along")
    total = np.sum((u / m) ** n)
    return np.asarray(centre, float) + d * (total ** (-1.0 / n) / m)


def push_back_printed(p, centre, a2, b2, n):
    """(4.29) as printed."""
    xp, yp = p
    x0, y0 = centre
    y_pd = y0 + a2 * b2 * (yp - y0) / (b2**n * (xp - x0) ** n + a2**n * (yp - y0) ** n) ** (n - 1)
    x_pd = x0 + (y_pd - y0) * (xp - x0) / (yp - y0)
    return np.array([x_pd, y_pd])


def checks() -> list[tuple[str, sp.Expr]]:
    """Symbolic facts about the derived push-back (each expression simplifies to 0), for
    an even exponent n = 2k and a point in the first quadrant of the curve's centre."""
    x, y, a, b, k = sp.symbols("x y a b k", positive=True)
    n = 2 * k
    rho = (x / a) ** n + (y / b) ** n
    s = rho ** (-1 / n)
    xd, yd = s * x, s * y
    on_curve = sp.simplify((xd / a) ** n + (yd / b) ** n - 1)
    # slope of L1 (through P, similar to L2) at P equals the slope of L2 at P_d (4.27)
    slope = lambda u, v: -(b / a) ** n * (u / v) ** (n - 1)      # noqa: E731
    same_slope = sp.simplify(sp.powsimp(sp.expand_power_base(slope(x, y) - slope(xd, yd),
                                                             force=True), force=True))
    closed_form = sp.simplify(yd - a * b * y / (b**n * x**n + a**n * y**n) ** (1 / n))
    return [("P_d on L2", on_curve), ("slope at P_d = slope of L1 at P (4.27)", same_slope),
            ("y_pd = y0 + a2 b2 (y_p - y0)/(b2^n dx^n + a2^n dy^n)^(1/n)", closed_form)]


POINT = (0.05, 0.1)
CENTRE = (0.0, 0.0)
A2, B2, N = 0.1, 0.2, 12


def compare() -> list[Comparison]:
    derived = push_back(POINT, CENTRE, A2, B2, N)
    printed = push_back_printed(POINT, CENTRE, A2, B2, N)
    rho = abs(derived[0] / A2) ** N + abs(derived[1] / B2) ** N
    where = f"P = {POINT}, centre (0, 0), a2 = {A2}, b2 = {B2}, n = {N} (P inside L2)"
    return [
        Comparison("(4.29)", False, "push-back point on L2: printed against derived",
                   where, float(np.abs(printed - derived).max())),
        Comparison("(4.28)", True, "derived point is on L2 (|rho - 1|)", where, abs(rho - 1.0)),
    ]
