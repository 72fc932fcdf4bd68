"""The thesis' printed formulas for section 3.3, (4.17) and chapter 5, as printed.

Each comparison evaluates a printed formula (typed in from the thesis with numpy,
independently of ``hapgen.derivations.torus``) and the derivation's compiled-free sympy
form at a stated point, and reports the residual.  These numbers are the ones in
``derivations/ERRATA.md`` (``hapgen errata`` prints them; tests/test_errata.py
checks that the two agree).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from hapgen.derivations import torus

# The stated point for every comparison.
PARAMS = {"L1": 0.20, "L2": 0.08, "x_C": 0.0, "y_C": 0.0, "z_C": 0.0}
THETA = np.array([0.3, 0.4])                 # rad
THETA_DOT = np.array([1.0, 0.0])             # rad/s
X_FRONT = np.array([0.05, 0.03, 0.25])       # m, cos(theta1) > 0
X_BEHIND = np.array([0.05, 0.03, -0.25])     # m, cos(theta1) < 0 (behind the base)
X_SIDE = np.array([0.25, 0.03, 0.0])         # m, cos(theta1) = 0


@dataclass
class Comparison:
    equation: str
    agrees: bool
    what: str
    point: str
    residual: float
    inverted: bool = False   # True: a residual near 0 is what shows the print is wrong
    # For a residual whose digits are round-off (an exactly zero quantity, or one over it),
    # ERRATA.md records this bound instead of the digits, e.g. "<= 1e-15" or ">= 1e+10":
    # BLAS kernels, libm and CPUs change the digits, not the bound.
    bound: str | None = None

    def within_bound(self) -> bool:
        op, value = self.bound.split()
        return self.residual <= float(value) if op == "<=" else self.residual >= float(value)


def _derived():
    """Numeric functions of the derivation (lambdified sympy, default parameters)."""
    th = torus.THETA.symbols
    xr = torus.X_R.symbols
    sub = {p.symbol: PARAMS.get(p.name, p.default) for p in torus.PARAMS}
    jv = torus.jacobian(th).subs(sub)
    S = torus.null_space_filter(torus.jacobian(th)).subs(sub)
    theta_r = torus.closest_point(xr).subs(sub)
    jvr = torus.closest_point_jacobian(xr).subs(sub)
    return {
        "E": sp.lambdify([th], torus.position(th).subs(sub), "numpy"),
        "R_v": sp.lambdify([th], torus.frame(th), "numpy"),
        "J_v": sp.lambdify([th], jv, "numpy"),
        "S": sp.lambdify([th], S, "numpy"),
        "theta": sp.lambdify([xr], theta_r, "numpy"),
        "J_vr": sp.lambdify([xr], jvr, "numpy"),
    }


# -- the printed formulas, as printed ------------------------------------------

def printed_position(t):                                       # (3.115)
    L1, L2 = PARAMS["L1"], PARAMS["L2"]
    return np.array([np.sin(t[0]) * (L1 + L2 * np.cos(t[1])), -L2 * np.sin(t[1]),
                     np.cos(t[0]) * (L1 + L2 * np.cos(t[1]))])


def printed_frame(t):                                          # (3.121)
    c1, s1, c2, s2 = np.cos(t[0]), np.sin(t[0]), np.cos(t[1]), np.sin(t[1])
    return np.array([[c1, s1 * s2, s1 * c2], [0, c2, -s2], [-s1, c1 * s2, c1 * c2]])


def printed_angular_velocity(t, td):                           # (3.123)
    return np.array([td[1], td[0] * np.cos(t[1]), -td[1] * np.sin(t[1])])


def printed_jacobian(t):                                       # (3.129)
    L1, L2 = PARAMS["L1"], PARAMS["L2"]
    c2, s2 = np.cos(t[1]), np.sin(t[1])
    return np.array([[L1 + L2 * c2, 0, 0, 0, c2, -s2], [0, -L2, 0, 1, 0, 0]]).T


def printed_closest_point(x):                                  # (3.135)
    L1 = PARAMS["L1"]
    t1 = np.arctan2(x[0], x[2])
    t2 = np.arctan2((0 - x[1]) * np.cos(t1), x[2] - L1 * np.cos(t1))
    return np.array([t1, t2])


def printed_jvr(x):                                            # (3.138)-(3.143)
    L1 = PARAMS["L1"]
    xr, yr, zr = x
    c1, s1 = np.cos(np.arctan2(xr, zr)), np.sin(np.arctan2(xr, zr))
    q = xr**2 + zr**2
    den = (zr - L1 * c1) ** 2 + yr**2 * c1**2
    with np.errstate(all="ignore"):
        return np.array([
            [zr / q, 0.0, -xr / q],
            [1 / den * yr * zr**2 * s1 / q, -(zr - L1 * c1) * c1 / den,
             yr / den * (c1 - xr * zr * s1 / q)]])


# -- comparisons --------------------------------------------------------------

def _fmt(x) -> str:
    return "(" + ", ".join(f"{v:g}" for v in x) + ")"


def _dist_to(x, theta, d):
    return np.linalg.norm(np.asarray(d["E"](theta), dtype=float).ravel() - x)


def compare() -> list[Comparison]:
    d = _derived()
    th, td = THETA, THETA_DOT
    pt = "L1 = 0.20 m, L2 = 0.08 m, C = 0"
    jv = np.asarray(d["J_v"](th), dtype=float)
    S = np.asarray(d["S"](th), dtype=float)
    out = []

    e = np.asarray(d["E"](th), dtype=float).ravel()
    out.append(Comparison("(3.115)", True, "E(theta)", f"{pt}, theta = (0.3, 0.4) rad",
                          np.abs(printed_position(th) - e).max(), bound="<= 1e-15"))
    out.append(Comparison("(3.121)", True, "R_v", "theta = (0.3, 0.4) rad",
                          np.abs(printed_frame(th) - np.asarray(d["R_v"](th), float)).max(),
                          bound="<= 1e-15"))
    tangent2 = np.asarray(sp.lambdify([torus.THETA.symbols], torus.position(
        torus.THETA.symbols).diff(torus.THETA.symbols[1]).subs(
        {torus.L1: PARAMS["L1"], torus.L2: PARAMS["L2"]}), "numpy")(th), float).ravel()
    j2 = printed_frame(th)[:, 1]
    out.append(Comparison("(3.117)-(3.119)", False, "j2 is a unit theta2 tangent",
                          "theta = (0.3, 0.4) rad; |dT/dtheta2 / |dT/dtheta2| - j2|",
                          np.linalg.norm(tangent2 / np.linalg.norm(tangent2) - j2)))
    w_correct = jv[3:, :] @ td
    out.append(Comparison("(3.122)-(3.123)", False, "w_z of the end-point frame",
                          "theta = (0.3, 0.4) rad, theta_dot = (1, 0) rad/s",
                          np.abs(printed_angular_velocity(th, td) - w_correct).max()))
    out.append(Comparison("(3.129)", True, "J_v", "theta = (0.3, 0.4) rad",
                          np.abs(printed_jacobian(th) - jv).max(), bound="<= 1e-15"))
    for name, x, agrees in (("cos(theta1) > 0", X_FRONT, True),
                            ("cos(theta1) < 0", X_BEHIND, False)):
        tp, tc = printed_closest_point(x), np.asarray(d["theta"](x), float).ravel()
        out.append(Comparison("(3.135)", agrees, f"theta(x_r), {name}: distance printed - "
                              "nearest point", f"{pt}, x_r = {_fmt(x)} m",
                              _dist_to(x, tp, d) - _dist_to(x, tc, d),
                              bound="<= 1e-15" if agrees else None))
    with np.errstate(all="ignore"):
        tp = printed_closest_point(X_SIDE)
    out.append(Comparison("(3.135)", False, "theta(x_r), cos(theta1) = 0: printed theta2 "
                          "= atan2(0, 0); residual |theta2 printed - theta2|",
                          f"{pt}, x_r = {_fmt(X_SIDE)} m",
                          abs(tp[1] - float(np.asarray(d["theta"](X_SIDE), float)[1, 0]))))
    for name, x, agrees in (("cos(theta1) > 0", X_FRONT, True),
                            ("cos(theta1) < 0", X_BEHIND, True),
                            ("cos(theta1) = 0", X_SIDE, False)):
        r = np.abs(printed_jvr(x) - np.asarray(d["J_vr"](x), float)).max()
        # at cos(theta1) = 0 the error is 1 / (the round-off left in cos(theta1))
        out.append(Comparison("(3.139)-(3.143)", agrees, f"J_vr, {name}",
                              f"{pt}, x_r = {_fmt(x)} m", r,
                              bound="<= 1e-13" if agrees else ">= 1e+10"))
    sxw = S[:3, 3:]
    out.append(Comparison("(5.33)", False, "lower-left block of S equals S_xw",
                          "theta = (0.3, 0.4) rad; max|S_wx - S_xw|",
                          np.abs(S[3:, :3] - sxw).max()))
    # (5.49) as printed: J_c = J_v ([J_vr 0] blkdiag(R_v, R_v) - I), where the only I that
    # fits the dimensions is the 2x6 [I_2 0]; evaluated at the nearest point of X_FRONT.
    t_f = np.asarray(d["theta"](X_FRONT), float).ravel()
    rv_f = np.asarray(d["R_v"](t_f), float)
    x_sel = np.hstack([np.asarray(d["J_vr"](X_FRONT), float) @ rv_f, np.zeros((2, 3))])
    jv_f = np.asarray(d["J_v"](t_f), float)
    s_f = np.asarray(d["S"](t_f), float)
    j_c = jv_f @ (x_sel - np.hstack([np.eye(2), np.zeros((2, 4))]))
    out.append(Comparison("(5.49)-(5.50)", False, "S + S J_c = 0 with J_c = J_v([J_vr 0] "
                          "blkdiag(R_v, R_v) - I)", f"{pt}, x_r = {_fmt(X_FRONT)} m; "
                          "max|S + S J_c|", np.abs(s_f + s_f @ j_c).max()))
    # J_e on the torus: smallest singular value (J_e^-T of (5.45), (5.54) needs it > 0)
    x_on = np.asarray(d["E"](th), float).ravel()
    jvr_on = np.asarray(d["J_vr"](x_on), float)
    rv = np.asarray(d["R_v"](th), float)
    je = jv @ np.hstack([jvr_on @ rv, np.zeros((2, 3))]) - np.eye(6)
    out.append(Comparison("(5.45), (5.54)", False, "J_e^-T exists (needs the smallest "
                          "singular value of J_e > 0)", "x_r = E(0.3, 0.4) on the torus; "
                          "smallest singular value of J_e",
                          np.linalg.svd(je, compute_uv=False).min(), inverted=True,
                          bound="<= 1e-15"))
    twist = np.array([0.0, 0.0, 0.0, 0.1, 0.2, 0.3])
    out.append(Comparison("(5.31)", False, "angular rows of De_dot = J_e Dx_dot_r are zero",
                          "x_r = E(0.3, 0.4), Dx_dot_r = (0, 0, 0, 0.1, 0.2, 0.3); "
                          "max|angular part|", np.abs((je @ twist)[3:]).max()))
    return out


def format_table(rows: list[Comparison]) -> str:
    lines = ["equation         | agrees | residual   | what | point",
             "-----------------|--------|------------|------|------"]
    for r in rows:
        lines.append(f"{r.equation:<16} | {'yes' if r.agrees else 'NO':<6} | "
                     f"{f'{r.residual:.3g}' if r.bound is None else r.bound:<10} | {r.what} | "
                     f"{r.point}")
    return "\n".join(lines)
