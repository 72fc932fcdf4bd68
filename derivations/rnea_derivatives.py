"""Analytical partial derivatives of recursive Newton-Euler, d tau/d q and d tau/d qd at
given qdd (Carpentier & Mansard, RSS 2018, "Analytical derivatives of rigid body dynamics
algorithms"), written in joint-local frames on the expression graph.

Spatial vectors are [angular; linear], about each joint frame's origin, in that frame's
axes (``dh_recursive``'s joint frames, z along the joint axis, so S_k = [z; 0] for a
revolute joint and [0; z] for a prismatic one: cross products with S_k are signed
selections).  Per joint frame k: V_k, A_k the spatial velocity and acceleration (gravity
as an upward acceleration of the base), F_k the wrench the subtree k..n needs, Mom_k its
momentum, Y_k its composite inertia (``dh_recursive.composites``) and dY_k the time
derivative of Y_k's components in frame k.  F_k is a function of frame k's state (V_k, A_k)
and of the joints beyond k, with

    dF_k/dA_k = Y_k,   dF_k/dV_k x = V_k x* (Y_k x) + dY_k x + x x* Mom_k    (= M_k x),

and the state of frame i moves with q_i and qd_i as d(V_i, A_i)/dq_i = (V_i x S_i,
A_i x S_i), d(V_i, A_i)/dqd_i = (S_i, V_i x S_i) (frame i's own coordinates).  Hence

* upper triangle, i <= k: dtau_i/dq_k = S_i . X*_{ik} Phi_k with
  Phi_k = S_k x* F_k + Y_k (A_k x S_k) + M_k (V_k x S_k), and dtau_i/dqd_k likewise with
  Y_k (V_k x S_k) + M_k S_k: one wrench per column, carried towards the base as the
  composite-rigid-body algorithm carries H's columns;
* lower triangle, k > i: tau_k's gradient with respect to frame k's state,
  (xi, psi) = (M_k^T S_k, Y_k S_k), carried towards the base through the adjoint of the
  velocity-acceleration recursion (psi <- X* psi, xi <- X* (xi + qd S x* psi)); at frame i,
  dtau_k/dq_i = xi . (V_i x S_i) + psi . (A_i x S_i) and dtau_k/dqd_i = xi . S_i +
  psi . (V_i x S_i).  psi carried is H's column k (the same locals as the CRBA's).

O(n^2) with a small constant, where forward-mode differentiation of the recursion
(``dynamics_derivatives.forward_mode_partials``, kept as the reference) sweeps the
subtree once per q_k and per qd_k.
"""
from __future__ import annotations

from types import SimpleNamespace

import sympy as sp

from hapgen.derivations import dh_recursive as rec

Z = sp.Matrix([0, 0, 1])


def _cross(a, b):
    return rec._cross(a, b)


def _split(x):
    return x[:3, 0], x[3:, 0]


def _join(a, b):
    return sp.Matrix(a).col_join(sp.Matrix(b))


def motion_cross(x, y):
    """x x y for motion vectors [w; u]."""
    w, u = _split(x)
    w2, u2 = _split(y)
    return _join(_cross(w, w2), _cross(w, u2) + _cross(u, w2))


def force_cross(x, f):
    """x x* f: motion x acting on force f = [n; f]."""
    w, u = _split(x)
    n, ff = _split(f)
    return _join(_cross(w, n) + _cross(u, ff), _cross(w, ff))


def dot(f, x):
    """Force . motion."""
    return sum((a * b for a, b in zip(f, x) if a != 0 and b != 0), sp.Integer(0))


def inertia_apply(mass, h, j, x):
    """Y x for the spatial inertia (mass, first moment h = m c, rotational inertia j about
    the origin): [j w + h x u; m u - h x w]."""
    w, u = _split(x)
    return _join(j * w + _cross(h, u), mass * u - _cross(h, w))


def axis(jt) -> sp.Matrix:
    return _join([0, 0, 0], Z) if rec._prismatic(jt) else _join(Z, [0, 0, 0])


class _Frames:
    """Carrying spatial vectors between a joint frame and its parent, on the Builder."""

    def __init__(self, b: rec.Builder, ch: rec.Chain, q):
        self.b, self.ch, self.q = b, ch, q

    def force_to_parent(self, k, f):
        """A wrench about frame k's origin, in frame k, as the same wrench about the
        parent's origin in the parent's axes (the CRBA's carry, for shared locals)."""
        b, jt, qk = self.b, self.ch.joints[k], self.q[k]
        n, ff = _split(f)
        ff = b.to_parent(jt, qk, ff)
        n = b.vec(b.to_parent(jt, qk, n) + _cross(rec._offset(jt, qk), ff))
        return _join(n, ff)

    def motion_to_child(self, k, x):
        """A motion vector of the parent (about its origin, its axes) about frame k's."""
        b, jt, qk = self.b, self.ch.joints[k], self.q[k]
        w, u = _split(x)
        p = rec._offset(jt, qk)
        if not rec._is_zero(p):
            u = b.vec(u + _cross(w, p))
        return _join(b.to_child(jt, qk, w), b.to_child(jt, qk, u))


def _recursion(b: rec.Builder, ch: rec.Chain, q_true, qd, qdd, g0, wrench, along=None):
    """Per joint frame: V, A, V x S, A x S, the subtree's wrench F and momentum Mom, and
    the flange wrench F_r in frame n (None without it).  Velocity terms are locals of their
    own, so that two calls at different qdd share them.  ``along``, where given, are the
    joint components S_k . F_k already known (at qdd = FD: tau - f - armature qdd); they
    replace the sums for that component."""
    n = len(ch.joints)
    q = rec._unturned(ch, q_true)
    fr = _Frames(b, ch, q)
    vec = b.vec
    s_ax = [axis(jt) for jt in ch.joints]
    v_prev, a_prev = sp.zeros(6, 1), _join([0, 0, 0], [0, 0, g0])
    vel, acc, vxs, axs = [], [], [], []
    for k in range(n):
        v = vec(fr.motion_to_child(k, v_prev) + s_ax[k] * qd[k])
        vs = vec(motion_cross(v, s_ax[k]))
        a = vec(fr.motion_to_child(k, a_prev) + s_ax[k] * qdd[k] + vec(vs * qd[k]))
        vel.append(v)
        acc.append(a)
        vxs.append(vs)
        axs.append(vec(motion_cross(a, s_ax[k])))
        v_prev, a_prev = v, a
    force, mom = [None] * n, [None] * n
    f_r = None
    if wrench is not None:
        f_r = _join(*reversed(rec._flange_wrench(b, ch, q_true, wrench)))
    for k in reversed(range(n)):
        m_k, h_k, j_k = rec._about_origin(ch.joints[k])    # the composites' own locals
        m_k, h_k, j_k = b.scalar(m_k), b.vec(h_k), b.mat(j_k)
        own = vec(inertia_apply(m_k, h_k, j_k, vel[k]))
        gyro = vec(force_cross(vel[k], own))
        f_k = vec(inertia_apply(m_k, h_k, j_k, acc[k]) + gyro)
        if k + 1 < n:
            f_k = f_k + fr.force_to_parent(k + 1, force[k + 1])
            own = own + fr.force_to_parent(k + 1, mom[k + 1])
        elif f_r is not None:
            f_k = f_k + f_r
        if along is not None:
            f_k = sp.Matrix(f_k)
            f_k[5 if rec._prismatic(ch.joints[k]) else 2] = along[k]
        force[k], mom[k] = vec(f_k), vec(own)
    return SimpleNamespace(q=q, frames=fr, axes=s_ax, vel=vel, acc=acc, vxs=vxs, axs=axs,
                           force=force, mom=mom, f_r=f_r)


def torques(b: rec.Builder, ch: rec.Chain, q, qd, qdd, g0, wrench=None) -> list:
    """The Newton-Euler torques S_k . F_k + armature qdd_k of the spatial recursion (the
    forward dynamics' bias at qdd = 0, sharing its velocity terms with ``partials``)."""
    r = _recursion(b, ch, q, qd, qdd, g0, wrench)
    return [b.scalar(dot(f, s) + jt.armature * a)
            for f, s, jt, a in zip(r.force, r.axes, ch.joints, qdd)]


def partials(b: rec.Builder, ch: rec.Chain, q, qd, qdd, g0, wrench=None, along=None):
    """(dtau_dq, dtau_dqd) of the Newton-Euler torques (armature in, friction not; F_r
    held) as n x n matrices over the Builder's graph, at the given qdd (``along``: see
    ``_recursion``)."""
    n = len(ch.joints)
    q_true = q
    r = _recursion(b, ch, q_true, qd, qdd, g0, wrench, along)
    q, fr, s_ax, vel, vxs, axs = r.q, r.frames, r.axes, r.vel, r.vxs, r.axs
    force, mom, f_r = r.force, r.mom, r.f_r
    vec = b.vec
    # the composite inertias and the rates of their components in their own frames
    mass, first, inert = rec.composites(b, ch, q)
    rates = {s: v for s, v in zip(q_true, qd) if isinstance(s, sp.Symbol)}
    d_first = [rec.time_derivative(b, h, rates) for h in first]
    d_inert = [rec.time_derivative(b, j, rates) for j in inert]

    def y(k, x):
        return vec(inertia_apply(mass[k], first[k], inert[k], x))

    def y_dot(k, x):                                    # d(mass)/dt = 0
        return vec(inertia_apply(0, d_first[k], d_inert[k], x))

    def m_apply(k, x):
        return vec(force_cross(vel[k], y(k, x)) + y_dot(k, x) + force_cross(x, mom[k]))

    dq, dqd = sp.zeros(n, n), sp.zeros(n, n)
    last_axisymmetric = rec.axisymmetric_last_link(ch)
    for k in range(n):
        s = s_ax[k]
        if k == n - 1 and last_axisymmetric:
            # an axisymmetric last body turned about its axis is the same body: only the
            # flange wrench, fixed to it, turns (the recursion runs in the unturned frame)
            phi_q = vec(force_cross(s, f_r)) if f_r is not None else sp.zeros(6, 1)
        else:
            phi_q = vec(force_cross(s, force[k]) + y(k, axs[k]) + m_apply(k, vxs[k]))
        phi_qd = vec(y(k, vxs[k]) + m_apply(k, s))
        # upper triangle: column k carried towards the base
        for i in range(k, -1, -1):
            if i < k:
                phi_q = fr.force_to_parent(i + 1, phi_q)
                phi_qd = fr.force_to_parent(i + 1, phi_qd)
            dq[i, k] = b.scalar(dot(phi_q, s_ax[i]))
            dqd[i, k] = b.scalar(dot(phi_qd, s_ax[i]))
        # lower triangle: row k's gradient with respect to frame i's state
        psi = y(k, s)
        xi = vec(-y(k, vxs[k]) + y_dot(k, s) - force_cross(s, mom[k]))
        for i in range(k - 1, -1, -1):
            xi = fr.force_to_parent(i + 1, vec(xi + force_cross(s_ax[i + 1], psi) * qd[i + 1]))
            psi = fr.force_to_parent(i + 1, psi)
            dq[k, i] = b.scalar(dot(xi, vxs[i]) + dot(psi, axs[i]))
            dqd[k, i] = b.scalar(dot(xi, s_ax[i]) + dot(psi, vxs[i]))
    return dq, dqd
