"""The thesis APPENDIX (PUMA 560) against derivations, for derivations/ERRATA.md.

* 0_6T and J_r as printed against the generic DH derivation of the chain they describe:
  modified DH with alpha = (0, -pi/2, 0, pi/2, -pi/2, pi/2), a = (0, 0, l1, l3, 0, 0),
  d = (0, 0, l2, l4, 0, 0) - the frames of Armstrong, Khatib & Burdick (1986).
* V as printed against C(q, qd) qd from the Christoffel symbols of the printed H (internal
  consistency of the explicit model), g as printed against being a gradient, and the
  friction law's printed q1-dot.
"""
from __future__ import annotations

import numpy as np
import sympy as sp

from . import dh_robot, puma560_printed as P
from .torus_printed import Comparison

Q = np.array([0.3, -0.7, 0.5, 1.1, -0.4, 0.9])        # rad, the stated point
QD = np.array([0.8, -0.5, 0.6, 1.0, -0.7, 0.4])       # rad/s
L = P.L_PRINTED
POINT = "q = (0.3, -0.7, 0.5, 1.1, -0.4, 0.9) rad"


def thesis_chain() -> dh_robot.DHRobot:
    z = (0.0,) * 6
    return dh_robot.DHRobot(
        name="puma560_thesis_frames", convention="modified",
        alpha=(0.0, -np.pi / 2, 0.0, np.pi / 2, -np.pi / 2, np.pi / 2),
        a=(0.0, 0.0, L["l1"], L["l3"], 0.0, 0.0), d=(0.0, 0.0, L["l2"], L["l4"], 0.0, 0.0),
        offset=z, mass=z, com=((0.0, 0.0, 0.0),) * 6, inertia=((0.0,) * 6,) * 6, armature=z,
        viscous_pos=z, viscous_neg=z, coulomb_pos=z, coulomb_neg=z)


def _derived_kinematics():
    robot = thesis_chain()
    q = [sp.Symbol(f"q_{i}", real=True) for i in range(6)]
    kin = dh_robot.kinematics(robot, q)
    lengths = {p.symbol: p.default for p in dh_robot.params(robot)}
    t = kin.R.row_join(kin.p).col_join(sp.Matrix([[0, 0, 0, 1]])).xreplace(lengths)
    return sp.lambdify([q], t, "numpy"), sp.lambdify([q], kin.Jr.xreplace(lengths), "numpy")


def _christoffel_v(q, qd, h=1e-6):
    """C(q, qd) qd of the printed H by central differences: Hdot qd - 1/2 d(qd^T H qd)/dq."""
    n = len(q)
    dH = [(P.inertia(q + h * e) - P.inertia(q - h * e)) / (2 * h) for e in np.eye(n)]
    hdot = sum(dH[i] * qd[i] for i in range(n))
    grad = np.array([qd @ dH[k] @ qd for k in range(n)])
    return hdot @ qd - 0.5 * grad


def compare() -> list[Comparison]:
    fk, jac = _derived_kinematics()
    out = [
        Comparison("APPENDIX 0_6T", True, "0_6T against the derived chain (AKB frames)",
                   f"{POINT}, l1..l4 = (0.4318, 0.15005, 0.0203, 0.4318) m",
                   float(np.abs(P.forward_kinematics(Q) - np.asarray(fk(Q), float)).max())),
        Comparison("APPENDIX J_r", True, "J_r against the derived flange-frame Jacobian",
                   f"{POINT}", float(np.abs(P.jacobian(Q) - np.asarray(jac(Q), float)).max())),
    ]
    v_exp = _christoffel_v(Q, QD)
    out.append(Comparison("APPENDIX V", False, "V = C(q, qd) qd of the printed H (max over "
                          "the 6 entries)", f"{POINT}, qd = (0.8, -0.5, 0.6, 1, -0.7, 0.4) rad/s",
                          float(np.abs(P.coriolis_vector(Q, QD) - v_exp).max())))
    h = 1e-6
    dg = np.stack([(P.gravity(Q + h * e) - P.gravity(Q - h * e)) / (2 * h) for e in np.eye(6)], 1)
    out.append(Comparison("APPENDIX g", False, "g is the gradient of a potential (its "
                          "Jacobian is symmetric); max|dg_i/dq_j - dg_j/dq_i|", POINT,
                          float(np.abs(dg - dg.T).max())))
    qd = np.array([1.0, 0.0, 0.0, 0.5, 0.5, 0.5])
    out.append(Comparison("APPENDIX f_r4-f_r6", False, "friction of joints 4-6 uses qd_4..qd_6; "
                          "max|printed (qd_1) - qd_4..6 form|", "qd = (1, 0, 0, 0.5, 0.5, 0.5) rad/s",
                          float(np.abs(P.friction(qd, as_printed=True)
                                       - P.friction(qd, as_printed=False)).max())))
    return out


def explicit_model_checks(n_points: int = 500, seed: int = 560) -> list[tuple[str, float, float]]:
    """The identity checks of the full model, run on the printed explicit model:
    (identity, worst residual, typical (median) residual) over random states."""
    rng = np.random.default_rng(seed)
    worst = {k: [] for k in ("H symmetric", "H positive definite (min eigenvalue, kg m^2)",
                             "(1/2) qd^T (Hdot - 2C) qd = 0 (W, power it injects)",
                             "V = C(q, qd) qd of H (N m)", "g = dP/dq: dg/dq symmetric (N m/rad)")}
    h = 1e-6
    for _ in range(n_points):
        q, qd = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2, 2, 6)
        H = P.inertia(q)
        worst["H symmetric"].append(np.abs(H - H.T).max())
        worst["H positive definite (min eigenvalue, kg m^2)"].append(np.linalg.eigvalsh(H).min())
        hdot = (P.inertia(q + h * qd) - P.inertia(q - h * qd)) / (2 * h)
        v = P.coriolis_vector(q, qd)
        a = qd @ hdot @ qd
        worst["(1/2) qd^T (Hdot - 2C) qd = 0 (W, power it injects)"].append(abs(0.5 * a - qd @ v))
        worst["V = C(q, qd) qd of H (N m)"].append(np.abs(v - _christoffel_v(q, qd)).max())
        dg = np.stack([(P.gravity(q + h * e) - P.gravity(q - h * e)) / (2 * h)
                       for e in np.eye(6)], 1)
        worst["g = dP/dq: dg/dq symmetric (N m/rad)"].append(np.abs(dg - dg.T).max())
    out = []
    for k, vals in worst.items():
        vals = np.array(vals)
        w = vals.min() if k.startswith("H positive") else vals.max()
        out.append((k, float(w), float(np.median(vals))))
    return out


def akb_robot() -> dh_robot.DHRobot:
    """The PUMA in the frames of the APPENDIX, with the parameters of Armstrong, Khatib &
    Burdick (1986) as in Corke's mdl_puma560akb (puma560_akb.toml); motor inertia G^2 Jm."""
    import tomllib
    from pathlib import Path

    d = tomllib.loads((Path(__file__).parent / "puma560_akb.toml").read_text())
    dh, links = d["dh_modified"], d["links"]
    zero = (0.0,) * 6
    return dh_robot.DHRobot(
        name="puma560_akb", convention="modified", alpha=tuple(dh["alpha"]), a=tuple(dh["a"]),
        d=tuple(dh["d"]), offset=tuple(dh["offset"]), mass=tuple(links["mass"]),
        com=tuple(tuple(r) for r in links["r"]), inertia=tuple(tuple(i) for i in links["inertia"]),
        armature=tuple(j * g * g for j, g in zip(links["Jm"], links["G"])),
        viscous_pos=zero, viscous_neg=zero, coulomb_pos=zero, coulomb_neg=zero)


def explicit_vs_full(n_points: int = 300, seed: int = 0) -> list[tuple[str, float, float, float, float]]:
    """The printed explicit model against the full Lagrange model of akb_robot():
    (quantity, worst and median absolute error, worst and median error relative to the
    largest entry of the full model's value) over random q in [-pi, pi], qd in [-2, 2]."""
    from codegen.evaluate import SympyEvaluator

    spec = dh_robot.robot_spec(akb_robot(), "puma560_akb", "", "", folded=True)
    ev = SympyEvaluator(spec)
    rng = np.random.default_rng(seed)
    errs = {"H (kg m^2)": [], "C qd (N m)": [], "g (N m)": []}
    for _ in range(n_points):
        q, qd = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2, 2, 6)
        for key, printed, full in (
                ("H (kg m^2)", P.inertia(q), ev.call("inertia", q)[0]),
                ("C qd (N m)", P.coriolis_vector(q, qd), ev.call("coriolis_vector", q, qd)[0]),
                ("g (N m)", P.gravity(q), ev.call("gravity", q)[0])):
            e = np.abs(printed - full).max()
            errs[key].append((e, e / np.abs(full).max()))
    out = []
    for key, vals in errs.items():
        a = np.array(vals)
        out.append((key, float(a[:, 0].max()), float(np.median(a[:, 0])), float(a[:, 1].max()),
                    float(np.median(a[:, 1]))))
    return out
