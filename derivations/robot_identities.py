"""Numeric identity checks of a DH robot model (any backend), at seeded random states.

Exact identities (tolerance 1e-12, relative to the size of the quantities) and
finite-difference ones (1e-6), each against the meaning of a function rather than
another output of the same code path.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .identities import NumericIdentity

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
