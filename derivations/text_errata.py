"""Claims in the prose of chapters 3-5 that can be computed, for derivations/ERRATA.md.

Each claim is checked against the derivation (derivations/torus.py, the generated PUMA
spec), not against the print; the rows of ERRATA.md's 'The text of chapters 3-5' table
that are checked by reading have no code.  Stated point as in torus_printed.py.
"""
from __future__ import annotations

import numpy as np
import sympy as sp

from hapgen.derivations import torus
from hapgen.derivations.torus_printed import PARAMS, THETA, X_FRONT, Comparison, _derived, printed_frame, \
    printed_position

KP = 5000.0                                           # N/m, the servo's k_p (lyapunov.KP)


def _squared_distance_hessian(theta) -> np.ndarray:
    """Hessian of F = 1/2 k_p dist(x, torus)^2 with respect to the robot position x at the
    torus point E(theta): sympy on the closed-form distance of a ring torus (axis y)."""
    x, y, z = sp.symbols("x y z", real=True)
    L1, L2 = PARAMS["L1"], PARAMS["L2"]
    dist = sp.sqrt((sp.sqrt(x**2 + z**2) - L1) ** 2 + y**2) - L2
    F = sp.Rational(1, 2) * KP * dist**2
    hess = sp.lambdify([x, y, z], sp.hessian(F, (x, y, z)), "numpy")
    return np.asarray(hess(*printed_position(theta)), float)


def compare() -> list[Comparison]:
    d = _derived()
    th = THETA
    jv = np.asarray(d["J_v"](th), float)
    S = np.asarray(d["S"](th), float)
    sv_S = np.linalg.svd(S, compute_uv=False)
    out = []
    # (3.117): the tangents dT/dtheta_i "define the unit vectors"; their lengths
    sub = {torus.L1: PARAMS["L1"], torus.L2: PARAMS["L2"], torus.x_C: 0, torus.y_C: 0,
           torus.z_C: 0}
    ths = torus.THETA.symbols
    t1 = sp.lambdify([ths], torus.position(ths).diff(ths[0]).xreplace(sub), "numpy")
    out.append(Comparison("(3.117) text", False, "dT/dtheta1 is a unit vector: "
                          "| |dT/dtheta1| - 1 |", "theta = (0.3, 0.4) rad",
                          abs(np.linalg.norm(np.asarray(t1(th), float)) - 1.0)))
    # (3.134): the z component of (E - x_r) x k2 (the printed (3.132), (3.133) are its x, y)
    e, k2 = printed_position(th), printed_frame(th)[:, 2]
    cz = np.cross(e - X_FRONT, k2)[2]
    c1, s1, c2, s2 = np.cos(th[0]), np.sin(th[0]), np.cos(th[1]), np.sin(th[1])
    p134 = -X_FRONT[0] * s2 - X_FRONT[1] * s1 * c2 + PARAMS["L1"] * s1 * s2
    out.append(Comparison("(3.134)", False, "(3.134) is the z component of "
                          "|E - x_r| (u x k2): |printed - z component|",
                          "theta = (0.3, 0.4) rad, x_r = (0.05, 0.03, 0.25) m", abs(p134 - cz)))
    # (3.132)-(3.134) symbolically: the components of (E - x_r) x k2 (|E - x_r| (u x k2))
    t1_, t2_ = sp.symbols("theta1 theta2", real=True)
    xr = sp.symbols("x_r y_r z_r", real=True)
    xc = (torus.x_C, torus.y_C, torus.z_C)
    c1_, s1_, c2_, s2_ = sp.cos(t1_), sp.sin(t1_), sp.cos(t2_), sp.sin(t2_)
    cross = (torus.position((t1_, t2_)) - sp.Matrix(xr)).cross(torus.frame((t1_, t2_))[:, 2])
    printed = sp.Matrix([
        (xc[1] - xr[1]) * c1_ * c2_ + (xc[2] - xr[2]) * s2_ + torus.L1 * c1_ * s2_,      # (3.132)
        (xc[2] - xr[2]) * s1_ * c2_ - (xc[0] - xr[0]) * c1_ * c2_,                      # (3.133)
        (xc[0] - xr[0]) * s2_ + (xc[1] - xr[1]) * s1_ * c2_ + torus.L1 * s1_ * s2_])    # (3.134)
    signs = [sp.simplify(printed[i] - cross[i]) == 0 for i in range(2)] + \
        [sp.simplify(printed[2] + cross[2]) == 0]
    out.append(Comparison("(3.132)–(3.133)", True, "symbolic: (3.132), (3.133) are the x, y "
                          "components of (E - x_r) x k2 and (3.134) minus its z component; "
                          "residual = number of the three that fail", "any theta, x_r, C",
                          float(3 - sum(signs))))
    # 5.1: "S is the projection on the null space of J_v": it projects on null(J_v^T)
    out.append(Comparison("(5.6) text", False, "S projects on null(J_v): rank S - dim "
                          "null(J_v) (dim null(J_v) = 0, J_v has full column rank)",
                          "theta = (0.3, 0.4) rad", float((sv_S > 1e-9).sum()
                                                          - (2 - np.linalg.matrix_rank(jv)))))
    out.append(Comparison("(5.6) text, null(J_v^T)", True, "S projects on null(J_v^T): "
                          "max|J_v^T S|", "theta = (0.3, 0.4) rad", np.abs(jv.T @ S).max(),
                          bound="<= 1e-15"))
    # (5.33): rank(S) + m = 6 (agrees), and "rank(S_x) = 3 when m <= 3" (not in general)
    out.append(Comparison("(5.33) text, rank(S) + m = 6", True, "|rank(S) + m - 6|, m = 2",
                          "theta = (0.3, 0.4) rad", float(abs((sv_S > 1e-9).sum() + 2 - 6))))
    slider = np.eye(6)[:, :1]                        # a 1-DOF slider along x_D: m = 1
    s_slider = np.eye(6) - slider @ slider.T
    out.append(Comparison("(5.33) text, rank(S_x) = 3 when m <= 3", False, "smallest "
                          "singular value of S_x for a 1-DOF slider along x_D (m = 1)",
                          "J_v = (1, 0, 0, 0, 0, 0)^T",
                          np.linalg.svd(s_slider[:3, :3], compute_uv=False).min(),
                          inverted=True, bound="<= 1e-15"))
    out.append(Comparison("(5.34) text, S_x positive definite", True, "S_x of the torus is "
                          "positive definite: its smallest eigenvalue (must be > 0); residual "
                          "|min eig - 1/(1 + (L1 + L2 c2)^2)|", "theta = (0.3, 0.4) rad",
                          abs(np.linalg.eigvalsh(S[:3, :3]).min()
                              - 1 / (1 + (PARAMS["L1"] + PARAMS["L2"] * c2) ** 2))))
    # (5.38)-(5.40): G = S_x > 0.  As a function of De, F = 1/2 k_p |De|^2 (S De = De), whose
    # Hessian is k_p I, not k_p S_x; as a function of the robot position it is singular
    out.append(Comparison("(5.40)", False, "G = k_p S_x: max|k_p I - k_p S_x| (N/m), the "
                          "Hessian of F = 1/2 k_p |De_x|^2 in De being k_p I",
                          "theta = (0.3, 0.4) rad, k_p = 5000 N/m",
                          np.abs(KP * np.eye(3) - KP * S[:3, :3]).max()))
    hess = _squared_distance_hessian(th)
    out.append(Comparison("(5.40), in the robot position", False, "F positive definite: "
                          "second-smallest |eigenvalue| of the Hessian of F(x_r) at the torus, "
                          "relative to k_p; F is 0 on the whole torus", "x_r = E(0.3, 0.4), k_p = 5000 N/m",
                          float(np.sort(np.abs(np.linalg.eigvalsh(hess)))[1]) / KP, inverted=True,
                          bound="<= 1e-13"))
    # (5.61)-(5.62): the lower blocks vanish because S_wx De_x = 0 at the nearest point
    de = np.array([0.0, 0.0, -0.005])
    out.append(Comparison("(5.61)–(5.62)", True, "S_wx De_x = 0 for De_x along the normal "
                          "(what drops the lower blocks): max|S_wx De_x|",
                          "theta = (0.3, 0.4) rad, De_x = (0, 0, -0.005) m",
                          np.abs(S[3:, :3] @ de).max(), bound="<= 1e-15"))
    # (4.26): the slope of the Lame curve |x/a|^n + |y/b|^n = 1 (first quadrant), implicitly
    x_, y_, a_, b_, n_ = sp.symbols("x y a b n", positive=True)
    g = (x_ / a_) ** n_ + (y_ / b_) ** n_ - 1
    slope = -g.diff(x_) / g.diff(y_)
    printed_426 = -(b_ / a_) ** n_ * (x_ / y_) ** (n_ - 1)
    out.append(Comparison("(4.26)", True, "slope dy/dx of the Lame curve, symbolic: 0 if "
                          "sympy proves printed = -g_x/g_y", "x, y > 0 (first quadrant), any n",
                          0.0 if sp.simplify(sp.powsimp(slope - printed_426, force=True)) == 0
                          else 1.0))
    out.append(_coriolis_norm())
    return out


def _coriolis_norm(n: int = 200, seed: int = 15) -> Comparison:
    """5.2: '||C(q, qd)|| = alpha_1 ||qd||' for the derived PUMA (spectral norm): the spread
    of the ratio over random states; an equality would make it 0."""
    from hapgen.derivations import committed
    from hapgen.derivations.spec_evaluator import SympyEvaluator

    ev = SympyEvaluator(committed.spec("puma560"))
    rng = np.random.default_rng(seed)
    ratios = []
    for _ in range(n):
        q, qd = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2, 2, 6)
        C = np.asarray(ev.call("coriolis", q, qd)[0], float).reshape(6, 6)
        ratios.append(np.linalg.norm(C, 2) / np.linalg.norm(qd))
    ratios = np.array(ratios)
    return Comparison("5.2 text, ||C|| = alpha_1 ||qd||", False, "(max - min)/max of "
                      "||C(q, qd)||_2 / ||qd|| (it is a bound, <=, not an equality)",
                      f"{n} random states of the derived PUMA, seed {seed}",
                      float((ratios.max() - ratios.min()) / ratios.max()))
