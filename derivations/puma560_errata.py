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

from hapgen.derivations import dh_robot, puma560_printed as P
from hapgen.derivations.torus_printed import Comparison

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
    out += kinematics_against_the_real_robot()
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


# l1..l4 as AKB's published modified-DH chain has them (puma560_akb.toml): l1 = a2,
# l2 = d2 + d3 (the shoulder offset, split over two links there), l3 = a3 (NEGATIVE in those
# frames), l4 = d4; and the consensus lengths with the same signs.
L_AKB = {"l1": 0.4318, "l2": 0.2435 - 0.0934, "l3": -0.0203, "l4": 0.4331}
L_CONSENSUS_SIGNED = {"l1": 0.4318, "l2": 0.15005, "l3": -0.0203, "l4": 0.4318}


def _rigid_fit(a: np.ndarray, b: np.ndarray) -> float:
    """Worst point error after the best PROPER rigid motion taking a onto b (Kabsch, det +1):
    a reflection is not allowed, so a mirror-image robot does not fit."""
    ca, cb = a - a.mean(0), b - b.mean(0)
    u, _, vt = np.linalg.svd(ca.T @ cb)
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    r = u @ d @ vt
    return float(np.linalg.norm(ca @ r - cb, axis=1).max())


def real_robot_fit(l: dict, n: int = 30, seed: int = 86) -> float:
    """Does the printed wrist-centre map x(q) of 0_6T, with lengths l, describe the real PUMA?
    The real robot is the consensus standard-DH model (puma560_params.toml, Corke &
    Armstrong-Helouvry 1994), an independent frame assignment. The two may number the joint
    angles differently, so every relabelling q_i -> s_i q_i + o_i of joints 1-3 (s = +-1, o a
    multiple of pi/2) is tried; returned: the smallest worst wrist-centre error (m) over the
    relabellings after the best proper rigid motion. 0 means the same arm."""
    import itertools
    import tomllib
    from pathlib import Path

    std = tomllib.loads((Path(__file__).parent / "puma560_params.toml").read_text())["dh_standard"]

    def fk_std(q):
        t = np.eye(4)
        for i in range(6):
            c, s = np.cos(q[i]), np.sin(q[i])
            ca, sa = np.cos(std["alpha"][i]), np.sin(std["alpha"][i])
            t = t @ np.array([[c, -s * ca, s * sa, std["a"][i] * c],
                              [s, c * ca, -c * sa, std["a"][i] * s],
                              [0, sa, ca, std["d"][i]], [0, 0, 0, 1]])
        return t[:3, 3]

    qs = np.random.default_rng(seed).uniform(-np.pi, np.pi, (n, 6))
    real = np.array([fk_std(q) for q in qs])
    best = np.inf
    for sign in itertools.product((1, -1), repeat=3):
        for off in itertools.product((0.0, np.pi / 2, np.pi, -np.pi / 2), repeat=3):
            pr = np.array([P.forward_kinematics(np.r_[np.array(sign) * q[:3] + off, q[3:]], l)[:3, 3]
                           for q in qs])
            best = min(best, _rigid_fit(pr, real))
    return best


def kinematics_against_the_real_robot() -> list[Comparison]:
    """The APPENDIX kinematics read with signed lengths, against published frames and the
    real arm (ERRATA.md, APPENDIX rows 'l1..l4 signs')."""
    fk_akb = _akb_fkine()
    akb = float(max(np.abs(P.forward_kinematics(q, L_AKB) - fk_akb(q)).max()
                    for q in (Q, -Q, Q[::-1])))
    proj = float(np.abs(P.forward_kinematics(Q, L) - fk_akb(Q)).max())
    jac_akb = _akb_jacobian()
    jr = float(max(np.abs(P.jacobian(q, L_AKB) - jac_akb(q)).max() for q in (Q, -Q, Q[::-1])))
    return [
        Comparison("APPENDIX 0_6T, l1..l4 = AKB", True, "0_6T with AKB's signed lengths "
                   "(l3 = a3 = -0.0203 m) against AKB's published chain", f"{POINT}, -q, reversed q",
                   akb, bound="<= 1e-15"),
        Comparison("APPENDIX J_r, l1..l4 = AKB", True, "J_r with AKB's signed lengths against "
                   "the flange-frame Jacobian of AKB's published chain", f"{POINT}, -q, reversed q",
                   jr, bound="<= 1e-15"),
        Comparison("APPENDIX 0_6T, l3 > 0", False, "0_6T with l3 = +0.0203 m (L_PRINTED) against "
                   "AKB's published chain", POINT, proj),
        Comparison("APPENDIX 0_6T, l3 > 0, real arm", False, "wrist centre of 0_6T with l3 = "
                   "+0.0203 m against the consensus standard-DH PUMA, best joint relabelling and "
                   "proper rigid motion", "30 seeded random q", real_robot_fit(L)),
        Comparison("APPENDIX 0_6T, l3 < 0, real arm", True, "the same with l3 = -0.0203 m "
                   "(consensus lengths)", "30 seeded random q", real_robot_fit(L_CONSENSUS_SIGNED),
                   bound="<= 1e-12"),
    ]


def _akb_jacobian():
    r = akb_robot()
    q = [sp.Symbol(f"q_{i}", real=True) for i in range(6)]
    kin = dh_robot.kinematics(r, q)
    lengths = {p.symbol: p.default for p in dh_robot.params(r)}
    f = sp.lambdify([q], kin.Jr.xreplace(lengths), "numpy")
    return lambda qq: np.asarray(f(qq), float)


def _akb_fkine():
    r = akb_robot()
    q = [sp.Symbol(f"q_{i}", real=True) for i in range(6)]
    kin = dh_robot.kinematics(r, q)
    lengths = {p.symbol: p.default for p in dh_robot.params(r)}
    t = kin.R.row_join(kin.p).col_join(sp.Matrix([[0, 0, 0, 1]])).xreplace(lengths)
    f = sp.lambdify([q], t, "numpy")
    return lambda qq: np.asarray(f(qq), float)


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
    from hapgen.derivations.spec_evaluator import SympyEvaluator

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
