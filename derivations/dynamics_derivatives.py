"""Partial derivatives of the inverse and forward dynamics on the recursion graph.

* d tau / d q and d tau / d qd of tau = RNEA(q, qd, qdd, F_r) + f(qd): the analytical
  derivatives of recursive Newton-Euler (Carpentier & Mansard 2018) in joint-local frames,
  ``rnea_derivatives.partials``, qdd and F_r held; the friction's derivative is written
  out (its Max/Min steps as sign(): the value at qd = 0 is the mean of the sides).
  ``forward_mode_partials`` (forward-mode differentiation of the Newton-Euler graph, one
  sweep per q_k and qd_k) is the reference they are tested equal to; it is not emitted.
* d qdd / d q = -H^-1 dtau/dq, d qdd / d qd = -H^-1 dtau/dqd, both at qdd = FD(q, qd, tau,
  F_r), and d qdd / d tau = H^-1 (Carpentier & Mansard 2018, eq. 9): qdd by one LDL^T of
  the composite-rigid-body H with the spatial recursion's bias, the same analytical
  partials at that qdd (with the joint components of the wrenches known there: tau - f -
  J_a qdd), 2n solves with the factors, and H^-1 from them (its lower triangle, by
  symmetry).  Products with the H^-1 output instead of the solves take ~100 operations
  fewer and measured slower (interleaved A/B on the Panda and the UR5).
"""
from __future__ import annotations

import sympy as sp

from hapgen.derivations import dh_recursive as rec
from hapgen.derivations import rnea_derivatives
from hapgen.derivations.graph import Graph


def _sym(name):
    return sp.Symbol(name, real=True)


def _seed_trig(b: rec.Builder, q) -> None:
    """d cos(q)/dq = -sin(q) and d sin(q)/dq = cos(q) as the existing locals, so the
    derivatives compute no sine or cosine again."""
    for qi in q:
        if qi in b._trig:
            c, s = b._trig[qi]
            if c.is_Symbol and s.is_Symbol:
                b.gr._d[(c, qi)] = -s
                b.gr._d[(s, qi)] = c


def friction_derivative(n: int, qd, numbers: dict) -> list:
    """d f_i / d qd_i of ``dh_robot.friction``."""
    v_s = _sym("v_s")
    out = []
    for i in range(n):
        j = i + 1
        bp, bn = _sym(f"B_pos_{j}").xreplace(numbers), _sym(f"B_neg_{j}").xreplace(numbers)
        tp, tn = _sym(f"Tc_pos_{j}").xreplace(numbers), _sym(f"Tc_neg_{j}").xreplace(numbers)
        sgn = sp.sign(qd[i])
        viscous = (bp + bn) / 2 + (bp - bn) / 2 * sgn
        coulomb = 0
        if tp != 0 or tn != 0:
            t = sp.tanh(qd[i] / v_s)
            coulomb = (1 - t**2) / v_s * ((tp - tn) / 2 + (tp + tn) / 2 * sgn)
        out.append(viscous + coulomb)
    return out


def ldl(gr: Graph, a: sp.Matrix, tag: str = ""):
    """L (unit lower, as a matrix of locals), the pivots D of a = L D L^T and their
    reciprocals (one division per pivot: the solves then only multiply).  The products
    L_ij D_j are locals of their own, so that each term of the later sums is one product."""
    n = a.rows
    low, ld = sp.zeros(n, n), sp.zeros(n, n)
    d, inv = [None] * n, [None] * n
    for j in range(n):
        d[j] = gr.new(a[j, j] - sum(low[j, k] * ld[j, k] for k in range(j)), f"_D{tag}")
        inv[j] = gr.new(1 / d[j], f"_iD{tag}")
        for i in range(j + 1, n):
            s = a[i, j] - sum(low[i, k] * ld[j, k] for k in range(j))
            if s != 0:
                ld[i, j] = gr.new(s, f"_LD{tag}")
                low[i, j] = gr.new(ld[i, j] * inv[j], f"_L{tag}")
    return low, d, inv


def solve(gr: Graph, low, inv, rhs, tag: str = "") -> list:
    """x with L D L^T x = rhs, ``inv`` = 1/D (zeros in rhs are skipped)."""
    n = len(inv)
    y = [None] * n
    for i in range(n):
        y[i] = gr.new(rhs[i] - sum(low[i, k] * y[k] for k in range(i)), f"_y{tag}")
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = gr.new(y[i] * inv[i] - sum(low[k, i] * x[k] for k in range(i + 1, n)),
                      f"_x{tag}")
    return x


def inverse(gr: Graph, low, inv, tag: str = "_inv") -> sp.Matrix:
    """H^-1 from L D L^T (``inv`` = 1/D): column k on and below the diagonal by forward
    and back substitution of e_k down to row k only; the rest by symmetry."""
    n = len(inv)
    out = sp.zeros(n, n)
    for k in range(n):
        y = [0] * n
        y[k] = 1
        for i in range(k + 1, n):
            y[i] = gr.new(-sum(low[i, m] * y[m] for m in range(k, i)), f"_y{tag}")
        x = [0] * n
        for i in reversed(range(k, n)):
            x[i] = gr.new(y[i] * inv[i] - sum(low[m, i] * x[m] for m in range(i + 1, n)),
                          f"_x{tag}")
            out[i, k] = out[k, i] = x[i]
    return out


def forward_mode_partials(b: rec.Builder, ch: rec.Chain, q, qd, qdd, g0, f_r):
    """The reference for ``rnea_derivatives.partials`` (not emitted): d tau/d q and
    d tau/d qd of the Newton-Euler torques by forward-mode differentiation of their graph,
    one sweep per q_k and per qd_k."""
    n, gr = len(ch.joints), b.gr
    tau_ne = rec.rnea(b, ch, q, qd, qdd, g0, f_r)
    _seed_trig(b, q)
    dq = sp.Matrix(n, n, lambda i, k: gr.diff(sp.sympify(tau_ne[i]), q[k]))
    dqd = sp.Matrix(n, n, lambda i, k: gr.diff(sp.sympify(tau_ne[i]), qd[k]))
    return dq, dqd


def derivatives(gr: Graph, ch: rec.Chain, q, qd, qdd, tau, f_r, fr, dfr, g0):
    """(dtau_dq, dtau_dqd, dqdd_dq, dqdd_dqd, dqdd_dtau, pivots) as n x n matrices over
    ``gr``; ``fr`` the friction f(qd), ``dfr`` its diagonal derivative."""
    n = len(ch.joints)
    b = rec.Builder(gr)
    friction = sp.diag(*dfr)
    # inverse dynamics: the analytical partials of Newton-Euler, friction added after
    dtau_dq, dtau_dqd = rnea_derivatives.partials(b, ch, q, qd, qdd, g0, f_r)
    dtau_dqd = dtau_dqd + friction
    # forward dynamics: qdd by LDL^T of H, the same partials at that qdd
    h = rec.crba(b, ch, q)
    low, piv, inv = ldl(gr, h, "_fd")
    bias = sp.Matrix(rnea_derivatives.torques(b, ch, q, qd, [0] * n, g0, f_r)) + fr
    acc = solve(gr, low, inv, list(b.vec(sp.Matrix(tau) - bias)), "_fd")
    # at qdd = FD the joint components S_k . F_k of the wrenches are known: tau - f - J_a qdd
    along = [b.scalar(t - f - jt.armature * a) for t, f, jt, a in zip(tau, fr, ch.joints, acc)]
    d_q, d_qd = rnea_derivatives.partials(b, ch, q, qd, acc, g0, f_r, along=along)
    d_qd = d_qd + friction
    # -H^-1 M by solves whose back substitution multiplies by -1/D: L D L^T x = -m gives
    # x_i = y_i (-1/D_i) - sum_k L_ki x_k, bit for bit the negation of the solve for m
    # (negation is exact), with 7 negations in all instead of one per output
    ninv = [gr.new(-i, "_niD_fd") for i in inv]
    cols_q = [solve(gr, low, ninv, list(d_q[:, k]), "_dq") for k in range(n)]
    cols_qd = [solve(gr, low, ninv, list(d_qd[:, k]), "_dqd") for k in range(n)]

    def mat(cols):
        return sp.Matrix(n, n, lambda i, k: cols[k][i])

    return dtau_dq, dtau_dqd, mat(cols_q), mat(cols_qd), inverse(gr, low, inv), piv


def function_specs(gr: Graph, ch: rec.Chain, args, fr, values: dict):
    """The FunctionSpecs ``inverse_dynamics_derivatives`` and ``forward_dynamics_derivatives``
    of the chain ``ch`` on ``gr`` (``args``: the q, qd, qdd, tau, F_r Arguments; ``fr`` the
    friction; ``values`` the numbers substituted for parameters), and the pivots of the
    factorisation for the H guard."""
    from hapgen.derivations.spec import FunctionSpec, Output
    q_arg, qd_arg, qdd_arg, tau_arg, f_arg = args
    q, qd, qdd, tau, f_r = (a.symbols for a in args)
    n, g0 = len(q), _sym("g0")
    dfr = friction_derivative(n, qd, values)
    (dq, dqd, fq, fqd, finv,
     piv) = derivatives(gr, ch, q, qd, qdd, tau, f_r, fr, dfr, g0)

    def uses(*mats):
        return gr.needed([e for m in mats for e in m])

    functions = [
        FunctionSpec("inverse_dynamics_derivatives", "Partial derivatives of the inverse "
                     "dynamics tau(q, qd, qdd, F_r) by the analytical derivatives of "
                     "recursive Newton-Euler (Carpentier & Mansard 2018) in joint-local "
                     "frames (dtau/dqdd = H).", "(3.5)",
                     [q_arg, qd_arg, qdd_arg, f_arg],
                     [Output.from_matrix("dtau_dq", dq, "N m/rad", "nxn, [i, k] = dtau_i/dq_k"),
                      Output.from_matrix("dtau_dqd", dqd, "N m s/rad", "nxn")],
                     locals=uses(dq, dqd)),
        FunctionSpec("forward_dynamics_derivatives", "Partial derivatives of the forward "
                     "dynamics qdd(q, qd, tau, F_r): -H^-1 dtau/dq and -H^-1 dtau/dqd at "
                     "qdd = FD (analytical RNEA derivatives), and H^-1 (one LDL^T of the "
                     "composite-rigid-body H).", "(3.5)",
                     [q_arg, qd_arg, tau_arg, f_arg],
                     [Output.from_matrix("dqdd_dq", fq, "1/s^2", "nxn, [i, k] = dqdd_i/dq_k"),
                      Output.from_matrix("dqdd_dqd", fqd, "1/s", "nxn"),
                      Output.from_matrix("dqdd_dtau", finv, "1/(kg m^2)", "nxn, H^-1")],
                     locals=uses(fq, fqd, finv, piv)),
    ]
    return functions, piv
