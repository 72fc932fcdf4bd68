"""Independent numeric reference for the dumbbell multibody model (numpy only).

Method
------
This module does NOT use Kane's method.  Each of the three rigid bodies (the
axle D and the wheels W1, W2) gets its own Newton-Euler equations,

    m_b a_b                        = f_b(applied) + f_b(constraint)
    J_b alpha_b + w_b x (J_b w_b)  = t_b(applied) + t_b(constraint)

(a_b: acceleration of the body's mass centre, alpha_b / w_b: angular
acceleration / velocity, J_b: central inertia, all in F components), i.e. 18
acceleration unknowns.  The joints and the contacts are written as linear
velocity constraints on the 18-vector of body velocities
v = [v_D, w_D, v_W1, w_W1, v_W2, w_W2],

    G(q) v = 0,

and, differentiated once, at acceleration level:  G(q) dv/dt + gamma(q, v) = 0,
where gamma = (dG/dt) v collects the velocity-product terms (derived by hand
below, checked against finite differences in the self-test).  The constraint
forces are G^T lambda (ideal constraints), giving the KKT system

    [ M   -G^T ] [ dv/dt  ]   [ f - gyroscopic ]
    [ G    0   ] [ lambda ] = [     -gamma     ]

solved with np.linalg.lstsq.  When rows are redundant (rolling_both) the
multiplier is indeterminate; the part of it that changes the contact forces is
fixed by minimising the norm of the contact forces (equal lateral components
at the two wheels, as the conventions require).

Conventions (project-wide, thesis section 3.2)
----------------------------------------------
* F fixed, z up, gravity -g k_F.  Rm = ^F R^D, columns i_D, j_D, k_D in F;
  F-coords = Rm @ D-coords; dRm/dt = Rm @ skew([u1, u2, u3]).
* Axle D: mass m_D at p, inertia (D axes) diag(m_D r^2/2, m_D r^2/4 + m_D L^2/12,
  same).  Wheel Wk: mass m_wk, centre W_k = p + s_k (L/2) i_D with s_1 = +1,
  s_2 = -1, inertia (D axes) diag(m_wk R^2/2, m_wk R^2/4, m_wk R^2/4); it can
  turn relative to the axle only about i_D.  (Each wheel is axisymmetric about
  i_D, so its inertia in F is Rm diag(...) Rm^T whatever its spin angle.)
* u = [u1..u8]: u1..u3 = w_D in D components; u4..u6 = dp/dt in F;
  u7, u8 = w_W1 . i_D, w_W2 . i_D (absolute).  w_Wk = w_D + (u_{6+k} - u1) i_D.
* du/dt are the derivatives of these component values.  Because
  d/dt(Rm^T w_D) = Rm^T alpha_D + (Rm skew(u123))^T w_D = Rm^T alpha_D
  - u123 x u123 = Rm^T alpha_D, du1..du3 are alpha_D in D components;
  du4..du6 = a_D (F); du7 = alpha_W1 . i_D + w_W1 . (w_D x i_D)
  (the last term vanishes on the joint manifold, it is kept for clarity).
* Loads: `force` (F comps) at p on the axle, `moment` (D comps) on the axle,
  gravity on every body; no applied torque on the wheels.
* Plane z = z_s, normal +k_F.  n = (k_F - (k_F.i_D) i_D)/|...|, contact point of
  wheel k: c_k = W_k - R n (lowest rim point), height h_k = c_k . k_F - z_s.
  The material point of Wk at c_k has velocity v_Wk + w_Wk x rho, rho = -R n;
  because rho depends on i_D, its time derivative is
  a_Wk + alpha_Wk x rho + w_Wk x drho/dt with drho/dt = -R dn/dt computed from
  di_D/dt = w_D x i_D (NOT w_Wk x (w_Wk x rho)).
* Modes: rigid (w_Wk - w_D).i_D = 0; free; locked w_Wk.i_D = 0 (ideal
  multiplier: a torque along i_D on the wheel, zero in free flight);
  sliding_*: (material velocity at c_k).k_F = 0, force along k_F; rolling_*:
  material velocity at c_k = 0, force in any direction.  All contact modes
  have free wheels.

Units: kg, m, s, N, N m, rad.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "PARAM_NAMES",
    "MODES",
    "DEFAULT_PARAMS",
    "accelerations",
    "contact_heights",
    "kinetic_energy",
    "potential_energy",
    "momentum",
    "angular_momentum",
    "consistent_speeds",
    "place_on_plane",
    "simulate",
    "euler_zyx",
]

PARAM_NAMES = ("m_D", "m_w1", "m_w2", "r", "R", "L", "g", "z_s")
MODES = ("rigid", "free", "locked", "sliding_w1", "sliding_w2", "sliding_both",
         "rolling_w1", "rolling_w2", "rolling_both")
DEFAULT_PARAMS = {"m_D": 1.0, "m_w1": 0.5, "m_w2": 0.5, "r": 0.01, "R": 0.05,
                  "L": 0.3, "g": 9.81, "z_s": 0.21}

_K_F = np.array([0.0, 0.0, 1.0])
_SIGN = {1: 1.0, 2: -1.0}          # W_k = p + _SIGN[k] (L/2) i_D
_NB = 18                            # 3 bodies x (3 translational + 3 rotational)
_RELTOL_SPEEDS = 1e-9               # accelerations(): velocity-constraint check
_KKT_RCOND = 1e-13                  # lstsq cut-off for the (scaled) KKT matrix
_RANK_TOL = 1e-10                   # redundancy detection in G


# ---------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------

def _skew(v):
    """skew(v) @ x == cross(v, x)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _vslice(b):
    """Columns of body b's mass-centre velocity in the 18-vector (b = 0 D, 1 W1, 2 W2)."""
    return slice(6 * b, 6 * b + 3)


def _wslice(b):
    """Columns of body b's angular velocity in the 18-vector."""
    return slice(6 * b + 3, 6 * b + 6)


def _par(params):
    missing = [k for k in PARAM_NAMES if k not in params]
    if missing:
        raise KeyError(f"missing dumbbell parameters: {missing}")
    return {k: float(params[k]) for k in PARAM_NAMES}


def _mode_spec(mode):
    """(axial constraint or None, {wheel: 'sliding'|'rolling'}) for a mode name."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
    if mode in ("rigid", "locked"):
        return mode, {}
    if mode == "free":
        return None, {}
    kind, which = mode.split("_")
    wheels = (1, 2) if which == "both" else (int(which[1]),)
    return None, {k: kind for k in wheels}


def euler_zyx(alpha, beta, gamma):
    """Rm = Rz(alpha) Ry(beta) Rx(gamma), thesis (3.6)-(3.8)."""
    ca, sa, cb, sb, cg, sg = (np.cos(alpha), np.sin(alpha), np.cos(beta),
                              np.sin(beta), np.cos(gamma), np.sin(gamma))
    Rz = np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cg, -sg], [0.0, sg, cg]])
    return Rz @ Ry @ Rx


def _rotation(axis_angle):
    """Rodrigues: rotation matrix exp(skew(axis_angle))."""
    th = np.linalg.norm(axis_angle)
    if th == 0.0:
        return np.eye(3)
    K = _skew(np.asarray(axis_angle) / th)
    return np.eye(3) + np.sin(th) * K + (1.0 - np.cos(th)) * K @ K


def _orthonormalise(Rm):
    """Closest rotation matrix (polar decomposition via SVD)."""
    U, _, Vt = np.linalg.svd(Rm)
    return U @ Vt


# ---------------------------------------------------------------------------
# mass properties and geometry
# ---------------------------------------------------------------------------

def _masses(P):
    return np.array([P["m_D"], P["m_w1"], P["m_w2"]])


def _inertias_D(P):
    """Central inertias of D, W1, W2 in D axes (3.59), (3.62), (3.63)."""
    mD, r, L, R = P["m_D"], P["r"], P["L"], P["R"]
    JD = np.diag([mD * r**2 / 2, mD * r**2 / 4 + mD * L**2 / 12, mD * r**2 / 4 + mD * L**2 / 12])
    JW = [np.diag([m * R**2 / 2, m * R**2 / 4, m * R**2 / 4]) for m in (P["m_w1"], P["m_w2"])]
    return [JD] + JW


def _inertias_F(P, Rm):
    return [Rm @ J @ Rm.T for J in _inertias_D(P)]


def _centres(P, Rm, p):
    """Mass centres of D, W1, W2 in F."""
    i = Rm[:, 0]
    return [np.asarray(p, float), p + 0.5 * P["L"] * i, p - 0.5 * P["L"] * i]


def _normal(Rm):
    """n = unit projection of k_F onto the wheel planes (perpendicular to i_D), and |k - (k.i)i|."""
    i = Rm[:, 0]
    w = _K_F - (_K_F @ i) * i
    nw = np.linalg.norm(w)
    if nw < 1e-12:
        raise ValueError("contact point undefined: the axle is vertical")
    return w / nw, nw


def _normal_rate(Rm, w_D):
    """dn/dt, using di_D/dt = w_D x i_D."""
    i = Rm[:, 0]
    n, nw = _normal(Rm)
    di = np.cross(w_D, i)
    dw = -(_K_F @ di) * i - (_K_F @ i) * di
    return (dw - n * (n @ dw)) / nw


def _rho(P, Rm):
    """Vector from a wheel centre to its contact point, c_k - W_k = -R n (same for both wheels)."""
    return -P["R"] * _normal(Rm)[0]


def _rho_rate(P, Rm, w_D):
    return -P["R"] * _normal_rate(Rm, w_D)


def contact_heights(params, Rm, p):
    """(2,) heights h_1, h_2 (m) of the wheels' lowest rim points above the plane z = z_s."""
    P = _par(params)
    Rm, p = np.asarray(Rm, float), np.asarray(p, float)
    centres = _centres(P, Rm, p)
    rho = _rho(P, Rm)
    return np.array([(centres[k] + rho) @ _K_F - P["z_s"] for k in (1, 2)])


# ---------------------------------------------------------------------------
# generalized speeds <-> body velocities
# ---------------------------------------------------------------------------

def _speed_map(P, Rm):
    """T (18, 8): body velocities v = T u (the joint constraints hold for any u)."""
    i = Rm[:, 0]
    T = np.zeros((_NB, 8))
    T[_wslice(0), 0:3] = Rm                               # w_D = Rm u123
    T[_vslice(0), 3:6] = np.eye(3)                        # v_D = u456
    for k in (1, 2):
        s = _SIGN[k]
        # w_Wk = w_D - u1 i_D + u_{6+k} i_D
        T[_wslice(k), 0:3] = Rm
        T[_wslice(k), 0] -= i
        T[_wslice(k), 5 + k] = i
        # v_Wk = v_D + s (L/2) w_D x i_D = v_D - s (L/2) skew(i) Rm u123
        T[_vslice(k), 3:6] = np.eye(3)
        T[_vslice(k), 0:3] = -s * 0.5 * P["L"] * _skew(i) @ Rm
    return T


def _du_from_body(Rm, v, vdot):
    """d/dt of u from body velocities v and accelerations vdot (18-vectors)."""
    i = Rm[:, 0]
    w_D = v[_wslice(0)]
    du = np.empty(8)
    du[0:3] = Rm.T @ vdot[_wslice(0)]                     # alpha_D in D components
    du[3:6] = vdot[_vslice(0)]                            # a_D
    for k in (1, 2):
        du[5 + k] = vdot[_wslice(k)] @ i + v[_wslice(k)] @ np.cross(w_D, i)
    return du


# ---------------------------------------------------------------------------
# constraints: rows of G (r, 18) and gamma (r,) with G dv/dt + gamma = 0
# ---------------------------------------------------------------------------

def _block(rows):
    return np.atleast_2d(np.asarray(rows, float))


def _joint_translation(P, Rm, v, k):
    """W_k stays at p + s (L/2) i_D:  v_Wk - v_D + s (L/2) i_D x w_D = 0."""
    s, i = _SIGN[k], Rm[:, 0]
    w_D = v[_wslice(0)]
    G = np.zeros((3, _NB))
    G[:, _vslice(0)] = -np.eye(3)
    G[:, _wslice(0)] = s * 0.5 * P["L"] * _skew(i)
    G[:, _vslice(k)] = np.eye(3)
    gamma = -s * 0.5 * P["L"] * np.cross(w_D, np.cross(w_D, i))
    names = [f"joint {k} position ({c})" for c in "xyz"]
    return G, gamma, names


def _relative_spin_rows(Rm, v, k, axes, label):
    """(w_Wk - w_D) . e = 0 for the given D axes e; d/dt e = w_D x e."""
    w_D, w_W = v[_wslice(0)], v[_wslice(k)]
    G = np.zeros((len(axes), _NB))
    gamma = np.zeros(len(axes))
    names = []
    for row, a in enumerate(axes):
        e = Rm[:, a]
        G[row, _wslice(k)] = e
        G[row, _wslice(0)] = -e
        gamma[row] = (w_W - w_D) @ np.cross(w_D, e)
        names.append(f"{label} {k} ((w_W{k} - w_D).{'ijk'[a]}_D)")
    return G, gamma, names


def _joint_rotation(Rm, v, k):
    """The wheel turns relative to the axle only about i_D."""
    return _relative_spin_rows(Rm, v, k, (1, 2), "joint")


def _rigid_spin(Rm, v, k):
    return _relative_spin_rows(Rm, v, k, (0,), "rigid wheel")


def _locked_spin(Rm, v, k):
    """w_Wk . i_D = 0 (ideal multiplier: torque along i_D on wheel k)."""
    i, w_D, w_W = Rm[:, 0], v[_wslice(0)], v[_wslice(k)]
    G = np.zeros((1, _NB))
    G[0, _wslice(k)] = i
    gamma = np.array([w_W @ np.cross(w_D, i)])
    return G, gamma, [f"locked wheel {k} (w_W{k}.i_D)"]


def _sliding_contact(P, Rm, v, k):
    """(v_Wk + w_Wk x rho) . k_F = 0; force along k_F at c_k."""
    rho, rho_dot = _rho(P, Rm), _rho_rate(P, Rm, v[_wslice(0)])
    G = np.zeros((1, _NB))
    G[0, _vslice(k)] = _K_F
    G[0, _wslice(k)] = np.cross(rho, _K_F)
    gamma = np.array([np.cross(v[_wslice(k)], rho_dot) @ _K_F])
    return G, gamma, [f"sliding contact {k} (normal velocity)"]


def _rolling_contact(P, Rm, v, k):
    """v_Wk + w_Wk x rho = 0; any force at c_k."""
    rho, rho_dot = _rho(P, Rm), _rho_rate(P, Rm, v[_wslice(0)])
    G = np.zeros((3, _NB))
    G[:, _vslice(k)] = np.eye(3)
    G[:, _wslice(k)] = -_skew(rho)
    gamma = np.cross(v[_wslice(k)], rho_dot)
    return G, gamma, [f"rolling contact {k} ({c} velocity)" for c in "xyz"]


def _constraints(mode, P, Rm, v):
    """All constraint rows of a mode.

    Returns G (r, 18), gamma (r,), names (r,), joint (r,) bool mask of the
    joint rows (always satisfied by v = T u) and contact: {k: (row indices,
    kind)} where the multipliers of those rows give the plane's force on Wk.
    """
    axial, contacts = _mode_spec(mode)
    blocks, joint, contact = [], [], {}
    n = 0

    def add(block, is_joint):
        nonlocal n
        G, gamma, names = block
        blocks.append((_block(G), np.atleast_1d(gamma), names))
        joint.extend([is_joint] * len(names))
        n += len(names)
        return list(range(n - len(names), n))

    for k in (1, 2):
        add(_joint_translation(P, Rm, v, k), True)
        add(_joint_rotation(Rm, v, k), True)
        if axial == "rigid":
            add(_rigid_spin(Rm, v, k), False)
        elif axial == "locked":
            add(_locked_spin(Rm, v, k), False)
    for k, kind in contacts.items():
        block = _sliding_contact(P, Rm, v, k) if kind == "sliding" else _rolling_contact(P, Rm, v, k)
        contact[k] = (add(block, False), kind)
    G = np.vstack([b[0] for b in blocks])
    gamma = np.concatenate([b[1] for b in blocks])
    names = [nm for b in blocks for nm in b[2]]
    return G, gamma, names, np.array(joint), contact


def _mode_velocity_rows(mode, P, Rm):
    """C (r, 8), names: the mode's velocity constraints on u (C u = 0)."""
    T = _speed_map(P, Rm)
    G, _, names, joint, _ = _constraints(mode, P, Rm, np.zeros(_NB))
    C = G[~joint] @ T
    return C, [nm for nm, j in zip(names, joint) if not j]


def _check_speeds(mode, P, Rm, u):
    C, names = _mode_velocity_rows(mode, P, Rm)
    for row, name in zip(C, names):
        res = row @ u
        scale = np.linalg.norm(row) * np.linalg.norm(u)
        if abs(res) > _RELTOL_SPEEDS * scale:
            raise ValueError(f"mode {mode!r}: velocity constraint '{name}' violated "
                             f"(residual {res:.3e}, relative {abs(res) / scale:.3e})")


# ---------------------------------------------------------------------------
# Newton-Euler with multipliers
# ---------------------------------------------------------------------------

def _mass_matrix(P, Rm):
    M = np.zeros((_NB, _NB))
    for b, (m, J) in enumerate(zip(_masses(P), _inertias_F(P, Rm))):
        M[_vslice(b), _vslice(b)] = m * np.eye(3)
        M[_wslice(b), _wslice(b)] = J
    return M


def _applied_minus_gyro(P, Rm, v, force, moment):
    """Right-hand side of the Newton-Euler equations: applied loads minus w x J w."""
    f = np.zeros(_NB)
    for b, (m, J) in enumerate(zip(_masses(P), _inertias_F(P, Rm))):
        w = v[_wslice(b)]
        f[_vslice(b)] = -m * P["g"] * _K_F
        f[_wslice(b)] = -np.cross(w, J @ w)
    f[_vslice(0)] += force
    f[_wslice(0)] += Rm @ moment
    return f


def _min_norm_contact(G, lam, contact):
    """Shift lam along null(G^T) to minimise the norm of the contact multipliers."""
    idx = [i for rows, _ in contact.values() for i in rows]
    if not idx:
        return lam
    U, s, _ = np.linalg.svd(G)
    rank = int(np.sum(s > _RANK_TOL * s[0]))
    N = U[:, rank:]                     # G^T N = 0: multiplier changes that do nothing
    if N.shape[1] == 0:
        return lam
    c = np.linalg.lstsq(N[idx], -lam[idx], rcond=None)[0]
    return lam + N @ c


def _solve(mode, P, Rm, u, force, moment):
    """Body accelerations (18,), multipliers, constraint data, body velocities."""
    T = _speed_map(P, Rm)
    v = T @ u
    G, gamma, names, joint, contact = _constraints(mode, P, Rm, v)
    M = _mass_matrix(P, Rm)
    f = _applied_minus_gyro(P, Rm, v, force, moment)
    r = G.shape[0]
    K = np.block([[M, -G.T], [G, np.zeros((r, r))]])
    rhs = np.concatenate([f, -gamma])
    # symmetric diagonal scaling (kg vs kg m^2) for a better-conditioned lstsq
    d = np.ones(_NB + r)
    d[:_NB] = 1.0 / np.sqrt(np.diag(M))
    Ks = d[:, None] * K * d[None, :]
    xs = np.linalg.lstsq(Ks, d * rhs, rcond=_KKT_RCOND)[0]
    x = d * xs
    vdot, lam = x[:_NB], x[_NB:]
    lam = _min_norm_contact(G, lam, contact)
    return vdot, lam, (G, gamma, names, contact), v


def _contact_forces(lam, contact):
    F = np.zeros((2, 3))
    for k, (rows, kind) in contact.items():
        F[k - 1] = lam[rows[0]] * _K_F if kind == "sliding" else lam[rows]
    return F


def _as_state(Rm, p, u):
    return (np.asarray(Rm, float).reshape(3, 3), np.asarray(p, float).reshape(3),
            np.asarray(u, float).reshape(8))


def accelerations(mode, params, Rm, p, u, force, moment):
    """Newton-Euler with multipliers for one state.

    params: dict with PARAM_NAMES; Rm (3,3) rotation ^F R^D; p (3,) F; u (8,);
    force (3,) N in F at p; moment (3,) N m in D components, on the axle.
    u must satisfy the mode's velocity constraints (ValueError otherwise).
    Returns (du, contact_forces): du (8,) = d/dt [u1..u8] (du1..du3 = alpha_D in
    D comps, du4..du6 = dp/dt/dt in F, du7/du8 = d/dt (w_Wk . i_D)) and
    contact_forces (2, 3), the force of the plane on W1 and W2 (F comps, N;
    zero rows for wheels not in contact).
    """
    P = _par(params)
    Rm, p, u = _as_state(Rm, p, u)
    if np.abs(Rm.T @ Rm - np.eye(3)).max() > 1e-9 or np.linalg.det(Rm) < 0:
        raise ValueError("Rm is not a rotation matrix")
    _check_speeds(mode, P, Rm, u)
    return _accelerations_unchecked(mode, P, Rm, p, u, force, moment)


def _accelerations_unchecked(mode, P, Rm, p, u, force, moment):
    force = np.asarray(force, float).reshape(3)
    moment = np.asarray(moment, float).reshape(3)
    vdot, lam, (G, gamma, names, contact), v = _solve(mode, P, Rm, u, force, moment)
    return _du_from_body(Rm, v, vdot), _contact_forces(lam, contact)


# ---------------------------------------------------------------------------
# energies and momenta
# ---------------------------------------------------------------------------

def _body_velocities(P, Rm, u):
    v = _speed_map(P, Rm) @ np.asarray(u, float)
    return [v[_vslice(b)] for b in range(3)], [v[_wslice(b)] for b in range(3)]


def kinetic_energy(params, Rm, u):
    """Total kinetic energy (J): sum of 1/2 m v^2 + 1/2 w.J w over D, W1, W2."""
    P = _par(params)
    Rm = np.asarray(Rm, float)
    vs, ws = _body_velocities(P, Rm, u)
    return float(sum(0.5 * m * v @ v + 0.5 * w @ J @ w
                     for m, J, v, w in zip(_masses(P), _inertias_F(P, Rm), vs, ws)))


def potential_energy(params, Rm, p):
    """Gravitational potential energy (J), zero at z = 0."""
    P = _par(params)
    centres = _centres(P, np.asarray(Rm, float), np.asarray(p, float))
    return float(P["g"] * sum(m * c[2] for m, c in zip(_masses(P), centres)))


def momentum(params, Rm, u):
    """Linear momentum (3,), F components, kg m/s."""
    P = _par(params)
    vs, _ = _body_velocities(P, np.asarray(Rm, float), u)
    return sum(m * v for m, v in zip(_masses(P), vs))


def angular_momentum(params, Rm, p, u):
    """Angular momentum (3,) about the origin of F, F components, kg m^2/s."""
    P = _par(params)
    Rm, p = np.asarray(Rm, float), np.asarray(p, float)
    vs, ws = _body_velocities(P, Rm, u)
    centres = _centres(P, Rm, p)
    return sum(np.cross(c, m * v) + J @ w
               for m, J, c, v, w in zip(_masses(P), _inertias_F(P, Rm), centres, vs, ws))


# ---------------------------------------------------------------------------
# consistent initial states
# ---------------------------------------------------------------------------

def consistent_speeds(mode, params, Rm, p, u_guess):
    """The u closest to u_guess (Euclidean) satisfying the mode's velocity constraints."""
    P = _par(params)
    Rm = np.asarray(Rm, float)
    u_guess = np.asarray(u_guess, float).reshape(8)
    C, _ = _mode_velocity_rows(mode, P, Rm)
    if C.shape[0] == 0:
        return u_guess.copy()
    return u_guess - np.linalg.pinv(C, rcond=1e-12) @ (C @ u_guess)


def place_on_plane(params, Rm, p, wheels):
    """A configuration near (Rm, p) with h_k = 0 for k in `wheels`.

    (k,): p_z is shifted.  (1, 2): the axle is first made horizontal by the
    smallest rotation about the horizontal axis perpendicular to i_D (about p),
    then p_z is shifted (p_z = z_s + R).
    """
    P = _par(params)
    Rm, p = np.asarray(Rm, float).copy(), np.asarray(p, float).copy()
    wheels = tuple(sorted(set(wheels)))
    if wheels not in ((1,), (2,), (1, 2)):
        raise ValueError(f"wheels must be (1,), (2,) or (1, 2), got {wheels}")
    if wheels == (1, 2):
        i = Rm[:, 0]
        axis = np.cross(_K_F, i)
        if np.linalg.norm(axis) < 1e-12:
            raise ValueError("axle vertical: no unique way to make it horizontal")
        axis /= np.linalg.norm(axis)          # horizontal, perpendicular to i_D
        tilt = np.arcsin(np.clip(i @ _K_F, -1.0, 1.0))
        # rotating by +tilt about k_F x i_D / |..| turns i_D towards -k_F
        Rm = _orthonormalise(_rotation(tilt * axis) @ Rm)
    h = contact_heights(P, Rm, p)
    p[2] -= h[wheels[0] - 1]
    return Rm, p


# ---------------------------------------------------------------------------
# integration
# ---------------------------------------------------------------------------

def _state_rate(mode, P, Rm, p, u, force, moment):
    du, _ = _accelerations_unchecked(mode, P, _orthonormalise(Rm), p, u, force, moment)
    return Rm @ _skew(u[0:3]), u[3:6].copy(), du


def simulate(mode, params, Rm, p, u, force, moment, dt, steps):
    """Classic RK4 on (Rm, p, u) with constant loads; Rm re-orthonormalised (SVD) each step.

    Returns (Rms (steps+1, 3, 3), ps (steps+1, 3), us (steps+1, 8)); index 0 is
    the initial state.  The initial u must satisfy the mode's velocity
    constraints; no projection is applied afterwards (drift is reported by the
    self-test).  Stage accelerations use the orthonormalised stage Rm.
    """
    P = _par(params)
    Rm, p, u = _as_state(Rm, p, u)
    accelerations(mode, P, Rm, p, u, force, moment)      # validates the initial state
    Rms, ps, us = [Rm], [p], [u]
    for _ in range(steps):
        k1 = _state_rate(mode, P, Rm, p, u, force, moment)
        k2 = _state_rate(mode, P, Rm + 0.5 * dt * k1[0], p + 0.5 * dt * k1[1], u + 0.5 * dt * k1[2],
                         force, moment)
        k3 = _state_rate(mode, P, Rm + 0.5 * dt * k2[0], p + 0.5 * dt * k2[1], u + 0.5 * dt * k2[2],
                         force, moment)
        k4 = _state_rate(mode, P, Rm + dt * k3[0], p + dt * k3[1], u + dt * k3[2], force, moment)
        Rm, p, u = (x + dt / 6.0 * (a + 2 * b + 2 * c + d)
                    for x, a, b, c, d in zip((Rm, p, u), k1, k2, k3, k4))
        Rm = _orthonormalise(Rm)
        Rms.append(Rm)
        ps.append(p)
        us.append(u)
    return np.array(Rms), np.array(ps), np.array(us)


# ---------------------------------------------------------------------------
# self-test
# ---------------------------------------------------------------------------

def _example_state(mode, P, rng):
    """A random admissible state (Rm, p, u) of a mode (on the contact manifold if needed)."""
    _, contacts = _mode_spec(mode)
    Rm = euler_zyx(*rng.uniform(-1.0, 1.0, 3))
    p = np.array([0.1, -0.2, 0.4]) + 0.05 * rng.standard_normal(3)
    if contacts:
        Rm, p = place_on_plane(P, Rm, p, tuple(contacts))
    u = consistent_speeds(mode, P, Rm, p, rng.uniform(-3.0, 3.0, 8))
    return Rm, p, u


def _power_terms(P, Rm, v, vdot):
    """Terms m a.v and w.(J alpha) of dK/dt, and their magnitude scales m|a||v|, |w||J alpha|."""
    terms, scales = [], []
    for b, (m, J) in enumerate(zip(_masses(P), _inertias_F(P, Rm))):
        a, vb, w, Ja = vdot[_vslice(b)], v[_vslice(b)], v[_wslice(b)], J @ vdot[_wslice(b)]
        terms += [m * a @ vb, w @ Ja]
        scales += [m * np.linalg.norm(a) * np.linalg.norm(vb), np.linalg.norm(w) * np.linalg.norm(Ja)]
    return terms, scales


def _report(label, value, tol, ok=None):
    ok = value <= tol if ok is None else ok
    print(f"  [{'ok' if ok else 'FAIL'}] {label}: {value:.3e} (tol {tol:.0e})")
    return ok


def _test_power(rng):
    print("(1) constraint forces do no work: dK/dt (+dV/dt) = applied power")
    ok = True
    P0 = dict(DEFAULT_PARAMS, m_w2=0.3)
    for mode in MODES:
        worst = 0.0
        for trial in range(5):
            Pg0 = dict(P0, g=0.0)
            Rm, p, u = _example_state(mode, Pg0, rng)
            vdot, lam, _, v = _solve(mode, Pg0, Rm, u, np.zeros(3), np.zeros(3))
            terms, scales = _power_terms(Pg0, Rm, v, vdot)
            worst = max(worst, abs(sum(terms)) / sum(scales))
            # with gravity and loads: dK/dt + dV/dt - force.v_p - moment.w_D = 0
            force, moment = rng.standard_normal(3), 0.01 * rng.standard_normal(3)
            vdot, lam, _, v = _solve(mode, P0, Rm, u, force, moment)
            terms, scales = _power_terms(P0, Rm, v, vdot)
            for b, m in enumerate(_masses(P0)):
                terms.append(P0["g"] * m * v[_vslice(b)][2])
                scales.append(P0["g"] * m * np.linalg.norm(v[_vslice(b)]))
            w_D, M_F = v[_wslice(0)], Rm @ moment
            terms += [-force @ u[3:6], -M_F @ w_D]
            scales += [np.linalg.norm(force) * np.linalg.norm(u[3:6]),
                       np.linalg.norm(M_F) * np.linalg.norm(w_D)]
            worst = max(worst, abs(sum(terms)) / sum(scales))
        ok &= _report(f"{mode:13s} max |power residual| / sum of |m||a||v|-type scales", worst, 1e-10)
    # also along an RK4 trajectory: total energy drift
    for mode in ("free", "sliding_w1", "rolling_w2", "rolling_both"):
        Rm, p, u = _example_state(mode, P0, rng)
        drifts = []
        for dt in (2e-3, 1e-3):
            Rms, ps, us = simulate(mode, P0, Rm, p, u, np.zeros(3), np.zeros(3), dt, int(0.2 / dt))
            E = np.array([kinetic_energy(P0, R_, u_) + potential_energy(P0, R_, p_)
                          for R_, p_, u_ in zip(Rms, ps, us)])
            drifts.append(np.abs(E - E[0]).max() / abs(kinetic_energy(P0, Rm, u)))
        ok &= _report(f"{mode:13s} energy drift/K over 0.2 s (dt=2e-3: {drifts[0]:.1e})",
                      drifts[1], 1e-6)
    return ok


def _test_momenta(rng):
    print("(2) free/rigid/locked, g = 0, no loads: momentum and angular momentum conserved")
    ok = True
    P = dict(DEFAULT_PARAMS, m_w2=0.3, g=0.0)
    z3 = np.zeros(3)
    for mode in ("free", "rigid", "locked"):
        Rm, p, u = _example_state(mode, P, rng)
        # instantaneous: sum m a = 0 and d/dt H_O = 0
        vdot, _, _, v = _solve(mode, P, Rm, u, z3, z3)
        centres = _centres(P, Rm, p)
        Js = _inertias_F(P, Rm)
        dP = sum(m * vdot[_vslice(b)] for b, m in enumerate(_masses(P)))
        dH = sum(np.cross(centres[b], m * vdot[_vslice(b)]) + Js[b] @ vdot[_wslice(b)]
                 + np.cross(v[_wslice(b)], Js[b] @ v[_wslice(b)]) for b, m in enumerate(_masses(P)))
        scale = max(np.abs(m * vdot[_vslice(b)]).max() for b, m in enumerate(_masses(P)))
        ok &= _report(f"{mode:7s} |dP/dt| / max|m a|", np.abs(dP).max() / scale, 1e-10)
        hscale = max(np.abs(Js[b] @ vdot[_wslice(b)]).max() for b in range(3)) + scale
        ok &= _report(f"{mode:7s} |dH/dt| / scale", np.abs(dH).max() / hscale, 1e-10)
        drifts = []
        for dt in (4e-3, 2e-3):
            Rms, ps, us = simulate(mode, P, Rm, p, u, z3, z3, dt, int(0.4 / dt))
            P0, H0 = momentum(P, Rm, u), angular_momentum(P, Rm, p, u)
            dPm = max(np.abs(momentum(P, R_, u_) - P0).max() for R_, u_ in zip(Rms, us))
            dHm = max(np.abs(angular_momentum(P, R_, p_, u_) - H0).max()
                      for R_, p_, u_ in zip(Rms, ps, us))
            drifts.append((dPm / np.abs(P0).max(), dHm / np.abs(H0).max()))
        for j, what in enumerate(("P", "H_O")):
            big, small = drifts[0][j], drifts[1][j]
            shrinking = small < 1e-13 or small < big / 8.0
            ok &= _report(f"{mode:7s} {what} drift over 0.4 s, dt=2e-3 (dt=4e-3: {big:.1e})",
                          small, 1e-7, ok=small <= 1e-7 and shrinking)
    return ok


def _central_diff(fun, h):
    """Richardson-extrapolated central difference at t = 0 (error O(h^4))."""
    d1 = (fun(h) - fun(-h)) / (2 * h)
    d2 = (fun(h / 2) - fun(-h / 2)) / h
    return (4 * d2 - d1) / 3


def _test_gamma_fd(rng):
    print("(3) acceleration-level terms gamma vs central differences of G(q(t)) v(t)")
    ok = True
    P = dict(DEFAULT_PARAMS, m_w2=0.3)
    for mode in ("rigid", "locked", "sliding_both", "rolling_both"):
        Rm0 = euler_zyx(*rng.uniform(-1.0, 1.0, 3))
        W = rng.standard_normal(3)                    # constant w_D (in F) along the path
        v0, v1 = rng.standard_normal(_NB), rng.standard_normal(_NB)   # generic, off-manifold
        v0[_wslice(0)], v1[_wslice(0)] = W, 0.0

        def Rm_at(t):
            return _rotation(W * t) @ Rm0

        def phi(t):
            G, _, _, _, _ = _constraints(mode, P, Rm_at(t), v0 + v1 * t)
            return G @ (v0 + v1 * t)

        G, gamma, names, _, _ = _constraints(mode, P, Rm0, v0)
        fd = _central_diff(phi, 1e-3) - G @ v1
        err = np.abs(fd - gamma).max() / max(np.abs(gamma).max(), 1.0)
        ok &= _report(f"{mode:13s} max |gamma - FD| (all {len(names)} rows)", err, 1e-8)
    # u <-> body-velocity map: du from (v, vdot) vs FD of u(t) along a path
    Rm0 = euler_zyx(*rng.uniform(-1.0, 1.0, 3))
    W, u0, u1 = rng.standard_normal(3), rng.standard_normal(8), rng.standard_normal(8)

    def u_at(t):
        Rm = _rotation(W * t) @ Rm0
        u = u0 + u1 * t
        u[0:3] = Rm.T @ W
        return Rm, u

    vdot = _central_diff(lambda t: _speed_map(P, u_at(t)[0]) @ u_at(t)[1], 1e-3)
    du_fd = _central_diff(lambda t: u_at(t)[1], 1e-3)
    Rm, u = u_at(0.0)
    du = _du_from_body(Rm, _speed_map(P, Rm) @ u, vdot)
    ok &= _report("du from body accelerations vs FD of u(t)", np.abs(du - du_fd).max(), 1e-8)
    return ok


def _test_rigid_euler(rng):
    print("(4) rigid, m_w1 = m_w2: Euler's equations with I1, I2 of (3.27)-(3.28); free: (3.67),(3.73),(3.74)")
    ok = True
    P = dict(DEFAULT_PARAMS)
    mD, mw, r, R, L, g = P["m_D"], P["m_w1"] + P["m_w2"], P["r"], P["R"], P["L"], P["g"]
    I1 = mD * r**2 / 2 + mw * R**2 / 2
    I2 = mD * r**2 / 4 + mw * R**2 / 4 + mD * L**2 / 12 + mw * L**2 / 4
    m = mD + mw
    worst_rot, worst_tr, worst_spin = 0.0, 0.0, 0.0
    for _ in range(10):
        Rm, p, u = _example_state("rigid", P, rng)
        force, moment = rng.standard_normal(3), 0.01 * rng.standard_normal(3)
        du, _ = accelerations("rigid", P, Rm, p, u, force, moment)
        u1, u2, u3 = u[0:3]
        euler = np.array([moment[0] / I1,
                          (moment[1] + (I2 - I1) * u1 * u3) / I2,
                          (moment[2] - (I2 - I1) * u1 * u2) / I2])
        worst_rot = max(worst_rot, np.abs(du[0:3] - euler).max() / np.abs(euler).max())
        trans = (force - m * g * _K_F) / m
        worst_tr = max(worst_tr, np.abs(du[3:6] - trans).max() / np.abs(trans).max())
        worst_spin = max(worst_spin, np.abs(du[6:8] - du[0]).max() / abs(du[0]))
    ok &= _report("rigid du1..du3 vs Euler (rel)", worst_rot, 1e-10)
    ok &= _report("rigid du4..du6 vs (force - m g k)/m (rel)", worst_tr, 1e-10)
    ok &= _report("rigid du7 = du8 = du1 (rel)", worst_spin, 1e-10)
    Pu = dict(P, m_w2=0.3)
    worst_free, worst_locked = 0.0, 0.0
    for _ in range(10):
        Rm, p, u = _example_state("free", Pu, rng)
        force, moment = rng.standard_normal(3), 0.01 * rng.standard_normal(3)
        du, _ = accelerations("free", Pu, Rm, p, u, force, moment)
        scale = np.abs(du).max()
        worst_free = max(worst_free, abs(du[0] - moment[0] / (mD * r**2 / 2)) / scale,
                         np.abs(du[6:8]).max() / scale)
        Rm, p, u = _example_state("locked", Pu, rng)
        vdot, lam, (G, _, names, _), v = _solve("locked", Pu, Rm, u, force, moment)
        rows = [j for j, nm in enumerate(names) if nm.startswith("locked")]
        scale = np.abs(lam).max()
        worst_locked = max(worst_locked, np.abs(lam[rows]).max() / scale)
    ok &= _report("free du1 = M1/I1^D, du7 = du8 = 0 (rel)", worst_free, 1e-10)
    ok &= _report("locked: wheel-locking torque / max multiplier", worst_locked, 1e-10)
    return ok


def _test_rolling_both(rng):
    print("(5) rolling_both on a horizontal axle under gravity")
    ok = True
    P = dict(DEFAULT_PARAMS, m_w2=0.3)
    Rm0, p0 = euler_zyx(0.4, 0.3, 0.7), np.array([0.1, 0.2, 0.5])
    Rm, p = place_on_plane(P, Rm0, p0, (1, 2))
    tilt_left = abs(Rm[:, 0] @ _K_F)
    spin_axis = np.cross(_K_F, Rm0[:, 0])
    about_perp = np.abs(Rm @ Rm0.T @ spin_axis - spin_axis).max()   # rotation axis = k x i_D
    ok &= _report("place_on_plane((1,2)): |i_D.k_F|, max|h_k|, axis check",
                  max(tilt_left, np.abs(contact_heights(P, Rm, p)).max(), about_perp), 1e-14)
    u = consistent_speeds("rolling_both", P, Rm, p, np.array([2.0, 0, 0, 0, 0, 0, 10.0, 6.0]))
    force, moment = np.array([0.3, -0.2, 0.0]), np.array([0.001, 0.0, 0.0])
    Rms, ps, us = simulate("rolling_both", P, Rm, p, u, force, moment, 1e-3, 1000)
    vc_max, h_max, fz_min, fz_sum_err, lat_err = 0.0, 0.0, np.inf, 0.0, 0.0
    m = sum(_masses(P))
    for R_, p_, u_ in zip(Rms, ps, us):
        v = _speed_map(P, R_) @ u_
        rho = _rho(P, R_)
        for k in (1, 2):
            vc = v[_vslice(k)] + np.cross(v[_wslice(k)], rho)
            vc_max = max(vc_max, np.abs(vc).max())
        h_max = max(h_max, np.abs(contact_heights(P, R_, p_)).max())
        _, F = _accelerations_unchecked("rolling_both", P, R_, p_, u_, force, moment)
        fz_min = min(fz_min, F[:, 2].min())
        fz_sum_err = max(fz_sum_err, abs(F[:, 2].sum() - m * P["g"]) / (m * P["g"]))
        lat_err = max(lat_err, abs((F[0] - F[1]) @ R_[:, 0]) / np.abs(F).max())
    speed = np.linalg.norm(us[:, 3:6], axis=1).max()
    ok &= _report(f"max contact-point speed over 1 s, dt=1e-3 (axle speed ~{speed:.2f} m/s)",
                  vc_max, 1e-8)
    ok &= _report("max |h_k| over 1 s", h_max, 1e-8)
    ok &= fz_min > 0
    print(f"  [{'ok' if fz_min > 0 else 'FAIL'}] min normal force along the run: {fz_min:.4f} N (> 0)")
    ok &= _report("F1z + F2z = m g (vertical equilibrium, rel)", fz_sum_err, 1e-8)
    ok &= _report("equal lateral (i_D) components of the contact forces", lat_err, 1e-10)
    _, F = accelerations("rolling_both", P, Rm, p, u, force, moment)
    print(f"  initial contact forces (N): W1 {np.round(F[0], 5)}, W2 {np.round(F[1], 5)}")
    return ok


def _self_test():
    rng = np.random.default_rng(20240613)
    results = [_test_power(rng), _test_momenta(rng), _test_gamma_fd(rng),
               _test_rigid_euler(rng), _test_rolling_both(rng)]
    # the velocity check of accelerations() must name the violated constraint
    P = dict(DEFAULT_PARAMS)
    Rm, p, u = _example_state("rolling_w1", P, rng)
    try:
        accelerations("rolling_w1", P, Rm, p, u + 0.1, np.zeros(3), np.zeros(3))
        print("  [FAIL] inconsistent speeds accepted")
        results.append(False)
    except ValueError as exc:
        print(f"  [ok] inconsistent speeds rejected: {exc}")
    print("ALL PASSED" if all(results) else "SOME CHECKS FAILED")
    return all(results)


if __name__ == "__main__":
    raise SystemExit(0 if _self_test() else 1)
