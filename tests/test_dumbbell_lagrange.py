"""The generated dumbbell code against an independent second derivation.

The project derives the dumbbell (thesis section 3.2) by Kane's method in rotation-matrix
form (``derivations/dumbbell.py``): the orientation of the axle is ^F R^D itself, the
speeds are the body angular velocity, the velocity of the axle centre and the wheels'
absolute spins, and contact forces come from the full equations M8 du/dt - f8 = A^T lam.

This module derives the same system again by a different method: Lagrange's equations of
the second kind, built with ``sympy.physics.mechanics`` (``ReferenceFrame``,
``orient_body_fixed(..., 'zyx')``, ``Point``, ``RigidBody``, ``inertia``,
``LagrangesMethod``), in the generalized coordinates

    q = (alpha, beta, gamma, x, y, z, phi1, phi2)

-- ZYX Euler angles of the axle (^F R^D = Rz(alpha) Ry(beta) Rx(gamma)), the position of
the axle centre in F, and the wheel angles relative to the axle.  Nothing of the project's
derivation is used: no rotation-matrix kinematics, no partial velocities, no constraint
matrix.  From Lagrange's qdd the project's speeds and their rates are obtained by the maps

    u1..u3 = omega_D in D components (sympy's angular velocity, = E(euler) euler_dot),
    u4..u6 = (x, y, z)_dot,   u7 = omega_W1 . i_D = u1 + phi1_dot,   u8 = u1 + phi2_dot,

differentiated symbolically once (chain rule in q, qd, qdd), so du/dt follows from
(q, qd, qdd) and can be compared with the generated ``<mode>_rhs``.

Modes checked: ``free`` (8 coordinates), ``rigid`` (phi1 = phi2 = 0, 6 coordinates) and
``sliding_w1`` (8 coordinates with the holonomic constraint h1(q) = 0, the height of wheel
1's lowest rim point above the plane z = z_s, handled by a Lagrange multiplier).

Multiplier sign.  ``LagrangesMethod`` stores ``lam_coeffs = -dh1/dq`` and its
``mass_matrix = [M | lam_coeffs^T]``; solving ``mass_matrix_full x = forcing_full`` for
x = (qd, qdd, lam) therefore means  M qdd = f + lam dh1/dq.  The plane's normal force N
(along +k_F at the contact point) has generalized force N dh1/dq, so N = +lam in that
convention (``NORMAL_FORCE_SIGN`` below, checked at every state: the opposite sign fails).
(Note: ``LagrangesMethod.eom`` carries the opposite sign of lam, M qdd - f + lam dh1/dq.)

The Lagrange side is checked on its own too: at every state the rate of the total energy
d(T + V)/dt computed from its qdd must equal the power of the applied force and moment
(the frictionless contact does no work).
"""
from __future__ import annotations

import functools

import numpy as np
import pytest
import sympy as sp
import sympy.physics.mechanics as me

from hapgen.codegen import handle

N_STATES = 20
TOL = 1e-9                 # relative tolerance of every comparison with the generated code
NORMAL_FORCE_SIGN = +1.0   # N = NORMAL_FORCE_SIGN * lam for mass_matrix_full / forcing_full

PARAM_NAMES = ("m_D", "m_w1", "m_w2", "r", "R", "L", "g", "z_s")


def rel_err(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)


# -- the Lagrange model --------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def lagrange_model(mode: str):
    """Lagrange's equations of the dumbbell in mode 'free', 'rigid' or 'sliding_w1',
    lambdified: returns a dict of numeric functions of (q, qd, params, force, moment)."""
    t = me.dynamicsymbols._t
    wheels_free = mode != "rigid"
    names = ["alpha", "beta", "gamma", "x", "y", "z"] + (["phi1", "phi2"] if wheels_free else [])
    q = list(me.dynamicsymbols(" ".join(names)))
    qd = [qi.diff(t) for qi in q]
    n = len(q)
    al, be, ga, x, y, z = q[:6]
    prm = sp.symbols(" ".join(PARAM_NAMES), real=True)
    m_D, m_w1, m_w2, r, R, L, g, z_s = prm
    force = sp.symbols("F_x F_y F_z", real=True)
    moment = sp.symbols("M_x M_y M_z", real=True)

    nf = me.ReferenceFrame("N")
    d = me.ReferenceFrame("D")
    d.orient_body_fixed(nf, (al, be, ga), "zyx")
    if wheels_free:
        w1f, w2f = me.ReferenceFrame("W1"), me.ReferenceFrame("W2")
        w1f.orient_axis(d, d.x, q[6])
        w2f.orient_axis(d, d.x, q[7])
    else:
        w1f = w2f = d
    o = me.Point("O")
    o.set_vel(nf, 0)
    p = o.locatenew("P", x * nf.x + y * nf.y + z * nf.z)
    c1 = p.locatenew("C1", L / 2 * d.x)
    c2 = p.locatenew("C2", -L / 2 * d.x)
    for pt in (p, c1, c2):
        pt.set_vel(nf, pt.pos_from(o).dt(nf))

    i_axle = m_D * r**2 / 4 + m_D * L**2 / 12
    axle = me.RigidBody("axle", p, d, m_D, (me.inertia(d, m_D * r**2 / 2, i_axle, i_axle), p))
    wheel1 = me.RigidBody("wheel1", c1, w1f, m_w1,
                          (me.inertia(d, m_w1 * R**2 / 2, m_w1 * R**2 / 4, m_w1 * R**2 / 4), c1))
    wheel2 = me.RigidBody("wheel2", c2, w2f, m_w2,
                          (me.inertia(d, m_w2 * R**2 / 2, m_w2 * R**2 / 4, m_w2 * R**2 / 4), c2))
    kinetic = sp.expand(me.kinetic_energy(nf, axle, wheel1, wheel2))
    potential = g * (m_D * p.pos_from(o).dot(nf.z) + m_w1 * c1.pos_from(o).dot(nf.z)
                     + m_w2 * c2.pos_from(o).dot(nf.z))
    lagrangian = kinetic - potential     # expanded: LagrangesMethod is much faster on it
    loads = [(p, force[0] * nf.x + force[1] * nf.y + force[2] * nf.z),
             (d, moment[0] * d.x + moment[1] * d.y + moment[2] * d.z)]

    kz = d.x.dot(nf.z)                   # i_D . k_F = -sin(beta)
    h1 = z + L / 2 * kz - R * sp.sqrt(1 - kz**2) - z_s
    if mode == "sliding_w1":
        lm = me.LagrangesMethod(lagrangian, q, hol_coneqs=[h1], forcelist=loads, frame=nf)
    else:
        lm = me.LagrangesMethod(lagrangian, q, forcelist=loads, frame=nf)
    lm.form_lagranges_equations()

    # the project's speeds as functions of (q, qd), and their time derivatives
    w_d = d.ang_vel_in(nf)
    u_expr = sp.Matrix([w_d.dot(d.x), w_d.dot(d.y), w_d.dot(d.z), *qd[3:6],
                        w1f.ang_vel_in(nf).dot(d.x), w2f.ang_vel_in(nf).dot(d.x)])
    udot_expr = u_expr.diff(t)
    power = (sp.Matrix(force).dot(sp.Matrix(qd[3:6]))
             + sp.Matrix(moment).dot(sp.Matrix(u_expr[0:3])))
    energy = sp.Matrix([kinetic + potential])
    energy_rate = energy.diff(t)

    qs = sp.symbols(f"q0:{n}", real=True)
    qds = sp.symbols(f"qd0:{n}", real=True)
    qdds = sp.symbols(f"qdd0:{n}", real=True)
    rep = {}
    for qi, a, b, c in zip(q, qs, qds, qdds):
        rep[qi.diff(t, 2)] = c
        rep[qi.diff(t)] = b
        rep[qi] = a

    def num(expr, *args):
        return sp.lambdify(args, sp.Matrix(expr).xreplace(rep), modules="numpy", cse=True)

    model = {
        "n": n,
        "mass_full": num(lm.mass_matrix_full, qs, prm),
        "forcing_full": num(lm.forcing_full, qs, qds, prm, force, moment),
        "speeds": num(u_expr, qs, qds),
        "speed_rates": num(udot_expr, qs, qds, qdds),
        "rot": num(nf.dcm(d), qs),                     # ^N R^D: columns i_D, j_D, k_D in N
        "T": num([kinetic], qs, qds, prm),
        "V": num([potential], qs, prm),
        "energy_rate": num(energy_rate, qs, qds, qdds, prm),
        "power": num([power], qs, qds, force, moment),
        "h1": num([h1], qs, prm),
        "dh1": num(sp.Matrix([h1]).jacobian(q), qs, prm),
        "n_lam": len(lm.coneqs),
    }
    return model


def lagrange_solve(model, q, qd, prm, force, moment):
    """(qdd, lam) from mass_matrix_full x = forcing_full, x = (qd, qdd, lam)."""
    n = model["n"]
    pv = [prm[k] for k in PARAM_NAMES]
    mm = np.asarray(model["mass_full"](q, pv), float)
    ff = np.asarray(model["forcing_full"](q, qd, pv, force, moment), float).reshape(-1)
    x = np.linalg.solve(mm, ff)
    assert np.allclose(x[:n], qd, rtol=1e-13, atol=1e-13)
    return x[n:2 * n], x[2 * n:]


def check_power_balance(model, q, qd, qdd, prm, force, moment):
    """The Lagrange model's own consistency: d(T + V)/dt = power of force and moment."""
    pv = [prm[k] for k in PARAM_NAMES]
    e_rate = float(np.asarray(model["energy_rate"](q, qd, qdd, pv)).reshape(-1)[0])
    pw = float(np.asarray(model["power"](q, qd, force, moment)).reshape(-1)[0])
    t_val = float(np.asarray(model["T"](q, qd, pv)).reshape(-1)[0])
    scale = max(abs(pw), t_val * np.abs(qd).max(), 1.0)
    assert abs(e_rate - pw) <= 1e-10 * scale, (e_rate, pw)


# -- states ---------------------------------------------------------------------------------

def random_state(seed: int, mode: str):
    """A seeded random state: parameters (unequal wheel masses, gravity on), q, qd, loads."""
    rng = np.random.default_rng(1000 + seed)
    m_w1 = rng.uniform(0.5, 1.5)
    prm = dict(m_D=rng.uniform(4.0, 10.0), m_w1=m_w1, m_w2=m_w1 * rng.uniform(1.5, 3.0),
               r=rng.uniform(0.01, 0.04), R=rng.uniform(0.04, 0.10), L=rng.uniform(0.2, 0.5),
               g=9.81, z_s=rng.uniform(-0.5, 0.5))
    beta_range = (0.05, 1.3) if mode == "sliding_w1" else (-1.3, 1.3)  # sliding: W1 lower
    euler = [rng.uniform(-np.pi, np.pi), rng.uniform(*beta_range), rng.uniform(-np.pi, np.pi)]
    pos = list(rng.uniform(-1.0, 1.0, 3))
    q = euler + pos
    qd = list(rng.uniform(-3.0, 3.0, 3)) + list(rng.uniform(-2.0, 2.0, 3))
    if mode != "rigid":
        q += list(rng.uniform(-np.pi, np.pi, 2))
        qd += list(rng.uniform(-15.0, 15.0, 2))
    force = rng.uniform(-20.0, 20.0, 3)
    moment = rng.uniform(-2.0, 2.0, 3)
    return prm, np.array(q), np.array(qd), force, moment


# -- fixtures -------------------------------------------------------------------------------

@pytest.fixture(scope="session")
def dumbbell(build_dir):
    return handle.load("dumbbell", build_dir, rebuild=False)


@pytest.fixture(scope="session")
def free_model():
    return lagrange_model("free")


@pytest.fixture(scope="session")
def rigid_model():
    return lagrange_model("rigid")


@pytest.fixture(scope="session")
def sliding_model():
    return lagrange_model("sliding_w1")


def rotation(ev, model, q, prm):
    """^F R^D from sympy's direction cosine matrix, checked against rotation_euler."""
    rot = np.asarray(model["rot"](q), float)
    rot_gen = ev.call("rotation_euler", q[0:3], params=prm)[0]
    assert rel_err(rot_gen, rot) <= 1e-14
    return rot


# -- tests ----------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(N_STATES))
def test_free_rhs_matches_lagrange(dumbbell, free_model, seed):
    prm, q, qd, force, moment = random_state(seed, "free")
    qdd, lam = lagrange_solve(free_model, q, qd, prm, force, moment)
    assert lam.size == 0
    check_power_balance(free_model, q, qd, qdd, prm, force, moment)
    u = np.asarray(free_model["speeds"](q, qd), float).reshape(-1)
    u_dot_lag = np.asarray(free_model["speed_rates"](q, qd, qdd), float).reshape(-1)

    rot = rotation(dumbbell, free_model, q, prm)
    v_dot, u_dot = dumbbell.call("free_rhs", rot, u, force, moment, params=prm)[:2]
    assert rel_err(u_dot, u_dot_lag) <= TOL, (u_dot, u_dot_lag)
    assert rel_err(v_dot, u_dot_lag) <= TOL


@pytest.mark.parametrize("seed", range(N_STATES))
def test_rigid_rhs_matches_lagrange(dumbbell, rigid_model, seed):
    prm, q, qd, force, moment = random_state(seed, "rigid")
    qdd, _ = lagrange_solve(rigid_model, q, qd, prm, force, moment)
    check_power_balance(rigid_model, q, qd, qdd, prm, force, moment)
    u = np.asarray(rigid_model["speeds"](q, qd), float).reshape(-1)
    u_dot_lag = np.asarray(rigid_model["speed_rates"](q, qd, qdd), float).reshape(-1)
    assert u[6] == u[0] and u[7] == u[0]          # wheels fixed to the axle

    rot = rotation(dumbbell, rigid_model, q, prm)
    assert rel_err(dumbbell.call("rigid_speeds", rot, u[:6], params=prm)[0], u) <= 1e-15
    v_dot, u_dot = dumbbell.call("rigid_rhs", rot, u[:6], force, moment, params=prm)[:2]
    assert rel_err(u_dot, u_dot_lag) <= TOL, (u_dot, u_dot_lag)
    assert rel_err(v_dot, u_dot_lag[:6]) <= TOL


def sliding_state(model, seed):
    """A random state on the contact manifold h1 = 0 with qd in the null space of dh1/dq."""
    prm, q, qd, force, moment = random_state(seed, "sliding_w1")
    pv = [prm[k] for k in PARAM_NAMES]
    q[5] -= float(np.asarray(model["h1"](q, pv)).reshape(-1)[0])   # h1 is z + (terms without z)
    jac = np.asarray(model["dh1"](q, pv), float).reshape(-1)
    qd = qd - jac * (jac @ qd) / (jac @ jac)
    assert abs(float(np.asarray(model["h1"](q, pv)).reshape(-1)[0])) <= 1e-14
    assert abs(jac @ qd) <= 1e-13 * np.abs(qd).max()
    return prm, q, qd, force, moment


@pytest.mark.parametrize("seed", range(N_STATES))
def test_sliding_w1_rhs_matches_lagrange(dumbbell, sliding_model, seed):
    prm, q, qd, force, moment = sliding_state(sliding_model, seed)
    qdd, lam = lagrange_solve(sliding_model, q, qd, prm, force, moment)
    assert lam.shape == (1,)
    check_power_balance(sliding_model, q, qd, qdd, prm, force, moment)
    u = np.asarray(sliding_model["speeds"](q, qd), float).reshape(-1)
    u_dot_lag = np.asarray(sliding_model["speed_rates"](q, qd, qdd), float).reshape(-1)
    normal_lag = NORMAL_FORCE_SIGN * lam[0]

    rot = rotation(dumbbell, sliding_model, q, prm)
    v = u[[0, 1, 2, 3, 4, 6, 7]]
    # the generated velocity constraint gives the same dependent speed u6, and the
    # generated geometry puts this state on the contact manifold
    assert rel_err(dumbbell.call("sliding_w1_speeds", rot, v, params=prm)[0], u) <= 1e-13
    gap, _, resid = dumbbell.call("sliding_w1_constraints", rot, q[3:6], u, params=prm)
    assert np.abs(gap).max() <= 1e-14
    assert np.abs(resid).max() <= 1e-13 * np.abs(u).max()

    v_dot, u_dot, contact = dumbbell.call("sliding_w1_rhs", rot, v, force, moment, params=prm)
    assert rel_err(u_dot, u_dot_lag) <= TOL, (u_dot, u_dot_lag)
    assert rel_err(v_dot, u_dot_lag[[0, 1, 2, 3, 4, 6, 7]]) <= TOL
    # normal force on W1 = the Lagrange multiplier (fixed sign, see module docstring)
    assert abs(contact[0, 2] - normal_lag) <= TOL * abs(normal_lag), (contact[0, 2], lam[0])
    assert abs(contact[0, 2] + normal_lag) > 1e-3 * abs(normal_lag)   # the other sign fails
    # frictionless: no tangential force on W1; W2 is not in contact
    np.testing.assert_array_equal(contact[0, 0:2], 0.0)
    np.testing.assert_array_equal(contact[1], 0.0)


@pytest.mark.parametrize("mode", ["free", "rigid"])
@pytest.mark.parametrize("seed", range(N_STATES))
def test_energy_matches_lagrangian(dumbbell, mode, seed):
    """The generated energy (T, V) equals the kinetic and potential energy of the
    Lagrange model (the Lagrangian is T - V)."""
    model = lagrange_model(mode)
    prm, q, qd, _, _ = random_state(seed, mode)
    pv = [prm[k] for k in PARAM_NAMES]
    u = np.asarray(model["speeds"](q, qd), float).reshape(-1)
    rot = rotation(dumbbell, model, q, prm)
    t_gen, v_gen = dumbbell.call("energy", rot, q[3:6], u, params=prm)[:2]
    t_lag = float(np.asarray(model["T"](q, qd, pv)).reshape(-1)[0])
    v_lag = float(np.asarray(model["V"](q, pv)).reshape(-1)[0])
    assert abs(float(np.ravel(t_gen)[0]) - t_lag) <= 1e-12 * abs(t_lag)
    assert abs(float(np.ravel(v_gen)[0]) - v_lag) <= 1e-12 * max(abs(v_lag), prm["g"] * prm["m_D"])
