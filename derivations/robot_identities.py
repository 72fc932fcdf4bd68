"""Numeric identity checks of a DH robot model (any backend), at seeded random states.

Exact identities (tolerance 1e-12, relative to the size of the quantities) and
finite-difference ones (1e-6), each against the meaning of a function rather than
another output of the same code path.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hapgen.derivations.identity_core import NumericIdentity

FD = 1e-6     # tolerance of the checks against central differences


@dataclass
class RobotSample:
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    F: np.ndarray
    params: dict


def samples(n_points: int, seed: int = 560, n: int = 6) -> list[RobotSample]:
    rng = np.random.default_rng(seed)
    return [RobotSample(rng.uniform(-np.pi, np.pi, n), rng.uniform(-2, 2, n),
                        rng.uniform(-5, 5, n), rng.uniform(-20, 20, 6), {})
            for _ in range(n_points)]


def _call(ev, fn, *args, s):
    return ev.call(fn, *args, params=s.params)[0]


def _rel(a, scale):
    return float(np.abs(a).max() / max(float(np.abs(scale).max()), 1e-300))


def _central(f, x, direction, h=1e-6):
    return (f(x + h * direction) - f(x - h * direction)) / (2 * h)


def r_h_symmetric(ev, s):
    h = _call(ev, "inertia", s.q, s=s)
    return _rel(h - h.T, h)


def r_h_positive_definite(ev, s):
    h = _call(ev, "inertia", s.q, s=s)
    return max(0.0, -np.linalg.eigvalsh(h).min()) / np.abs(h).max()


def r_skew(ev, s):
    hd = _call(ev, "inertia_dot", s.q, s.qd, s=s)
    c = _call(ev, "coriolis", s.q, s.qd, s=s)
    n_mat = hd - 2 * c
    return _rel(n_mat + n_mat.T, np.abs(hd).max() + np.abs(c).max())


def r_hdot_is_dh_dt(ev, s):
    hd = _call(ev, "inertia_dot", s.q, s.qd, s=s)
    fd = _central(lambda q: _call(ev, "inertia", q, s=s), s.q, s.qd)
    return _rel(hd - fd, np.abs(fd).max() + 1.0)


def r_cqd(ev, s):
    c = _call(ev, "coriolis", s.q, s.qd, s=s)
    cq = _call(ev, "coriolis_vector", s.q, s.qd, s=s)
    return _rel(cq - c @ s.qd, np.abs(c @ s.qd).max() + 1.0)


def r_gravity_is_gradient(ev, s):
    g = _call(ev, "gravity", s.q, s=s)
    n = len(s.q)
    fd = np.array([_central(lambda q: _call(ev, "potential_energy", q, s=s), s.q, e)[0]
                   for e in np.eye(n)])
    return _rel(g - fd, np.abs(g).max() + 1.0)


def r_h_column_is_inverse_dynamics(ev, s):
    """Column i of H = ID(q, 0, e_i, 0) - ID(q, 0, 0, 0) (friction is 0 at rest)."""
    n = len(s.q)
    z, f0 = np.zeros(n), np.zeros(6)
    h = _call(ev, "inertia", s.q, s=s)
    bias = _call(ev, "inverse_dynamics", s.q, z, z, f0, s=s)
    cols = np.stack([_call(ev, "inverse_dynamics", s.q, z, e, f0, s=s) - bias
                     for e in np.eye(n)], axis=1)
    return _rel(cols - h, h)


def r_forward_inverts_inverse(ev, s):
    tau = _call(ev, "inverse_dynamics", s.q, s.qd, s.qdd, s.F, s=s)
    qdd = _call(ev, "forward_dynamics", s.q, s.qd, tau, s.F, s=s)
    h = _call(ev, "inertia", s.q, s=s)
    # error in torque units, so that an ill-conditioned H does not excuse a wrong solve
    return _rel(h @ (qdd - s.qdd), np.abs(tau).max() + 1.0)


def r_jacobian_frames(ev, s):
    t = _call(ev, "fkine", s.q, s=s)
    j0 = _call(ev, "jacobian_base", s.q, s=s)
    jr = _call(ev, "jacobian", s.q, s=s)
    r = t[:3, :3]
    return _rel(np.vstack([r.T @ j0[:3], r.T @ j0[3:]]) - jr, j0)


def r_jacobian_is_fk_derivative(ev, s):
    t = _call(ev, "fkine", s.q, s=s)
    j0 = _call(ev, "jacobian_base", s.q, s=s)
    v = j0 @ s.qd
    dt = _central(lambda q: _call(ev, "fkine", q, s=s), s.q, s.qd)
    w_skew = dt[:3, :3] @ t[:3, :3].T
    w = np.array([w_skew[2, 1], w_skew[0, 2], w_skew[1, 0]])
    return _rel(np.concatenate([dt[:3, 3], w]) - v, np.abs(v).max() + 1.0)


def r_jdot_qd(ev, s):
    jd = _call(ev, "jacobian_dot_qd", s.q, s.qd, s=s)
    fd = _central(lambda q: _call(ev, "jacobian", q, s=s), s.q, s.qd) @ s.qd
    return _rel(jd - fd, np.abs(fd).max() + 1.0)


def r_rotation(ev, s):
    r = _call(ev, "fkine", s.q, s=s)[:3, :3]
    return max(np.abs(r.T @ r - np.eye(3)).max(), abs(np.linalg.det(r) - 1))


IDENTITIES = [
    NumericIdentity("0_6R orthonormal, det 1", "(3.1)", r_rotation),
    NumericIdentity("H symmetric", "(3.5)", r_h_symmetric),
    NumericIdentity("H positive definite", "(3.5)", r_h_positive_definite),
    NumericIdentity("Hdot - 2C skew-symmetric", "(5.41)", r_skew),
    NumericIdentity("C qd = coriolis_vector", "(3.5)", r_cqd),
    NumericIdentity("column i of H = ID(e_i) - ID(0)", "(3.5)", r_h_column_is_inverse_dynamics),
    NumericIdentity("FD(q, qd, ID(q, qd, qdd, F), F) = qdd", "(3.5)", r_forward_inverts_inverse,
                    1e-10),
    NumericIdentity("J_r = blkdiag(R^T, R^T) J_0", "(3.4)", r_jacobian_frames),
    NumericIdentity("Hdot = dH/dt (central differences)", "(5.41)", r_hdot_is_dh_dt, FD),
    NumericIdentity("g = dP/dq (central differences)", "(3.5)", r_gravity_is_gradient, FD),
    NumericIdentity("J_0 qd = d(0_6T)/dt (central differences)", "(3.4)",
                    r_jacobian_is_fk_derivative, FD),
    NumericIdentity("Jdot_r qd = (dJ_r/dt) qd (central differences)", "(4.4)", r_jdot_qd, FD),
]


def symbolic(christoffel=None) -> list:
    """Proofs by sympy where it can: for the construction itself, with a generic symmetric
    H(q) of 3 joints (entries arbitrary functions of q), and on a 2-joint arm derived in
    full.  (On the 6-joint PUMA the expanded expressions are out of sympy's reach; its
    identities are checked numerically on the generated code.)  ``christoffel`` replaces
    the derivation's, so a test can show that a wrong one fails."""
    import sympy as sp

    from hapgen.derivations import dh_robot
    from hapgen.derivations.identity_core import Result, symbolic_zero

    christoffel = christoffel or dh_robot.christoffel

    n = 3
    q = sp.symbols("q0:3", real=True)
    qd = sp.symbols("qd0:3", real=True)
    h = sp.Matrix(n, n, lambda i, j: sp.Function(f"h{min(i, j)}{max(i, j)}")(*q))
    c = christoffel([h.diff(v) for v in q], qd)
    hdot = sum((h.diff(v) * w for v, w in zip(q, qd)), sp.zeros(n, n))
    skew = hdot - 2 * c

    arm = dh_robot.DHRobot(
        name="planar2", convention="standard", alpha=(0.0, 0.0), a=(0.4, 0.3), d=(0.0, 0.0),
        offset=(0.0, 0.0), mass=(2.0, 1.0), com=((-0.2, 0.0, 0.0), (-0.15, 0.0, 0.0)),
        inertia=((0.01, 0.02, 0.03, 0.0, 0.0, 0.0), (0.005, 0.01, 0.015, 0.0, 0.0, 0.0)),
        armature=(0.0, 0.0), viscous_pos=(0.0, 0.0), viscous_neg=(0.0, 0.0),
        coulomb_pos=(0.0, 0.0), coulomb_neg=(0.0, 0.0))
    q2 = sp.symbols("q_0:2", real=True)
    qd2 = sp.symbols("qd_0:2", real=True)
    h2 = dh_robot.mass_matrix(arm, q2)
    c2 = christoffel([h2.diff(v) for v in q2], qd2)
    hdot2 = sum((h2.diff(v) * w for v, w in zip(q2, qd2)), sp.zeros(2, 2))
    # textbook H of a planar 2R arm, mass centres on the link lines: lc_i = a_i + r_i_x
    sym = sp.Symbol
    a1, a2, m1, m2 = (sym(n, real=True) for n in ("a_1", "a_2", "m_1", "m_2"))
    lc1, lc2 = a1 + sym("r_1_x", real=True), a2 + sym("r_2_x", real=True)
    i1, i2 = sym("I_1_zz", real=True), sym("I_2_zz", real=True)
    c = sp.cos(q2[1])
    textbook = sp.Matrix([[i1 + i2 + m1 * lc1**2 + m2 * (a1**2 + lc2**2 + 2 * a1 * lc2 * c),
                           i2 + m2 * (lc2**2 + a1 * lc2 * c)],
                          [i2 + m2 * (lc2**2 + a1 * lc2 * c), i2 + m2 * lc2**2]])
    on_line = {sym(f"r_{j}_{ax}", real=True): 0 for j in (1, 2) for ax in "yz"}
    on_line.update({sym(f"Ja_{j}", real=True): 0 for j in (1, 2)})
    return [
        Result("Hdot - 2C skew for any symmetric H(q) (3 joints)", "(5.41)", "sympy (symbolic)",
               0, symbolic_zero(skew + skew.T), 0.0),
        Result("planar 2R: H symmetric", "(3.5)", "sympy (symbolic)", 0,
               symbolic_zero(h2 - h2.T), 0.0),
        Result("planar 2R: Hdot - 2C skew", "(5.41)", "sympy (symbolic)", 0,
               symbolic_zero((hdot2 - 2 * c2) + (hdot2 - 2 * c2).T), 0.0),
        Result("planar 2R: H = textbook closed form", "(3.5)", "sympy (symbolic)", 0,
               symbolic_zero(h2.xreplace(on_line) - textbook), 0.0),
    ]
