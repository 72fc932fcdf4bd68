"""The thesis' dumbbell (section 3.2) against the derivation, for derivations/ERRATA.md.

Each row evaluates a printed formula of section 3.2 (typed in, as printed, in
``derivations/dumbbell_printed.py``; the few printed forms that module does not
provide are typed in here and marked "as printed") and the committed generated model
``generated/dumbbell/dumbbell.spec.json`` (Kane's method, ``derivations/dumbbell.py``)
evaluated with numpy, at one stated point, and reports the residual: the largest
absolute difference of the printed quantity and the derived one, in the quantity's
units.  Where the derivation has no function for a quantity (a single wheel's inertia
torque, angular acceleration or reaction moment), the correct formula is written out
below, commented, and the row says so.

The stated point (``POINT``): m_D = 2 kg, m_w1 = m_w2 = 0.6 kg (m_w1 = 0.7, m_w2 = 0.5 kg
only in the rows about unequal wheel masses), r = 0.02 m, R = 0.1 m, L = 0.4 m,
g = 9.81 m/s^2; ZYX Euler angles (0.3, -0.4, 0.7) rad, or (0.3, 0, 0.7) rad where
both wheels touch the plane (which forces beta = 0); u = (0.5, -0.8, 1.1, 0.2, -0.3,
0.4, 2, 1.5); in rolling_both (u1, u7, u8) = (0.5, 2, 1.5), in rolling_w2
(u1, u2, u3, u7, u8) = (0.5, -0.8, 1.1, 2, 1.5); force F = (1, -2, 3) N in F
components at D*, moment M = (0.02, 0.2, -0.3) N m in D components.  Pointwise
formulas (wheel kinematics and torques, reaction forces) use the rates DU and the
reaction components FR below.

Conventions are those of the derivation (module docstring of derivations/dumbbell.py):
rot = ^F R^D, u1..u3 = w_D in D, u4..u6 = velocity of D* in F, u7, u8 = i_D components
of the wheels' absolute angular velocities; W1 at +L/2 i_D.  The thesis' reaction
components F_r1..F_r6 (3.89), (3.91) are the components of the plane's force on W1 and
W2 along i_W, j_W, k_W of (3.77) (one frame for both wheels, as (3.91) writes it).
"""
from __future__ import annotations

import functools

import numpy as np

from hapgen.derivations import dumbbell_printed as P
from hapgen.derivations.torus_printed import Comparison

PARAMS = {"m_D": 2.0, "m_w1": 0.6, "m_w2": 0.6, "r": 0.02, "R": 0.1, "L": 0.4, "g": 9.81}
PARAMS_UNEQUAL = dict(PARAMS, m_w1=0.7, m_w2=0.5)
EULER = np.array([0.3, -0.4, 0.7])          # rad, general orientation
EULER_FLAT = np.array([0.3, 0.0, 0.7])      # rad, both wheels on the plane (beta = 0)
U = np.array([0.5, -0.8, 1.1, 0.2, -0.3, 0.4, 2.0, 1.5])
V_ROLL = np.array([0.5, 2.0, 1.5])          # rolling_both: (u1, u7, u8)
V_ROLL_W2 = U[[0, 1, 2, 6, 7]]              # rolling_w2: (u1, u2, u3, u7, u8)
FORCE = np.array([1.0, -2.0, 3.0])          # N, F components, at D*
MOMENT = np.array([0.02, 0.2, -0.3])        # N m, D components, on the axle
DU = np.array([0.3, -0.2, 0.4, 0.1, 0.2, -0.3, 1.5, -1.0])   # rates for pointwise formulas
FR = np.array([0.4, -0.7, 5.0, -0.3, 0.6, 4.0])              # N, F_r1..F_r6 for (3.89)-(3.92)

PT = "m_D = 2, m_w1 = m_w2 = 0.6 kg, r = 0.02, R = 0.1, L = 0.4 m, g = 9.81"
PT_UNEQUAL = "m_D = 2, m_w1 = 0.7, m_w2 = 0.5 kg, r = 0.02, R = 0.1, L = 0.4 m, g = 9.81"
PT_E = "euler = (0.3, -0.4, 0.7) rad"
PT_FLAT = "euler = (0.3, 0, 0.7) rad"
PT_U = "u = (0.5, -0.8, 1.1, 0.2, -0.3, 0.4, 2, 1.5)"
PT_FM = "F = (1, -2, 3) N (F comps), M = (0.02, 0.2, -0.3) N m"
PT_DU = "du = (0.3, -0.2, 0.4, 0.1, 0.2, -0.3, 1.5, -1)"
PT_ROLL = "rolling_both, (u1, u7, u8) = (0.5, 2, 1.5)"
POINT = (f"{PT}; {PT_E} (both wheels down: {PT_FLAT}); {PT_U}; {PT_ROLL}; {PT_FM}")

_NEEDED = ("rotation_euler", "euler_rates", "euler_from_rotation", "rigid_rhs", "free_rhs",
           "free_mass_matrix", "rolling_w1_constraints", "rolling_w2_constraints",
           "rolling_w2_rhs", "rolling_w2_speeds", "rolling_both_rhs", "rolling_both_speeds",
           "energy", "momentum")


@functools.lru_cache(maxsize=1)
def _evaluator():
    """The committed spec (its hash checked), only the functions used here, with numpy."""
    from hapgen.derivations import committed
    from hapgen.derivations.spec import ModelSpec
    from hapgen.derivations.spec_evaluator import SympyEvaluator

    doc = committed.spec_document("dumbbell")
    # the derivation's expressions without the guards: these are the runtime's safety net,
    # and they refuse the limits the comparisons take (massless wheels, a zero-length axle)
    d = dict(doc, functions=[dict(f, guards=[]) for f in doc["functions"]
                             if f["name"] in _NEEDED])
    return SympyEvaluator(ModelSpec.from_dict(d))


def _call(name, *args, params=None):
    return _evaluator().call(name, *args, params=dict(params or PARAMS))


def _rot(euler):
    return _call("rotation_euler", euler)[0]


def _maxabs(x) -> float:
    return float(np.max(np.abs(np.asarray(x, dtype=float))))


def _solve_affine(residual, n=8):
    """x with residual(x) = 0 for a residual that is affine in x."""
    b = residual(np.zeros(n))
    a = np.stack([residual(e) - b for e in np.eye(n)], axis=1)
    return np.linalg.solve(a, -b)


# -- correct formulas the derivation has no function for --------------------------------

def wheel_angular_velocity(u, wheel):
    """D components of the absolute angular velocity of wheel k: (u_{6+k}, u2, u3) (3.46)."""
    return np.array([u[5 + wheel], u[1], u[2]])


def wheel_angular_acceleration(u, du, wheel):
    """CORRECT alpha^Wk in D components.  D rotates with w_D = (u1, u2, u3), so the
    derivative in F of w_Wk = (u_{6+k}, u2, u3)_D is the derivative of the D components
    plus the transport term w_D x w_Wk = (0, u3 (u_{6+k} - u1), u2 (u1 - u_{6+k}))."""
    w_d = np.asarray(u[0:3], dtype=float)
    return (np.array([du[5 + wheel], du[1], du[2]])
            + np.cross(w_d, wheel_angular_velocity(u, wheel)))


def wheel_inertia_torque(params, u, du, wheel):
    """CORRECT inertia torque of wheel k (Euler's equation of an axisymmetric body),
    D components: T = -(I alpha + w x I w), I = diag(I_1^W, I_2^W, I_2^W) of (3.62)-(3.63)
    (constant in D because the wheel is symmetric about i_D), w = w_Wk, alpha as above.
    Written out: T = -(I_1 du_s, I_2 du2 - I_2 u1 u3 + I_1 u_s u3,
    I_2 du3 + I_2 u1 u2 - I_1 u_s u2), u_s = u7 or u8."""
    k = P.inertias(params)
    inertia = np.diag([k[f"I1_W{wheel}"], k[f"I2_W{wheel}"], k[f"I2_W{wheel}"]])
    w = wheel_angular_velocity(u, wheel)
    return -(inertia @ wheel_angular_acceleration(u, du, wheel) + np.cross(w, inertia @ w))


def wheel_frame_derived(rot):
    """Rows i_W, j_W, k_W in F from derivations/dumbbell.py: i_D, e_fwd and the contact
    normal n = (k_F - (k_F . i_D) i_D)/|...| (directions(), horizontal_normal())."""
    import sympy as sp

    from hapgen.derivations import dumbbell

    rot_s = sp.Matrix(rot.tolist())
    _, e_fwd, _ = dumbbell.directions(rot_s)
    _, n_d = dumbbell.horizontal_normal(rot_s)
    rows = [rot[:, 0], np.array(e_fwd, dtype=float).ravel(),
            rot @ np.array(n_d, dtype=float).ravel()]
    return np.array(rows)


def wheel_contact_moment(params, rot, fr, wheel):
    """CORRECT moment about W_k* of the plane's force acting at the contact point
    -R k_W: (-R k_W) x (F_r1 i_W + F_r2 j_W + F_r3 k_W) (F_r4..F_r6 for W2), D components."""
    w = wheel_frame_derived(rot) @ rot          # rows i_W, j_W, k_W in D components
    f = fr[0:3] if wheel == 1 else fr[3:6]
    return np.cross(-params["R"] * w[2], w.T @ f)


def wheel_contact_force(params, rot, fr, wheel):
    """CORRECT F^Wk = F_r1 i_W + F_r2 j_W + F_r3 k_W - m_wk g k_F (F_r4..F_r6 for W2),
    D components."""
    w = wheel_frame_derived(rot)
    f = fr[0:3] if wheel == 1 else fr[3:6]
    m = params["m_w1"] if wheel == 1 else params["m_w2"]
    return rot.T @ (w.T @ f - m * params["g"] * np.array([0.0, 0.0, 1.0]))


def correct_free_residuals(params, euler, u, du, F, M, unequal_terms=True):
    """CORRECT (3.67)-(3.74) in the printed arrangement (left-hand sides), any wheel
    masses; F in F components.  Differences from the print:
    (3.68)/(3.69): the u1 u3 (u1 u2) coefficient is I^D + (m_w1 + m_w2)(L^2 + R^2)/4 and the
    wheel terms are + I_1^W1 u7 u3 + I_1^W2 u8 u3 (- ... u2 in (3.69)) -- from the correct
    wheel inertia torque above, not from (3.60)/(3.61); and, for m_w1 != m_w2, the terms
    -(m_w1 - m_w2)(L/2)(k_D . a^D* + g k_D . k_F) in (3.68) and
    +(m_w1 - m_w2)(L/2)(j_D . a^D* + g j_D . k_F) in (3.69);
    (3.70)-(3.72): + (m_w1 - m_w2)(L/2) e . (alpha_D x i_D + w_D x (w_D x i_D)), e = i_F, j_F,
    k_F, where that vector has the D components (-(u2^2 + u3^2), du3 + u1 u2, -du2 + u1 u3).
    unequal_terms=False drops every (m_w1 - m_w2) term (the print's structure, with its
    gyroscopic terms corrected)."""
    k = P.inertias(params)
    L, R, g = params["L"], params["R"], params["g"]
    m1, m2 = params["m_w1"], params["m_w2"]
    dm = (m1 - m2) if unequal_terms else 0.0
    rot = P.rotation(euler)
    k_f = rot[2]                                  # k_F in D components
    a_d = np.asarray(du[3:6], dtype=float)        # a^D*, F components
    u1, u2, u3, u7, u8 = u[0], u[1], u[2], u[6], u[7]
    coef = k["I_D"] + (m1 + m2) * (L**2 + R**2) / 4.0
    rel = np.array([-(u2**2 + u3**2), du[2] + u1 * u2, -du[1] + u1 * u3])
    e = np.zeros(8)
    e[0] = k["I1_D"] * du[0] - M[0]
    e[1] = (k["I2"] * du[1] - coef * u1 * u3 + k["I1_W1"] * u7 * u3 + k["I1_W2"] * u8 * u3
            - M[1] - dm * L / 2.0 * (rot[:, 2] @ a_d + g * k_f[2]))
    e[2] = (k["I2"] * du[2] + coef * u1 * u2 - k["I1_W1"] * u7 * u2 - k["I1_W2"] * u8 * u2
            - M[2] + dm * L / 2.0 * (rot[:, 1] @ a_d + g * k_f[1]))
    e[3:6] = k["m"] * a_d + dm * L / 2.0 * (rot @ rel) - F + np.array([0.0, 0.0, k["m"] * g])
    e[6] = k["I1_W1"] * du[6]
    e[7] = k["I1_W2"] * du[7]
    return e


def correct_contact_residuals(params, euler, u, du, F, M, fr, unequal_terms=True):
    """CORRECT (3.95)-(3.102): the correct free equations plus the reaction-force terms
    exactly as printed (those are right: they follow from (3.89)-(3.92, final form))."""
    zero = np.zeros(6)
    reaction = (P.contact_residuals(params, euler, u, du, F, M, fr)
                - P.contact_residuals(params, euler, u, du, F, M, zero))
    return correct_free_residuals(params, euler, u, du, F, M, unequal_terms) + reaction


def _gravity_terms(params, euler, correct):
    """The gravity terms of (3.96), (3.97): printed -(L/2)(m_w1 + m_w2) g c_beta c_gamma,
    +(L/2)(m_w1 + m_w2) g c_beta s_gamma; correct: m_w1 - m_w2 in place of m_w1 + m_w2."""
    sa, ca, sb, cb, sg, cg = P._sc(euler)
    m = params["m_w1"] - params["m_w2"] if correct else params["m_w1"] + params["m_w2"]
    t = params["L"] / 2.0 * m * params["g"] * cb
    e = np.zeros(8)
    e[1], e[2] = -t * cg, t * sg
    return e


def _gyro_terms(params, u, printed):
    """The velocity-product terms of (3.96), (3.97) (equal masses): printed
    -(I^D + (m_w1 + m_w2) L^2/4) u1 u3 + I_1^W1 u7 u3 + I_1^W2 u8 u3 (and the u2 mirror);
    correct: (L^2 + R^2)/4 in place of L^2/4."""
    k = P.inertias(params)
    L, R = params["L"], params["R"]
    mw = params["m_w1"] + params["m_w2"]
    coef = k["I_D"] + mw * (L**2 if printed else L**2 + R**2) / 4.0
    u1, u2, u3, u7, u8 = u[0], u[1], u[2], u[6], u[7]
    e = np.zeros(8)
    e[1] = -coef * u1 * u3 + k["I1_W1"] * u7 * u3 + k["I1_W2"] * u8 * u3
    e[2] = coef * u1 * u2 - k["I1_W1"] * u7 * u2 - k["I1_W2"] * u8 * u2
    return e


def correct_rolling_udot(params, euler, u1, F, M):
    """CORRECT (3.113) (both wheels rolling, beta = 0), any wheel masses:
    I_1^D du1 = M1 and
        [a + c4 + c5   c5 - c4    ] [du7]   [ (R/L) S + c3]
        [c5 - c4       b + c4 + c5] [du8] = [-(R/L) S + c3]
    with c3, c5 as printed, c4 = +I_2 R^2/L^2, S = c1 s_gamma + c2 c_gamma = -(M2 s_gamma +
    M3 c_gamma) (the velocity terms of c1, c2 cancel on the constraint), a = I_1^W1 +
    (m_w1 - m_w2) R^2/2, b = I_1^W2 - (m_w1 - m_w2) R^2/2.  For m_w1 = m_w2 the solution is
    c6 du7 = (R/L) S (I_1^W2 + 2 c5) + (I_1^W2 + 2 c4) c3,
    c6 du8 = -(R/L) S (I_1^W1 + 2 c5) + (I_1^W1 + 2 c4) c3,
    c6 = I_1^W1 I_1^W2 + (I_1^W1 + I_1^W2)(c4 + c5) + 4 c4 c5.  No velocity appears: a freely
    rolling axle keeps its wheel speeds (it runs on a circle)."""
    k = P.inertias(params)
    L, R = params["L"], params["R"]
    sa, ca, sb, cb, sg, cg = P._sc(euler)
    dm = params["m_w1"] - params["m_w2"]
    c3 = (-F[1] * ca + F[0] * sa) * R / 2.0
    c4 = k["I2"] * R**2 / L**2
    c5 = k["m"] * R**2 / 4.0
    s = -(M[1] * sg + M[2] * cg)
    a = np.array([[k["I1_W1"] + dm * R**2 / 2.0 + c4 + c5, c5 - c4],
                  [c5 - c4, k["I1_W2"] - dm * R**2 / 2.0 + c4 + c5]])
    du78 = np.linalg.solve(a, [R / L * s + c3, -R / L * s + c3])
    return np.array([M[0] / k["I1_D"], du78[0], du78[1]])


# -- printed forms dumbbell_printed does not provide (as printed) ------------------------

def printed_rolling_constraints(params, euler, u):
    """(3.105) and (3.107) as printed, stacked: (FR^D)^T (u4, u5, u6) - (R(c_gamma u2 -
    s_gamma u3), -R u7 c_gamma + L/2 u3, R u7 s_gamma - L/2 u2), and the same with u8 and
    -L/2 u3, +L/2 u2."""
    sa, ca, sb, cb, sg, cg = P._sc(euler)
    R, L = params["R"], params["L"]
    v = P.rotation(euler).T @ np.asarray(u[3:6], dtype=float)
    u2, u3, u7, u8 = u[1], u[2], u[6], u[7]
    first = R * (cg * u2 - sg * u3)
    return np.concatenate([v - [first, -R * u7 * cg + L / 2 * u3, R * u7 * sg - L / 2 * u2],
                           v - [first, -R * u8 * cg - L / 2 * u3, R * u8 * sg + L / 2 * u2]])


def printed_3110(params, euler, u):
    """(3.110) as printed: FR^D (u4, u5, u6) minus its printed right-hand side
    (0, -(R/2)(u7 + u8) c_gamma, (R/2)(u7 + u8) s_gamma)."""
    sa, ca, sb, cb, sg, cg = P._sc(euler)
    R = params["R"]
    rhs = np.array([0.0, -R / 2 * (u[6] + u[7]) * cg, R / 2 * (u[6] + u[7]) * sg])
    return P.rotation(euler) @ np.asarray(u[3:6], dtype=float) - rhs


# -- helpers on the derived model -------------------------------------------------------

def _fr_of(rot, contact_force):
    """F_r1..F_r6: components of the derived contact forces (F components, rows W1, W2)
    along i_W, j_W, k_W of the printed (3.77)."""
    w = P.wheel_frame(P.euler_from_rotation(rot))
    return np.concatenate([w @ contact_force[0], w @ contact_force[1]])


def _contact_states():
    """(mode, params, euler, u, du, F_r) of the derived model in rolling_w2 (general
    orientation, W2 the lower wheel) and rolling_both (beta = 0), for both mass sets."""
    out = []
    for mode, euler, v in (("rolling_w2", EULER, V_ROLL_W2), ("rolling_both", EULER_FLAT, V_ROLL)):
        for params in (PARAMS, PARAMS_UNEQUAL):
            rot = _rot(euler)
            u = _call(f"{mode}_speeds", rot, v, params=params)[0]
            _, du, cf = _call(f"{mode}_rhs", rot, v, FORCE, MOMENT, params=params)
            out.append((mode, params, euler, u, du, _fr_of(rot, cf)))
    return out


def _printed_internal_113(params, euler, u):
    """du1, du7, du8 solving the printed (3.95)-(3.102) with du2..du6 from the printed
    (3.109)/(3.112) (unknowns du1, du7, du8, F_r1 + F_r4, F_r2, F_r3, F_r5, F_r6)."""
    def residual(x):
        du1, du7, du8, fr14, fr2, fr3, fr5, fr6 = x
        d26 = P.rolling_speed_derivatives(params, euler, u, du7, du8)
        du = np.array([du1, *d26, du7, du8])
        fr = np.array([fr14, fr2, fr3, 0.0, fr5, fr6])
        return P.contact_residuals(params, euler, u, du, FORCE, MOMENT, fr)
    x = _solve_affine(residual)
    return x[[0, 1, 2]]


# -- comparisons ------------------------------------------------------------------------

def compare() -> list[Comparison]:
    out = []
    add = out.append
    rot = _rot(EULER)
    rot0 = _rot(EULER_FLAT)
    pt_e = PT_E

    # kinematics (3.6)-(3.21), (3.43)-(3.44)
    add(Comparison("(3.6)-(3.8)", True, "FR^D as printed in (3.8) and as the transposed "
                   "product of (3.6), against rotation_euler", pt_e,
                   max(_maxabs(P.rotation(EULER) - rot), _maxabs(P.rotation_product(EULER) - rot))))
    add(Comparison("(3.10)", True, "Euler angles of FR^D, against the stated angles and "
                   "euler_from_rotation (rad)", pt_e,
                   max(_maxabs(np.array(P.euler_from_rotation(rot)) - EULER),
                       _maxabs(np.array(P.euler_from_rotation(rot))
                               - _call("euler_from_rotation", rot)[0]))))
    rates = _call("euler_rates", EULER, U[:3])[0]
    add(Comparison("(3.14), (3.43)", True, "w_D from the derived Euler rates gives back "
                   "(u1, u2, u3) (rad/s)", f"{pt_e}, (u1, u2, u3) = (0.5, -0.8, 1.1) rad/s",
                   _maxabs(P.omega_from_euler_rates(EULER, rates) - U[:3])))
    add(Comparison("(3.44)", True, "Euler rates against euler_rates (rad/s)",
                   f"{pt_e}, (u1, u2, u3) = (0.5, -0.8, 1.1) rad/s",
                   _maxabs(P.euler_rates(EULER, U[:3]) - rates)))
    add(Comparison("(3.21)", True, "J_v rows 1-3 map (u4, u5, u6) to the D components "
                   "(FR^D)^T (u4, u5, u6) of V^D*", pt_e,
                   _maxabs(P.jacobian_Jv(EULER)[:3, 3:] - rot.T)))

    # inertias against the derived kinetic energy: 2T for unit rates
    def two_t(u, params):
        return 2.0 * float(_call("energy", rot, np.zeros(3), u, params=params)[0][0])
    k = P.inertias(PARAMS)
    spin, tilt = np.zeros(8), np.zeros(8)
    spin[[0, 6, 7]] = 1.0
    tilt[1] = 1.0
    add(Comparison("(3.27)-(3.28)", True, "I1, I2 of the rigid dumbbell = 2T for a unit spin "
                   "(u1 = u7 = u8 = 1) and a unit u2 (kg m^2)", PT,
                   max(abs(k["I1"] - two_t(spin, PARAMS)), abs(k["I2"] - two_t(tilt, PARAMS)))))
    axle_only = dict(PARAMS, m_w1=0.0, m_w2=0.0)
    gaps = [abs(k["I1_D"] - two_t(spin, axle_only)), abs(k["I2_D"] - two_t(tilt, axle_only))]
    for w in (1, 2):
        # one wheel alone, on an axle of zero length (no transfer term)
        solo = dict(PARAMS, m_D=0.0, m_w1=PARAMS["m_w1"] * (w == 1),
                    m_w2=PARAMS["m_w2"] * (w == 2), L=0.0)
        e_s = np.zeros(8)
        e_s[5 + w] = 1.0
        gaps += [abs(k[f"I1_W{w}"] - two_t(e_s, solo)), abs(k[f"I2_W{w}"] - two_t(tilt, solo))]
    add(Comparison("(3.59), (3.62)-(3.63)", True, "I_1^D, I_2^D, I_1^Wk, I_2^Wk = 2T of the "
                   "axle alone / of one wheel alone for unit rates (kg m^2)", PT, max(gaps)))

    # rigid dumbbell (3.37)-(3.42)
    v6 = U[:6]
    d_rigid = _call("rigid_rhs", rot, v6, FORCE, MOMENT)[1]
    add(Comparison("(3.37)-(3.42)", True, "rigid du1..du6 against rigid_rhs, F1..F3 taken as "
                   "F components (rad/s^2, m/s^2)", f"{PT}; {pt_e}; u1..u6 = (0.5, -0.8, 1.1, "
                   f"0.2, -0.3, 0.4); {PT_FM}",
                   _maxabs(P.rigid_udot(PARAMS, EULER, v6, FORCE, MOMENT) - d_rigid[:6])))
    d_rigid_d = _call("rigid_rhs", rot, v6, rot @ FORCE, MOMENT)[1]
    add(Comparison("(3.35), (3.40)-(3.42)", False, "(3.35) says F1..F3 are D components; "
                   "then (3.40)-(3.42) (using them as F components) miss FR^D: du4..du6 "
                   "printed vs rigid_rhs with force = FR^D F (m/s^2)",
                   f"{PT}; {pt_e}; (F1, F2, F3) = (1, -2, 3) N in D",
                   _maxabs((P.rigid_udot(PARAMS, EULER, v6, FORCE, MOMENT) - d_rigid_d[:6])[3:6])))
    d_rigid_u = _call("rigid_rhs", rot, v6, FORCE, MOMENT, params=PARAMS_UNEQUAL)[1]
    add(Comparison("(3.37)-(3.42), unequal wheel masses", False, "D* is not the mass centre; "
                   "rigid du1..du6 printed vs rigid_rhs (rad/s^2, m/s^2)",
                   f"{PT_UNEQUAL}; {pt_e}; u1..u6 as above; {PT_FM}",
                   _maxabs(P.rigid_udot(PARAMS_UNEQUAL, EULER, v6, FORCE, MOMENT)
                           - d_rigid_u[:6])))

    # free wheels: wheel kinematics and torques (3.48)-(3.49), (3.60)-(3.61)
    pt_w = f"{PT}; {PT_U}; {PT_DU}"
    add(Comparison("(3.48)-(3.49)", False, "alpha^W1, alpha^W2 lack the transport term "
                   "w_D x w_W (rad/s^2)", pt_w,
                   max(_maxabs(P.wheel_angular_acceleration_free(U, DU, w)
                               - wheel_angular_acceleration(U, DU, w)) for w in (1, 2))))
    add(Comparison("(3.60)-(3.61)", False, "T^W1, T^W2 against -(I alpha + w x I w) "
                   "(N m)", pt_w,
                   max(_maxabs(P.wheel_inertia_torque_free(PARAMS, U, DU, w)
                               - wheel_inertia_torque(PARAMS, U, DU, w)) for w in (1, 2))))

    # free wheels: the equations (3.67)-(3.74)
    d_free = _call("free_rhs", rot, U, FORCE, MOMENT)[1]
    p_free = P.free_udot(PARAMS, EULER, U, FORCE, MOMENT)
    pt_free = f"{PT}; {pt_e}; {PT_U}; {PT_FM}"
    add(Comparison("(3.67), (3.70)-(3.74)", True, "free du1, du4..du8 against free_rhs "
                   "(rad/s^2, m/s^2)", pt_free, _maxabs((p_free - d_free)[[0, 3, 4, 5, 6, 7]])))
    add(Comparison("(3.68)-(3.69)", False, "free du2, du3 against free_rhs: wheel "
                   "gyroscopic terms I^W u7 u3 etc. (rad/s^2)", pt_free,
                   _maxabs((p_free - d_free)[[1, 2]])))
    d_free_u = _call("free_rhs", rot, U, FORCE, MOMENT, params=PARAMS_UNEQUAL)[1]
    add(Comparison("(3.67)-(3.74), corrected", True, "the correct (3.67)-(3.74) "
                   "(correct_free_residuals) solved, against free_rhs (rad/s^2, m/s^2)",
                   f"{PT} and {PT_UNEQUAL}; {pt_e}; {PT_U}; {PT_FM}",
                   max(_maxabs(_solve_affine(lambda du, p=p: correct_free_residuals(
                       p, EULER, U, du, FORCE, MOMENT)) - d) for p, d in
                       ((PARAMS, d_free), (PARAMS_UNEQUAL, d_free_u)))))
    add(Comparison("(3.67)-(3.74), unequal wheel masses", False, "free du: the print (with "
                   "(3.68)-(3.69) corrected) lacks the (m_w1 - m_w2) L/2 couplings of "
                   "rotation and translation and the gravity moment (rad/s^2, m/s^2)",
                   f"{PT_UNEQUAL}; {pt_e}; {PT_U}; {PT_FM}",
                   _maxabs(_solve_affine(lambda du: correct_free_residuals(
                       PARAMS_UNEQUAL, EULER, U, du, FORCE, MOMENT, unequal_terms=False))
                       - d_free_u)))

    # wheel-centre kinematics (3.50)-(3.54)
    def centre_velocity(u, wheel):
        # the derived momentum of wheel k alone, with unit mass, is its centre's velocity
        solo = dict(PARAMS, m_D=0.0, m_w1=float(wheel == 1), m_w2=float(wheel == 2))
        return rot.T @ _call("momentum", rot, u, params=solo)[0]
    add(Comparison("(3.50)-(3.52)", True, "V^W1*, V^W2* (D components) against the derived "
                   "momentum of a unit-mass wheel (m/s)", f"L = 0.4 m; {pt_e}; {PT_U}",
                   max(_maxabs(P.wheel_centre_velocity(PARAMS, EULER, U, w)
                               - centre_velocity(U, w)) for w in (1, 2))))

    def centre_acceleration(wheel):
        # rigid-body kinematics: a^D* + alpha_D x rho + w_D x (w_D x rho), rho = +-L/2 i_D
        rho = (1.0 if wheel == 1 else -1.0) * PARAMS["L"] / 2.0 * np.array([1.0, 0.0, 0.0])
        w = U[0:3]
        return rot.T @ DU[3:6] + np.cross(DU[0:3], rho) + np.cross(w, np.cross(w, rho))
    add(Comparison("(3.53)-(3.54)", True, "a^W1*, a^W2* (D components) against a^D* + alpha "
                   "x rho + w x (w x rho) (m/s^2)", f"L = 0.4 m; {pt_e}; {PT_U}; {PT_DU}",
                   max(_maxabs(P.wheel_centre_acceleration(PARAMS, EULER, U, DU, w)
                               - centre_acceleration(w)) for w in (1, 2))))

    # contact kinematics (3.75)-(3.87)
    w_der = wheel_frame_derived(rot)
    add(Comparison("(3.75)-(3.78)", True, "i_W, j_W, k_W (F and D components) against i_D, "
                   "e_fwd and the contact normal n of the derivation", pt_e,
                   max(_maxabs(P.wheel_frame(EULER) - w_der),
                       _maxabs(P.wheel_frame_in_D(EULER) - w_der @ rot))))
    add(Comparison("(3.79)", False, "w^W1 printed with u1 i_D; (3.46) and (3.82) use u7 "
                   "(rad/s)", PT_U, _maxabs(U[0:3] - wheel_angular_velocity(U, 1))))
    add(Comparison("(3.81)", False, "alpha^W1 (contact case) against d/dt + w_D x w_W1 "
                   "(rad/s^2)", f"{PT_U}; {PT_DU}",
                   _maxabs(P.wheel_angular_acceleration_contact(U, DU, 1)
                           - wheel_angular_acceleration(U, DU, 1))))
    add(Comparison("(3.84)", False, "alpha^W2 (contact case) lacks -u1 in the transport "
                   "term (rad/s^2)", f"{PT_U}; {PT_DU}",
                   _maxabs(P.wheel_angular_acceleration_contact(U, DU, 2)
                           - wheel_angular_acceleration(U, DU, 2))))
    pos = np.zeros(3)
    add(Comparison("(3.82), (3.85)", True, "contact-point velocities (in F) against A u of "
                   "rolling_w1/_w2_constraints (m/s)", f"{PT}; {pt_e}; {PT_U}",
                   max(_maxabs(rot @ P.contact_point_velocity(PARAMS, EULER, U, w)
                               - _call(f"rolling_w{w}_constraints", rot, pos, U)[2])
                       for w in (1, 2))))
    add(Comparison("(3.86)-(3.87)", False, "T^W1, T^W2 (contact case) against -(I alpha + "
                   "w x I w) (N m)", pt_w,
                   max(_maxabs(P.wheel_inertia_torque_contact(PARAMS, U, DU, w)
                               - wheel_inertia_torque(PARAMS, U, DU, w)) for w in (1, 2))))
    pt_fr = f"{PT}; {pt_e}; (F_r1..F_r6) = (0.4, -0.7, 5, -0.3, 0.6, 4) N"
    add(Comparison("(3.89)-(3.91), (3.92) final form", True, "F^W1, F^W2 and M^W1, M^W2 "
                   "(D components) against the forces at -R k_W (N, N m)", pt_fr,
                   max(max(_maxabs(P.wheel_contact_force(PARAMS, EULER, FR, w)
                                   - wheel_contact_force(PARAMS, rot, FR, w)),
                           _maxabs(P.wheel_contact_moment(PARAMS, EULER, FR, w)
                                   - wheel_contact_moment(PARAMS, rot, FR, w))) for w in (1, 2))))
    add(Comparison("(3.92)", False, "middle form R(F_r4 i_W - F_r5 j_W) of M^W2 against "
                   "(-R k_W) x F (N m)", pt_fr,
                   _maxabs(P.wheel_contact_moment(PARAMS, EULER, FR, 2, form="middle")
                           - wheel_contact_moment(PARAMS, rot, FR, 2))))

    # the contact equations (3.95)-(3.102) at the derived accelerations and contact forces
    states = _contact_states()
    equal = [s for s in states if s[1] is PARAMS]
    pt_c = (f"{PT}; derived du and contact forces of rolling_w2 ({PT_E}, (u1, u2, u3, u7, u8) "
            f"= (0.5, -0.8, 1.1, 2, 1.5)) and {PT_ROLL} ({PT_FLAT}); {PT_FM}")
    pt_cu = pt_c.replace(PT, f"{PT} and {PT_UNEQUAL}")

    def printed_c(s):
        _, params, euler, u, du, fr = s
        return P.contact_residuals(params, euler, u, du, FORCE, MOMENT, fr)
    add(Comparison("(3.95), (3.98)-(3.102)", True, "printed residuals at the derived "
                   "solution (F1..F3 as F components) (N m, N)", pt_c,
                   max(_maxabs(printed_c(s)[[0, 3, 4, 5, 6, 7]]) for s in equal)))
    add(Comparison("(3.96)-(3.97), gravity term", False, "(m_w1 + m_w2) g c_beta c_gamma "
                   "(s_gamma) should be (m_w1 - m_w2): residual with the gyroscopic terms "
                   "corrected (N m)", pt_c,
                   max(_maxabs(printed_c(s) + _gyro_terms(s[1], s[3], False)
                               - _gyro_terms(s[1], s[3], True)) for s in equal)))
    add(Comparison("(3.96)-(3.97), gyroscopic terms", False, "u1 u3 (u1 u2) coefficient lacks "
                   "(m_w1 + m_w2) R^2/4: residual with the gravity term corrected (N m)", pt_c,
                   max(_maxabs(printed_c(s) + _gravity_terms(s[1], s[2], True)
                               - _gravity_terms(s[1], s[2], False)) for s in equal)))
    add(Comparison("(3.95)-(3.102), corrected", True, "correct_contact_residuals at the "
                   "derived solution (N m, N)", pt_cu,
                   max(_maxabs(correct_contact_residuals(params, euler, u, du, FORCE, MOMENT, fr))
                       for _, params, euler, u, du, fr in states)))
    unequal = [s for s in states if s[1] is PARAMS_UNEQUAL]
    add(Comparison("(3.95)-(3.102), unequal wheel masses", False, "with gyroscopic terms "
                   "corrected, the print lacks every (m_w1 - m_w2) L/2 term (N m, N)",
                   pt_c.replace(PT, PT_UNEQUAL),
                   max(_maxabs(correct_contact_residuals(params, euler, u, du, FORCE, MOMENT, fr,
                                                         unequal_terms=False))
                       for _, params, euler, u, du, fr in unequal)))

    # rolling without slip (3.104)-(3.113)
    u_roll = _call("rolling_both_speeds", rot0, V_ROLL)[0]
    _, du_roll, _ = _call("rolling_both_rhs", rot0, V_ROLL, FORCE, MOMENT)
    u_print = P.rolling_speeds(PARAMS, EULER_FLAT, *V_ROLL)
    pt_r = f"{PT}; {PT_FLAT}; {PT_ROLL}"
    add(Comparison("(3.104), (3.106)", True, "contact-point velocities (3.82)/(3.85) at the "
                   "derived rolling_both speeds (m/s)", pt_r,
                   max(_maxabs(P.contact_point_velocity(PARAMS, EULER_FLAT, u_roll, w))
                       for w in (1, 2))))
    add(Comparison("(3.105), (3.107)", False, "printed forms at the derived speeds: the L/2 "
                   "terms of W1 and W2 are swapped (m/s)", pt_r,
                   _maxabs(printed_rolling_constraints(PARAMS, EULER_FLAT, u_roll))))
    add(Comparison("(3.108)", False, "u2, u3 against rolling_both_speeds (rad/s)", pt_r,
                   _maxabs(u_print[1:3] - u_roll[1:3])))
    add(Comparison("(3.108), contact points", False, "contact-point velocities (3.82)/(3.85) "
                   "at the printed speeds (3.108)/(3.111), should be 0 (m/s)", pt_r,
                   max(_maxabs(P.contact_point_velocity(PARAMS, EULER_FLAT, u_print, w))
                       for w in (1, 2))))
    add(Comparison("(3.111)", True, "u4, u5, u6 against rolling_both_speeds (m/s)", pt_r,
                   _maxabs(u_print[3:6] - u_roll[3:6])))
    add(Comparison("(3.110)", False, "FR^D (u4, u5, u6) minus the printed right-hand side, "
                   "at the derived speeds; (FR^D)^T is meant (m/s)", pt_r,
                   _maxabs(printed_3110(PARAMS, EULER_FLAT, u_roll))))
    d26 = P.rolling_speed_derivatives(PARAMS, EULER_FLAT, u_roll, du_roll[6], du_roll[7])
    pt_rd = f"{pt_r}; {PT_FM}; du7, du8 of rolling_both_rhs"
    add(Comparison("(3.109)", False, "du2, du3 at the derived du7, du8, against "
                   "rolling_both_rhs (rad/s^2)", pt_rd, _maxabs(d26[0:2] - du_roll[1:3])))
    add(Comparison("(3.112)", False, "du4, du5, du6 at the derived du7, du8, against "
                   "rolling_both_rhs (m/s^2)", pt_rd, _maxabs(d26[2:5] - du_roll[3:6])))
    p113 = P.rolling_udot(PARAMS, EULER_FLAT, u_print, FORCE, MOMENT)
    d113 = du_roll[[0, 6, 7]]
    pt_113 = f"{pt_r}; {PT_FM}"
    add(Comparison("(3.113)", False, "du1, du7, du8 (at the printed speeds) against "
                   "rolling_both_rhs (rad/s^2)", pt_113, _maxabs(p113 - d113)))
    add(Comparison("(3.113), internal", False, "printed du1, du7, du8 against the solution of "
                   "the printed (3.95)-(3.102) with (3.109)/(3.112) (rad/s^2)", pt_113,
                   _maxabs(p113 - _printed_internal_113(PARAMS, EULER_FLAT, u_print))))
    d113_u = _call("rolling_both_rhs", rot0, V_ROLL, FORCE, MOMENT,
                   params=PARAMS_UNEQUAL)[1][[0, 6, 7]]
    add(Comparison("(3.113), corrected", True, "correct_rolling_udot against rolling_both_rhs "
                   "(rad/s^2)", f"{PT} and {PT_UNEQUAL}; {PT_FLAT}; {PT_ROLL}; {PT_FM}",
                   max(_maxabs(correct_rolling_udot(PARAMS, EULER_FLAT, V_ROLL[0], FORCE, MOMENT)
                               - d113),
                       _maxabs(correct_rolling_udot(PARAMS_UNEQUAL, EULER_FLAT, V_ROLL[0], FORCE,
                                                    MOMENT) - d113_u))))

    # power balance of the rolling model: dT/dt = F . v_D* + M . w_D (gravity and the
    # rolling contact forces do no work; T is the derived kinetic energy, whose mass
    # matrix M8 is constant here, so dT/dt = u^T M8 du)
    m8 = _call("free_mass_matrix", rot0)[0]

    def power_gap(u, du):
        return float(u @ m8 @ du - FORCE @ u[3:6] - MOMENT @ u[0:3])
    du_print = np.concatenate([[p113[0]], P.rolling_speed_derivatives(
        PARAMS, EULER_FLAT, u_print, p113[1], p113[2]), p113[1:]])
    add(Comparison("(3.104)-(3.113), power balance", False, "printed rolling model: dT/dt - "
                   "F.v - M.w along (3.108)-(3.113) (W)", pt_113,
                   abs(power_gap(u_print, du_print))))
    add(Comparison("(3.107) remark, derivation", True, "rolling_both: dT/dt - F.v - M.w of the "
                   "derived model (W)", pt_113, abs(power_gap(u_roll, du_roll))))

    # an agreement is round-off: ERRATA.md records its bound, not its digits
    for r in out:
        if r.agrees and r.bound is None:
            r.bound = "<= 1e-14" if r.residual <= 1e-14 else "<= 1e-12"
    return out


def format_table(rows: list[Comparison]) -> str:
    from hapgen.derivations.torus_printed import format_table as fmt
    return fmt(rows)
