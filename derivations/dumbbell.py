"""The dumbbell of thesis section 3.2 by Kane's method, in every constraint mode.

The system: a rigid cylindrical axle D (mass m_D, radius r, length L) with two thin
sharp-edged wheels W1, W2 (masses m_w1, m_w2, radius R) at its ends, p + L/2 i_D and
p - L/2 i_D; the wheels turn on the axle about i_D.  The applied loads are a force at the
axle centre D* (F components) and a moment on the axle (D components) -- the user's hand --
and gravity -g k_F on every body.  A plane z_F = z_s may carry the wheels.

Coordinates and speeds (the thesis' generalized speeds, 3.13, 3.18, 3.45):

* the orientation of D is the rotation matrix ``rot`` = ^F R^D (3.7)-(3.8); the thesis'
  ZYX Euler angles (3.44, singular at cos(beta) = 0) and a unit quaternion (singularity
  free) are two ways to carry it, with functions for both;
* p: position of D* in F; wheel angles phi_k relative to the axle, d phi_k/dt = u_{6+k} - u1
  (the thesis integrates u7, u8 themselves, 3.113ff, which is not an angle of the system);
* u1..u3: angular velocity of D in D;  u4..u6: velocity of D* in F;
  u7, u8: i_D components of the absolute angular velocities of W1, W2 (3.46)-(3.47).

Modes.  Each is a model of its own, with the degrees of freedom it really has; its
independent speeds are listed in ``MODES`` and the full u is ``C(rot) speeds``.

================  ====  =========================================================
rigid              6    wheels fixed to the axle: u7 = u8 = u1 (3.37)-(3.42)
free               8    wheels free to spin (3.67)-(3.74)
locked             6    wheels that do not spin: u7 = u8 = 0 (remark after 3.74); in free
                        flight this is an invariant set of ``free`` (u7, u8 stay constant)
sliding_w1/_w2     7    one wheel touches the plane, frictionless (normal force only)
sliding_both       6    both wheels touch, frictionless.  Equal radii force the axle
                        horizontal and p_z = z_s + R; the speeds are u1, the yaw rate
                        w_z = k_F . w_D, u4, u5, u7, u8
rolling_w1/_w2     5    one wheel rolls without slip (its material contact point is at
                        rest): speeds u1, u2, u3, u7, u8
rolling_both       3    both roll without slip (3.104)-(3.113): speeds u1, u7, u8
================  ====  =========================================================

Geometry of a contact.  The contact point of wheel k is the lowest point of its rim,
c_k = W_k - R n with n = (k_F - (k_F . i_D) i_D)/|...|, i.e. in D components
n = (0, r32, r33)/s with s = sqrt(r32^2 + r33^2) = |cos(beta)| (3.76); its height is
h_k = p_z +- (L/2) r31 - R s - z_s.  n is undefined when the axle is vertical (s = 0): the
whole rim then touches; contact modes return AXLE_VERTICAL there.  The velocity of the
wheel's material point at c_k, v_k = v_W + w_W x (-R n), has vertical component dh_k/dt (so
the contact constraints are holonomic); rolling also makes its two horizontal components
zero (non-holonomic).  With both wheels rolling, the two lateral conditions (along the
horizontal projection e_lat of i_D) are one and the same equation -- points of a rigid
axle have equal velocity components along it -- so only the sum of the lateral contact
forces is determined; we report it split equally (the minimum-norm split).

Contact forces.  Kane's equations in the independent speeds contain no constraint force.
The forces follow from the full equations M8 du/dt - f8 = A^T lam, where the rows of A are
the partial velocities of the contact points along the force directions (so A^T lam is
the generalized force of lam), as lam = (A A^T)^-1 A (M8 du/dt - f8).

Impact law (``<mode>_project``): perfectly plastic, sticking for rolling.  The speeds after
are the M8-orthogonal projection of the speeds before onto the mode's velocity space,
speeds+ = (C^T M8 C)^-1 C^T M8 u-, the velocities that minimise the kinetic energy of
u- - u+ (Gauss); the kinetic energy lost is (u- - u+)^T M8 (u- - u+)/2 >= 0.

Units: SI; angles in radians.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from hapgen.derivations.graph import Graph
from hapgen.derivations.kane import Body, TimeDerivative, Vec, kane, kinetic_energy
from hapgen.derivations.spec import (INPUT_NOT_FINITE, Argument, FunctionSpec, Guard, ModelSpec, Output, Param,
                   finite_guard, guard_parameters, range_guard, result_guard)

NAME = "dumbbell"
SOURCE = "Zafer (2000), section 3.2, (3.6)-(3.113); Kane & Levinson (1985)"

PARAMS = [
    Param("m_D", "kg", "mass of the axle (a solid cylinder); > 0", 8.0),
    Param("m_w1", "kg", "mass of wheel W1 (a thin disc at p + L/2 i_D); > 0", 1.0),
    Param("m_w2", "kg", "mass of wheel W2 (a thin disc at p - L/2 i_D); > 0", 1.0),
    Param("r", "m", "radius of the axle; > 0", 0.02),
    Param("R", "m", "radius of the wheels; > 0", 0.06),
    Param("L", "m", "length of the axle, from wheel to wheel; > 0", 0.30),
    Param("g", "m/s^2", "gravitational acceleration along -z of F (0 turns gravity off, as "
          "in the experiments of 7.1)", 9.81),
    Param("z_s", "m", "height of the plane z_F = z_s; the dumbbell is above it", 0.21),
    Param("eps", "1", "singularity threshold: |cos(beta)| (Euler kinematics) and the "
          "horizontal part of the wheel plane normal (contact modes) must exceed it", 1e-9),
    Param("rot_tol", "1", "largest accepted sum of squares of rot^T rot - I (an input that is "
          "not a rotation matrix is refused)", 1e-8),
]
m_D, m_w1, m_w2, r, R, L, g, z_s, eps, rot_tol = (p.symbol for p in PARAMS)

ROT = Argument("rot", (3, 3), "1", "^F R^D, orientation of the axle frame D: columns "
               "i_D, j_D, k_D in F (3.7)-(3.8)", kind="rotation")
POS = Argument("pos", (3,), "m", "position of the axle centre D* in F (3.16)")
U = Argument("u", (8,), "rad/s (u1-u3, u7, u8), m/s (u4-u6)", "generalized speeds: w_D in D "
             "(3.13); velocity of D* in F (3.18); i_D components of the wheels' absolute "
             "angular velocities (3.45)")
FORCE = Argument("force", (3,), "N", "force on the axle at D*, F components (gravity is "
                 "added by the model)")
MOMENT = Argument("moment", (3,), "N m", "moment on the axle, D components")
EULER = Argument("euler", (3,), "rad", "ZYX Euler angles [alpha, beta, gamma] (3.6)")
OMEGA = Argument("omega", (3,), "rad/s", "angular velocity of D in D, [u1, u2, u3]")
QUAT = Argument("quat", (4,), "1", "quaternion [w, x, y, z] of ^F R^D (any non-zero "
                "length; the rotation is that of quat/|quat|)")

E1 = sp.Matrix([1, 0, 0])
K_F = sp.Matrix([0, 0, 1])

# status codes
G_NOT_FINITE, G_ROT, G_PIVOT, G_AXLE_VERTICAL, G_COS_BETA, G_QUAT, G_PARAM = 1, 2, 4, 5, 6, 7, 10
G_EULER_NOT_UNIQUE = 8     # its own code: a status code has one message model-wide
G_ROT_REFLECTION, G_PARAMS_NOT_FINITE, G_ROT_TOL, G_RESULT = 3, 9, 16, 17

# Sizes (see ``guard_parameters`` in spec.py): inputs and parameters below SIZE (root sum of
# squares), masses and lengths within [POSITIVE_MIN, POSITIVE_MAX], so that the polynomial
# functions (mass matrices, forcing, energy, ...: products of a handful of such factors and
# of 1/s, s >= S_MIN) cannot overflow; the functions that solve with a computed
# factorisation (rhs, project) also check their result (RESULT_NOT_FINITE).
SIZE = 1e30
POSITIVE_MIN, POSITIVE_MAX = 1e-9, 1e9
S_MIN = 1e-30


@dataclass(frozen=True)
class Mode:
    name: str
    doc: str
    equations: str
    speeds: tuple[str, ...]       # meaning of each independent speed
    contacts: tuple[int, ...]     # wheels touching the plane
    rolling: bool = False


MODES = {m.name: m for m in [
    Mode("rigid", "wheels fixed to the axle (u7 = u8 = u1)", "(3.37)-(3.42)",
         ("u1", "u2", "u3", "u4", "u5", "u6"), ()),
    Mode("free", "wheels free to spin on the axle", "(3.67)-(3.74)",
         ("u1", "u2", "u3", "u4", "u5", "u6", "u7", "u8"), ()),
    Mode("locked", "wheels that do not spin (u7 = u8 = 0)", "(3.74) remark",
         ("u1", "u2", "u3", "u4", "u5", "u6"), ()),
    Mode("sliding_w1", "wheel W1 on the plane, frictionless", "(3.75)-(3.103)",
         ("u1", "u2", "u3", "u4", "u5", "u7", "u8"), (1,)),
    Mode("sliding_w2", "wheel W2 on the plane, frictionless", "(3.75)-(3.103)",
         ("u1", "u2", "u3", "u4", "u5", "u7", "u8"), (2,)),
    Mode("sliding_both", "both wheels on the plane, frictionless (axle horizontal)",
         "(3.75)-(3.103)", ("u1", "w_z", "u4", "u5", "u7", "u8"), (1, 2)),
    Mode("rolling_w1", "wheel W1 rolls on the plane without slip", "(3.104)-(3.105)",
         ("u1", "u2", "u3", "u7", "u8"), (1,), rolling=True),
    Mode("rolling_w2", "wheel W2 rolls on the plane without slip", "(3.106)-(3.107)",
         ("u1", "u2", "u3", "u7", "u8"), (2,), rolling=True),
    Mode("rolling_both", "both wheels roll on the plane without slip", "(3.104)-(3.113)",
         ("u1", "u7", "u8"), (1, 2), rolling=True),
]}

SPEED_DOC = {"u1": "w_D . i_D (rad/s)", "u2": "w_D . j_D (rad/s)", "u3": "w_D . k_D (rad/s)",
             "u4": "velocity of D* along x_F (m/s)", "u5": "velocity of D* along y_F (m/s)",
             "u6": "velocity of D* along z_F (m/s)", "u7": "spin of W1 about i_D (rad/s)",
             "u8": "spin of W2 about i_D (rad/s)", "w_z": "yaw rate k_F . w_D (rad/s)"}


# -- geometry ------------------------------------------------------------------------

def side(k: int) -> int:
    return 1 if k == 1 else -1


def horizontal_normal(rot):
    """s = |k_F - (k_F . i_D) i_D| = sqrt(r32^2 + r33^2) and n in D components."""
    s = sp.sqrt(rot[2, 1] ** 2 + rot[2, 2] ** 2)
    return s, sp.Matrix([0, rot[2, 1], rot[2, 2]]) / s


def contact_height(rot, p, k: int):
    """Height of the lowest point of wheel k's rim above the plane (m)."""
    s, _ = horizontal_normal(rot)
    return p[2] + side(k) * L / 2 * rot[2, 0] - R * s - z_s


def contact_point_velocity(rot, u, k: int) -> sp.Matrix:
    """Velocity (F components) of the material point of wheel k at its contact point."""
    _, n = horizontal_normal(rot)
    w_d = sp.Matrix(u[0:3])
    w_k = sp.Matrix([u[5 + k], u[1], u[2]])
    rel = w_d.cross(side(k) * L / 2 * E1) + w_k.cross(-R * n)
    return sp.Matrix(u[3:6]) + rot * rel


def directions(rot):
    """Unit contact-force directions in F: normal k_F, forward e_fwd, lateral e_lat."""
    s, _ = horizontal_normal(rot)
    e_fwd = rot * sp.Matrix([0, rot[2, 2], -rot[2, 1]]) / s
    e_lat = sp.Matrix([rot[0, 0], rot[1, 0], 0]) / s
    return K_F, e_fwd, e_lat


def constraint_rows(mode: Mode, rot):
    """The mode's contact-force directions as rows: each a list of (wheel, direction,
    weight); the velocity constraint of a row is sum weight * direction . v_wheel = 0."""
    n_dir, e_fwd, e_lat = directions(rot)
    rows = []
    for k in mode.contacts:
        rows.append([(k, n_dir, 1)])
    if mode.rolling and len(mode.contacts) == 1:
        k = mode.contacts[0]
        rows += [[(k, sp.Matrix([1, 0, 0]), 1)], [(k, sp.Matrix([0, 1, 0]), 1)]]
        rows = [rows[1], rows[2], rows[0]]      # x, y, z of the contact point
    elif mode.rolling:
        rows += [[(1, e_fwd, 1)], [(2, e_fwd, 1)],
                 [(1, e_lat, sp.Rational(1, 2)), (2, e_lat, sp.Rational(1, 2))]]
    return rows


def constraint_matrix(mode: Mode, rot, u) -> sp.Matrix:
    """A (rows x 8): the velocity constraints A u = 0 of the mode's contacts."""
    vel = {k: contact_point_velocity(rot, u, k) for k in (1, 2)}
    exprs = [sum((w * d.dot(vel[k]) for k, d, w in row), sp.S.Zero)
             for row in constraint_rows(mode, rot)]
    return sp.Matrix(exprs).jacobian(sp.Matrix(u)) if exprs else sp.zeros(0, 8)


def full_speeds(mode: Mode, rot, v) -> sp.Matrix:
    """u = C(rot) v: the eight speeds in terms of the mode's independent speeds v,
    solved from the mode's constraints (checked: A C = 0 on the contact manifold)."""
    return mode_velocity(mode, rot, v)[0]


def mode_velocity(mode: Mode, rot, v):
    """(u, v_p): u = C(rot) v, and the velocity of D* as a Vec when the mode gives it in
    D components (rolling), else None."""
    s, _ = horizontal_normal(rot)
    name = mode.name
    if name == "free":
        return sp.Matrix(v), None
    if name == "rigid":
        return sp.Matrix(list(v) + [v[0], v[0]]), None
    if name == "locked":
        return sp.Matrix(list(v) + [0, 0]), None
    if name.startswith("sliding_w"):
        k = mode.contacts[0]
        u = sp.Matrix(list(v[:5]) + [sp.Symbol("_u6")] + list(v[5:]))
        vz = contact_point_velocity(rot, u, k)[2]          # = u6 + (terms in w_D)
        return u.subs(u[5], -vz.subs(u[5], 0)), None
    if name.startswith("rolling_w"):
        k = mode.contacts[0]
        u1, u2, u3, u7, u8 = v
        _, n = horizontal_normal(rot)
        w_d = sp.Matrix([u1, u2, u3])
        w_k = sp.Matrix([u7 if k == 1 else u8, u2, u3])
        v_d = -(w_d.cross(side(k) * L / 2 * E1) + w_k.cross(-R * n))  # v_D* in D: v_k = 0
        v_f = rot * v_d
        return sp.Matrix([u1, u2, u3, v_f[0], v_f[1], v_f[2], u7, u8]), Vec.in_d(v_d)
    if name == "sliding_both":
        u1, w_z, u4, u5, u7, u8 = v
        return sp.Matrix([u1, w_z * rot[2, 1] / s**2, w_z * rot[2, 2] / s**2, u4, u5, 0, u7, u8]), None
    if name == "rolling_both":
        u1, u7, u8 = v
        w_z = -R * s * (u7 - u8) / L
        v_d = -R / 2 * (u7 + u8) * sp.Matrix([0, rot[2, 2], -rot[2, 1]]) / s
        v_f = rot * v_d
        return sp.Matrix([u1, w_z * rot[2, 1] / s**2, w_z * rot[2, 2] / s**2,
                          v_f[0], v_f[1], v_f[2], u7, u8]), Vec.in_d(v_d)
    raise KeyError(name)


# -- bodies and Kane's equations ------------------------------------------------------

def inertias():
    """Central inertias in D axes: axle (3.59) and thin wheels (3.62)-(3.63)."""
    axle = sp.diag(m_D * r**2 / 2, m_D * r**2 / 4 + m_D * L**2 / 12, m_D * r**2 / 4 + m_D * L**2 / 12)
    wheel = [sp.diag(m * R**2 / 2, m * R**2 / 4, m * R**2 / 4) for m in (m_w1, m_w2)]
    return axle, wheel


def bodies(rot, u, force, moment, v_p: Vec | None = None) -> list[Body]:
    """The axle and the two wheels with velocities in the eight speeds u (``v_p``, the
    velocity of D*, defaults to u4..u6 in F; a mode may give it in D components)."""
    axle_i, wheel_i = inertias()
    w_d = sp.Matrix(u[0:3])
    v_p = Vec.in_f(u[3:6]) if v_p is None else v_p
    out = [Body("axle", m_D, axle_i, v_p, w_d, Vec.in_f(sp.Matrix(force) - m_D * g * K_F),
                sp.Matrix(moment))]
    for k, m in ((1, m_w1), (2, m_w2)):
        v = v_p + Vec.in_d(w_d.cross(side(k) * L / 2 * E1))
        w = sp.Matrix([u[5 + k], u[1], u[2]])
        out.append(Body(f"wheel{k}", m, wheel_i[k - 1], v, w, Vec.in_f(-m * g * K_F),
                        sp.zeros(3, 1)))
    return out


def potential_energy(rot, p):
    return g * (m_D * p[2] + sum(m * (p[2] + side(k) * L / 2 * rot[2, 0])
                                 for k, m in ((1, m_w1), (2, m_w2))))


@dataclass
class ModeEquations:
    mode: Mode
    v: list                 # independent speeds (symbols)
    v_dot: list             # their rates (symbols)
    u_of_v: sp.Matrix       # u = C v
    mass_matrix: sp.Matrix  # Kane: M dv/dt = f
    forcing: sp.Matrix
    dt: TimeDerivative


def mode_equations(mode: Mode, rot, force, moment) -> ModeEquations:
    n = len(mode.speeds)
    v = list(sp.symbols(f"v_0:{n}", real=True))
    v_dot = list(sp.symbols(f"vdot_0:{n}", real=True))
    u_of_v, v_p = mode_velocity(mode, rot, v)
    u_of_v = u_of_v.applyfunc(sp.expand)
    dt = TimeDerivative(rot, sp.Matrix(u_of_v[0:3]), dict(zip(v, v_dot)))
    mass, forcing = kane(bodies(rot, u_of_v, force, moment, v_p), v, v_dot, dt)
    return ModeEquations(mode, v, v_dot, u_of_v, mass.applyfunc(_tidy),
                         forcing.applyfunc(_tidy), dt)


def _tidy(e):
    """The smaller of e and its cancelled form (the constraint maps bring ratios like
    (r32^2 + r33^2)/(r32^2 + r33^2) that cancel)."""
    c = sp.factor_terms(sp.cancel(e))
    return c if sp.count_ops(c) < sp.count_ops(e) else e


# -- the spec --------------------------------------------------------------------------

_INPUT_MESSAGE = (f"an input is NaN or infinite or too large: rot, pos, u, v, force, moment, "
                  f"euler, omega and quat must be finite, with sqrt of the sum of squares of a "
                  f"function's inputs below {SIZE:g}")


def _not_finite_guard(*args) -> Guard:
    """INPUT_NOT_FINITE: fails for a NaN or Inf (or a root sum of squares >= SIZE) among the
    arguments' symbols.  The parameters have their own guards (``guard_parameters``)."""
    return finite_guard([s for a in args for s in a.symbols], G_NOT_FINITE, _INPUT_MESSAGE,
                        INPUT_NOT_FINITE, SIZE)


def _rot_guard(rot) -> list[Guard]:
    """rot^T rot = I within rot_tol, and det rot > 0: a reflection (det -1) also has
    rot^T rot = I.  With rot_tol < 1 the determinant of an accepted matrix is near +1 or
    -1, never near 0, so its sign is decided robustly."""
    dev = rot.T * rot - sp.eye(3)
    return [Guard("ROT_NOT_ORTHONORMAL", G_ROT, rot_tol - sum(e**2 for e in dev),
                  "rot is not a rotation matrix (sum of squares of rot^T rot - I above rot_tol)"),
            Guard("ROT_IS_A_REFLECTION", G_ROT_REFLECTION, rot.det(method="berkowitz"),
                  "rot is a reflection, not a rotation matrix: det rot must be +1 (it is < 0)")]


_POSITIVE = (("m_D", "AXLE_MASS"), ("m_w1", "WHEEL1_MASS"), ("m_w2", "WHEEL2_MASS"),
             ("r", "AXLE_RADIUS"), ("R", "WHEEL_RADIUS"), ("L", "AXLE_LENGTH"))


def _param_guards() -> list[Guard]:
    """The model's parameter domain (applied to every function that reads the parameter,
    by ``guard_parameters``): masses and lengths in (POSITIVE_MIN, POSITIVE_MAX),
    0 < rot_tol < 1."""
    units = {p.name: p.unit for p in PARAMS}
    out = [range_guard(sp.Symbol(name, real=True), POSITIVE_MIN, POSITIVE_MAX, G_PARAM + i,
                       f"{what}_OUT_OF_RANGE",
                       f"parameter {name} ({units[name]}) must satisfy {POSITIVE_MIN:g} < "
                       f"{name} < {POSITIVE_MAX:g}")
           for i, (name, what) in enumerate(_POSITIVE)]
    out.append(range_guard(rot_tol, 0.0, 1.0, G_ROT_TOL, "ROT_TOL_OUT_OF_RANGE",
                           "parameter rot_tol (1) must satisfy 0 < rot_tol < 1"))
    return out


def _axle_guard(rot) -> Guard:
    """s^2 > eps^2 + S_MIN^2: also with eps = 0, s^2 is never an underflowed square."""
    return Guard("AXLE_VERTICAL", G_AXLE_VERTICAL,
                 rot[2, 1]**2 + rot[2, 2]**2 - eps**2 - sp.Float(S_MIN**2),
                 f"the axle is vertical (within eps, or {S_MIN:g}): the lowest point of a "
                 "wheel is not unique")


def _result_guard(outputs) -> Guard:
    return result_guard(outputs, G_RESULT,
                        "the result is not finite in double precision (an output would "
                        f"exceed {SIZE:g}): masses, lengths and inputs too far apart in scale",
                        SIZE)


def _pivot_guard(pivots, what) -> Guard:
    return Guard("MASS_MATRIX_NOT_POSITIVE", G_PIVOT, sp.Min(*pivots),
                 f"the {what} is not positive definite at this input")


def _speed_args(mode: Mode) -> Argument:
    docs = ", ".join(f"{s} = {SPEED_DOC[s]}" for s in mode.speeds)
    return Argument("v", (len(mode.speeds),), "rad/s, m/s",
                    f"independent speeds of mode {mode.name}: {docs}")


def _mode_functions(mode: Mode, rot_s, free: ModeEquations) -> list[FunctionSpec]:
    """mass_matrix, forcing, speeds, rhs, accel, project and (contacts) constraints of a
    mode."""
    v_arg = _speed_args(mode)
    n = len(mode.speeds)
    eq = mode_equations(mode, rot_s, FORCE.symbols, MOMENT.symbols)
    sub_v = dict(zip(eq.v, v_arg.symbols))
    mass = eq.mass_matrix.xreplace(sub_v)
    forcing = eq.forcing.xreplace(sub_v)
    u_of_v = eq.u_of_v.xreplace(sub_v)
    name = mode.name
    base = [_not_finite_guard(ROT, v_arg, FORCE, MOMENT)] + _rot_guard(rot_s)
    contact = bool(mode.contacts)
    if contact:
        base.append(_axle_guard(rot_s))

    # rhs: solve M dv/dt = f on a graph, then du/dt = d/dt (C v), then the contact forces
    gr = Graph("k")
    mr = sp.Matrix(n, n, [gr.new(e, "_M") for e in mass])
    fr = sp.Matrix([gr.new(e, "_f") for e in forcing])
    vdot, pivots = gr.spd_solve(mr, fr)
    u_dot = eq.dt(eq.u_of_v).xreplace(dict(zip(eq.v_dot, vdot))).xreplace(sub_v)
    u_dot = sp.Matrix([gr.new(sp.expand(e), "_ud") for e in u_dot])
    outputs = [Output.from_matrix("v_dot", vdot, "rad/s^2, m/s^2", "d v/dt, the mode's "
                                  "independent speed rates"),
               Output.from_matrix("u_dot", u_dot, "rad/s^2, m/s^2", "d u/dt, all eight "
                                  "speed rates (d/dt of u = C v)")]
    if contact:
        u_full = list(U.symbols)
        sub_u = dict(zip(u_full, u_of_v))
        resid = (free.mass_matrix * u_dot - free.forcing).xreplace(sub_u)
        a = constraint_matrix(mode, rot_s, u_full)
        resid = sp.Matrix([gr.new(sp.expand(e), "_res") for e in resid])
        a_sym = sp.Matrix(a.rows, 8, [gr.new(e, "_A") for e in a])
        lam, _ = gr.spd_solve(a_sym * a_sym.T, a_sym * resid, "_lam")
        forces = sp.zeros(2, 3)
        for j, row in enumerate(constraint_rows(mode, rot_s)):
            for k, d, w in row:
                forces[k - 1, :] += (w * lam[j] * d).T
        outputs.append(Output.from_matrix(
            "contact_force", forces, "N", "2x3: force of the plane on W1 (row 0) and on W2 "
            "(row 1), F components (zero for a wheel not in contact); the normal (z) "
            "component must stay >= 0 for the contact to hold"))
    # accel: dv/dt alone, the same graph's solve (what an integrator's stages need; the
    # eight rates and the contact forces of rhs are most of its cost in the contact modes)
    accel_out = outputs[:1]
    accel = FunctionSpec(
        f"{name}_accel", f"Mode {name}: {mode.doc}. dv/dt alone: Kane's equations M dv/dt = "
        "f solved by the unrolled LDL^T factorisation of rhs (the same operations as rhs's "
        "v_dot).", mode.equations, [ROT, v_arg, FORCE, MOMENT],
        accel_out, base + [_pivot_guard(pivots, "mode mass matrix"), _result_guard(accel_out)],
        gr.needed([e for o in accel_out for e in o.exprs] + [sp.Min(*pivots)]))
    rhs_guards = base + [_pivot_guard(pivots, "mode mass matrix"), _result_guard(outputs)]
    rhs = FunctionSpec(
        f"{name}_rhs", f"Mode {name}: {mode.doc}. Kane's equations M dv/dt = f solved by an "
        "unrolled LDL^T factorisation; the eight speed rates; "
        + ("the contact forces from M8 du/dt - f8 = A^T lam." if contact else "no contact."),
        mode.equations, [ROT, v_arg, FORCE, MOMENT], outputs, rhs_guards,
        gr.needed([e for o in outputs for e in o.exprs] + [sp.Min(*pivots)]))

    # project: v+ = (C^T M8 C)^-1 C^T M8 u-  (plastic impact onto the mode's velocity space)
    gp = Graph("j")
    c_mat = u_of_v.jacobian(sp.Matrix(v_arg.symbols))
    m8 = sp.Matrix(8, 8, [gp.new(e, "_M8") for e in free.mass_matrix])
    cm = sp.Matrix(n, 8, [gp.new(sp.expand(e), "_CM") for e in c_mat.T * m8])
    mr_p = sp.Matrix(n, n, [gp.new(sp.expand(e), "_Mr") for e in cm * c_mat])
    v_plus, piv_p = gp.spd_solve(mr_p, cm * sp.Matrix(U.symbols))
    u_plus = (c_mat * v_plus).applyfunc(sp.expand)
    proj_out = [Output.from_matrix("v", v_plus, "rad/s, m/s", "independent speeds after"),
                Output.from_matrix("u_plus", u_plus, "rad/s, m/s", "all eight speeds after")]
    project = FunctionSpec(
        f"{name}_project", f"Mode {name}: impact or projection onto the mode's velocity space, "
        "v+ = (C^T M8 C)^-1 C^T M8 u- (perfectly plastic; sticking where the mode rolls); "
        "the kinetic energy never increases. For a u that satisfies the mode's constraints it "
        "returns the same speeds.", "impact law (see derivations/dumbbell.py)",
        [ROT, U], proj_out,
        [_not_finite_guard(ROT, U)] + _rot_guard(rot_s)
        + ([_axle_guard(rot_s)] if contact else []) + [_pivot_guard(piv_p, "mode mass matrix"),
                                                       _result_guard(proj_out)],
        gp.needed([e for o in proj_out for e in o.exprs] + [sp.Min(*piv_p)]))

    funcs = [
        FunctionSpec(f"{name}_mass_matrix", f"Mode {name}: Kane's generalized mass matrix M "
                     "(M dv/dt = f).", mode.equations, [ROT],
                     [Output.from_matrix("M", mass, "kg, kg m, kg m^2", f"{n}x{n} symmetric "
                                         "positive definite")],
                     [_not_finite_guard(ROT)] + _rot_guard(rot_s)
                     + ([_axle_guard(rot_s)] if contact else [])),
        FunctionSpec(f"{name}_forcing", f"Mode {name}: Kane's forcing f (generalized active "
                     "forces plus the velocity-product part of the inertia forces).",
                     mode.equations, [ROT, v_arg, FORCE, MOMENT],
                     [Output.from_matrix("f", forcing, "N, N m", f"{n}")],
                     base),
        FunctionSpec(f"{name}_speeds", f"Mode {name}: the eight speeds u = C(rot) v.",
                     mode.equations, [ROT, v_arg],
                     [Output.from_matrix("u", u_of_v, "rad/s, m/s", "8")],
                     [_not_finite_guard(ROT, v_arg)] + ([_axle_guard(rot_s)] if contact else [])),
        rhs, accel, project]
    if contact:
        a = constraint_matrix(mode, rot_s, U.symbols)
        gaps = sp.Matrix([contact_height(rot_s, POS.symbols, k) for k in mode.contacts])
        funcs.append(FunctionSpec(
            f"{name}_constraints", f"Mode {name}: the contact constraints: heights of the "
            "touching wheels (zero on the contact manifold), the velocity-constraint matrix A "
            "and A u (zero for admissible speeds).", mode.equations, [ROT, POS, U],
            [Output.from_matrix("gap", gaps, "m", "heights of the touching wheels' lowest "
                                "points above the plane"),
             Output.from_matrix("A", a, "1, m", f"{a.rows}x8: rows are the partial velocities "
                                "of the contact points along the contact-force directions"),
             Output.from_matrix("residual", a * sp.Matrix(U.symbols), "m/s", "A u")],
            [_not_finite_guard(ROT, POS, U), _axle_guard(rot_s)]))
    return funcs


def _orientation_functions(rot_s) -> list[FunctionSpec]:
    al, be, ga = EULER.symbols
    rz = sp.Matrix([[sp.cos(al), -sp.sin(al), 0], [sp.sin(al), sp.cos(al), 0], [0, 0, 1]])
    ry = sp.Matrix([[sp.cos(be), 0, sp.sin(be)], [0, 1, 0], [-sp.sin(be), 0, sp.cos(be)]])
    rx = sp.Matrix([[1, 0, 0], [0, sp.cos(ga), -sp.sin(ga)], [0, sp.sin(ga), sp.cos(ga)]])
    rot_e = rz * ry * rx
    w = sp.Matrix(OMEGA.symbols)
    # (3.43): u = E(euler) euler_dot, from w_D = alpha' k_F + beta' j' + gamma' i_D in D axes
    e_mat = sp.Matrix.hstack((rot_e.T * sp.Matrix([0, 0, 1])),
                             (rx.T * sp.Matrix([0, 1, 0])), sp.Matrix([1, 0, 0]))
    euler_dot = (e_mat.inv().applyfunc(sp.trigsimp) * w).applyfunc(sp.simplify)
    euler_inv = sp.Matrix([sp.atan2(rot_s[1, 0], rot_s[0, 0]),
                           sp.atan2(-rot_s[2, 0], sp.sqrt(rot_s[0, 0]**2 + rot_s[1, 0]**2)),
                           sp.atan2(rot_s[2, 1], rot_s[2, 2])])
    qw, qx, qy, qz = QUAT.symbols
    n2 = qw**2 + qx**2 + qy**2 + qz**2
    rot_q = sp.Matrix([
        [qw**2 + qx**2 - qy**2 - qz**2, 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
        [2 * (qx * qy + qw * qz), qw**2 - qx**2 + qy**2 - qz**2, 2 * (qy * qz - qw * qx)],
        [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), qw**2 - qx**2 - qy**2 + qz**2]]) / n2
    # dq/dt = q (x) (0, w) / 2 for body-frame w
    quat_dot = sp.Matrix([-qx * w[0] - qy * w[1] - qz * w[2],
                          qw * w[0] + qy * w[2] - qz * w[1],
                          qw * w[1] + qz * w[0] - qx * w[2],
                          qw * w[2] + qx * w[1] - qy * w[0]]) / 2
    cos_guard = Guard("COS_BETA_ZERO", G_COS_BETA, sp.cos(be)**2 - eps**2,
                      "cos(beta) = 0 (within eps): the ZYX Euler kinematics (3.44) are singular")
    quat_guard = Guard("QUATERNION_ZERO", G_QUAT, n2 - eps**2, "quat has zero length")
    return [
        FunctionSpec("rotation_euler", "^F R^D from ZYX Euler angles: Rz(alpha) Ry(beta) "
                     "Rx(gamma).", "(3.6)-(3.8)", [EULER],
                     [Output.from_matrix("rot", rot_e, "1", "3x3")], [_not_finite_guard(EULER)]),
        FunctionSpec("euler_rates", "ZYX Euler angle rates from the body angular velocity; "
                     "singular at cos(beta) = 0.", "(3.43)-(3.44)", [EULER, OMEGA],
                     [Output.from_matrix("euler_dot", euler_dot, "rad/s", "[alpha', beta', "
                                         "gamma']")], [_not_finite_guard(EULER, OMEGA), cos_guard]),
        FunctionSpec("euler_from_rotation", "ZYX Euler angles of a rotation matrix, beta in "
                     "[-pi/2, pi/2].", "(3.10)", [ROT],
                     [Output.from_matrix("euler", euler_inv, "rad", "[alpha, beta, gamma]")],
                     [_not_finite_guard(ROT), *_rot_guard(rot_s),
                      Guard("EULER_NOT_UNIQUE", G_EULER_NOT_UNIQUE,
                            rot_s[0, 0]**2 + rot_s[1, 0]**2 - eps**2,
                            "cos(beta) = 0 (within eps): alpha and gamma are not unique")]),
        FunctionSpec("rotation_quaternion", "^F R^D of the quaternion quat/|quat|.",
                     "singularity-free orientation", [QUAT],
                     [Output.from_matrix("rot", rot_q, "1", "3x3")],
                     [_not_finite_guard(QUAT), quat_guard]),
        FunctionSpec("quaternion_rates", "dq/dt = q (x) (0, w)/2 for the body angular velocity "
                     "w = [u1, u2, u3]; no singularity.", "singularity-free orientation",
                     [QUAT, OMEGA], [Output.from_matrix("quat_dot", quat_dot, "1/s", "4")],
                     [_not_finite_guard(QUAT, OMEGA)]),
    ]


def _global_functions(rot_s, free: ModeEquations) -> list[FunctionSpec]:
    u = U.symbols
    p = POS.symbols
    bl = bodies(rot_s, u, FORCE.symbols, MOMENT.symbols)
    ke = kinetic_energy(bl, rot_s)
    pe = sp.expand(potential_energy(rot_s, p))
    heights = sp.Matrix([contact_height(rot_s, p, k) for k in (1, 2)])
    centres = sp.Matrix([[*(sp.Matrix(p) + side(k) * L / 2 * rot_s[:, 0])] for k in (1, 2)])
    momentum = sum((b.mass * b.velocity.in_frame_f(rot_s) for b in bl), sp.zeros(3, 1))
    return [
        FunctionSpec("energy", "Kinetic and potential energy of the three bodies.",
                     "(3.23)-(3.30)", [ROT, POS, U],
                     [Output.from_matrix("T", sp.Matrix([ke]), "J", "kinetic energy"),
                      Output.from_matrix("V", sp.Matrix([pe]), "J", "potential energy of "
                                         "gravity, zero at z = 0")],
                     [_not_finite_guard(ROT, POS, U)]),
        FunctionSpec("momentum", "Linear momentum of the three bodies, F components.",
                     "(3.29)", [ROT, U],
                     [Output.from_matrix("P", momentum.applyfunc(sp.expand), "kg m/s", "3")],
                     [_not_finite_guard(ROT, U)]),
        FunctionSpec("contact_heights", "Heights of the wheels' lowest rim points above the "
                     "plane z_F = z_s (negative: penetration).", "(3.75)-(3.78)", [ROT, POS],
                     [Output.from_matrix("h", heights, "m", "[h_1, h_2]")],
                     [_not_finite_guard(ROT, POS)]),
        FunctionSpec("wheel_centres", "Centres of W1 and W2 in F.", "(3.50)", [ROT, POS],
                     [Output.from_matrix("W", centres, "m", "2x3, rows W1, W2")],
                     [_not_finite_guard(ROT, POS)]),
    ]


def derive() -> ModelSpec:
    rot_s = sp.Matrix(3, 3, ROT.symbols)
    free = mode_equations(MODES["free"], rot_s, FORCE.symbols, MOMENT.symbols)
    sub = dict(zip(free.v, U.symbols))
    free.mass_matrix = free.mass_matrix.xreplace(sub)
    free.forcing = free.forcing.xreplace(sub)
    functions = []
    for mode in MODES.values():
        functions += _mode_functions(mode, rot_s, free)
    functions += _global_functions(rot_s, free) + _orientation_functions(rot_s)
    return ModelSpec(NAME, "The dumbbell of section 3.2 by Kane's method: every constraint "
                     "mode (rigid, free and locked wheels; one or both wheels sliding on or "
                     "rolling without slip on the plane z = z_s), contact forces, the impact "
                     "law, energies, and Euler-angle and quaternion kinematics.", SOURCE,
                     PARAMS, guard_parameters(functions, PARAMS, G_PARAMS_NOT_FINITE,
                                              _param_guards(), SIZE))
