"""The 2-DOF virtual manipulator of thesis section 3.3 and its null-space filter (chapter 5).

Geometry, derived from the kinematic chain rather than copied from the print:

* joint 1 turns by theta1 about the fixed y axis through the base point C;
* a link of length L1 runs along the rotated z axis;
* joint 2 turns by theta2 about the rotated x axis;
* a link of length L2 along the new z axis ends at the end point E.

So ``E = C + R_y(theta1) [0, 0, L1]^T + R_y(theta1) R_x(theta2) [0, 0, L2]^T`` and
E sweeps a ring torus (major radius L1, tube radius L2 < L1) whose axis is the y
axis through C.  The frame D of the end point is ``R_v = R_y(theta1) R_x(theta2)``;
its columns i2, j2, k2 are the theta1 tangent, minus the theta2 tangent and the
outward surface normal (3.118-3.121).

All lengths are in metres, angles in radians; the velocity vector of (3.127) is
``[v_x, v_y, v_z, w_x, w_y, w_z]`` (m/s, rad/s) in frame D.

Closest point (3.135), derived here: with d = x_r - C, rho = sqrt(d_x^2 + d_z^2)
the distance of R from the torus axis,

    theta1 = atan2(d_x, d_z)                 (nearest meridian half-plane)
    theta2 = atan2(-d_y, rho - L1)           (nearest point of that tube circle)

For a ring torus the nearest point is unique everywhere except on the axis
(rho = 0: every theta1 is nearest) and on the centre circle (rho = L1, d_y = 0:
every theta2 is nearest); the generated functions return a status code there
(``eps`` sets how close counts as "on"), instead of an arbitrary angle.
"""
from __future__ import annotations

import sympy as sp

from hapgen.derivations.spec import (INPUT_NOT_FINITE, Argument, FunctionSpec, Guard, ModelSpec, Output, Param,
                   finite_guard, guard_parameters)

NAME = "torus"
M_DOF = 2  # degrees of freedom of the virtual manipulator (m in chapter 5)

PARAMS = [
    Param("L1", "m", "major radius: distance from the base point C to the tube centre "
          "(link 1); must exceed L2", 0.20),
    Param("L2", "m", "tube radius (link 2); 0 < L2 < L1", 0.08),
    Param("x_C", "m", "base point C, x coordinate in the fixed frame F", 0.0),
    Param("y_C", "m", "base point C, y coordinate in the fixed frame F", 0.0),
    Param("z_C", "m", "base point C, z coordinate in the fixed frame F", 0.0),
    Param("eps", "m", "distance from the torus axis or the centre circle below which "
          "the nearest point is reported as not unique", 1e-9),
]

L1, L2, x_C, y_C, z_C, eps = (p.symbol for p in PARAMS)

THETA = Argument("theta", (2,), "rad", "joint angles [theta1, theta2] of the virtual "
                 "manipulator (3.128)")
X_R = Argument("x_r", (3,), "m", "point R (robot end-effector position) in the fixed "
               "frame F")

GUARD_AXIS = 1
GUARD_CENTRE_CIRCLE = 2
GUARD_L2 = 3
GUARD_RING = 4
GUARD_NOT_FINITE = 5
GUARD_PARAMS_NOT_FINITE = 6

# Sizes: every length (parameters and x_r) below SIZE in magnitude, theta below SIZE rad, and
# R at least RHO_MIN from the torus axis and from the centre circle (whatever eps is, even
# 0).  The expressions are products of at most a few such lengths and of 1/rho, 1/dist_c, so
# no intermediate can overflow (1e50^6 < 1e308) or divide by an underflowed square.
SIZE = 1e50
RHO_MIN = 1e-50


def rot_x(a):
    return sp.Matrix([[1, 0, 0], [0, sp.cos(a), -sp.sin(a)], [0, sp.sin(a), sp.cos(a)]])


def rot_y(a):
    return sp.Matrix([[sp.cos(a), 0, sp.sin(a)], [0, 1, 0], [-sp.sin(a), 0, sp.cos(a)]])


def vee(skew: sp.Matrix) -> sp.Matrix:
    """The vector w of a skew-symmetric matrix [w]x."""
    return sp.Matrix([skew[2, 1], skew[0, 2], skew[1, 0]])


# -- kinematics in the joint angles -----------------------------------------

def position(theta) -> sp.Matrix:
    """E in frame F (3.115), from the kinematic chain."""
    t1, t2 = theta
    c = sp.Matrix([x_C, y_C, z_C])
    return c + rot_y(t1) * sp.Matrix([0, 0, L1]) + rot_y(t1) * rot_x(t2) * sp.Matrix([0, 0, L2])


def frame(theta) -> sp.Matrix:
    """R_v (3.121): columns are i2, j2, k2 in frame F, so F-coordinates = R_v * D-coordinates."""
    t1, t2 = theta
    return rot_y(t1) * rot_x(t2)


def jacobian(theta) -> sp.Matrix:
    """J_v (3.129): D-frame twist of the end point per joint rate, 6 x 2.

    Column i is [R_v^T dE/dtheta_i ; vee(R_v^T dR_v/dtheta_i)], i.e. the linear and
    angular velocity of frame D written in frame D.
    """
    r = frame(theta)
    e = position(theta)
    cols = []
    for t in theta:
        lin = sp.simplify(r.T * e.diff(t))
        ang = sp.simplify(vee(sp.simplify(r.T * r.diff(t))))
        cols.append(lin.col_join(ang))
    return sp.Matrix.hstack(*cols)


def null_space_filter(jv: sp.Matrix) -> sp.Matrix:
    """S = I - J_v (J_v^T J_v)^-1 J_v^T (5.6): orthogonal projector onto null(J_v^T)."""
    gram = sp.simplify(jv.T * jv)            # diagonal for this manipulator
    return (sp.eye(jv.rows) - jv * gram.inv() * jv.T).applyfunc(sp.cancel)


# -- the closest-point map ---------------------------------------------------

def _offsets(x_r):
    return x_r[0] - x_C, x_r[1] - y_C, x_r[2] - z_C


def closest_point(x_r) -> sp.Matrix:
    """theta(x_r) of (3.135), corrected: valid in every quadrant of theta1."""
    dx, dy, dz = _offsets(x_r)
    rho = sp.sqrt(dx**2 + dz**2)
    return sp.Matrix([sp.atan2(dx, dz), sp.atan2(-dy, rho - L1)])


def trig_at_closest_point(x_r, theta_symbols) -> dict:
    """cos/sin of theta(x_r) as algebraic functions of x_r (avoids cos(atan2(.))).

    Valid where the guards hold (rho > 0 and the distance to the centre circle > 0).
    """
    t1, t2 = theta_symbols
    dx, dy, dz = _offsets(x_r)
    rho = sp.sqrt(dx**2 + dz**2)
    dist_c = sp.sqrt((rho - L1)**2 + dy**2)  # distance from R to the centre circle
    return {sp.cos(t1): dz / rho, sp.sin(t1): dx / rho,
            sp.cos(t2): (rho - L1) / dist_c, sp.sin(t2): -dy / dist_c}


INPUT_MESSAGE = (f"an input is NaN or infinite or too large: theta [rad] and x_r [m] must "
                 f"be finite, with sqrt of the sum of squares below {SIZE:g}")


def input_guard(arg: Argument) -> Guard:
    """INPUT_NOT_FINITE over an input; first, so that a NaN is named as such and not as
    the axis test it also fails."""
    return finite_guard(arg.symbols, GUARD_NOT_FINITE, INPUT_MESSAGE, INPUT_NOT_FINITE, SIZE)


def param_domain_guards() -> list[Guard]:
    """The model's domain: a ring torus, 0 < L2 < L1 (sizes: PARAMS_NOT_FINITE)."""
    return [
        Guard("L2_NOT_POSITIVE", GUARD_L2, L2,
              "parameter L2 (tube radius, m) must satisfy 0 < L2 < L1"),
        Guard("NOT_A_RING_TORUS", GUARD_RING, L1 - L2,
              "parameters L1, L2 (m) must satisfy 0 < L2 < L1 (a ring torus); otherwise "
              "the nearest point is not the one of the closest-point map"),
    ]


def closest_point_guards(x_r) -> list[Guard]:
    """The closest-point functions' own guards (the parameter guards are added to every
    function by ``guard_parameters``).  The axis and centre-circle tests also refuse
    distances below RHO_MIN, so that with eps = 0 a square that underflows (R 1e-160 from
    the axis: rho^2 = 1e-320) is not divided by."""
    dx, dy, dz = _offsets(x_r)
    rho = sp.sqrt(dx**2 + dz**2)
    floor = sp.Float(RHO_MIN**2)
    return [
        input_guard(X_R),
        Guard("ON_TORUS_AXIS", GUARD_AXIS, dx**2 + dz**2 - eps**2 - floor,
              f"x_r is on the torus axis (within eps, or {RHO_MIN:g} m): every theta1 is a "
              "nearest point"),
        Guard("ON_CENTRE_CIRCLE", GUARD_CENTRE_CIRCLE, (rho - L1)**2 + dy**2 - eps**2 - floor,
              f"x_r is on the centre circle of the tube (within eps, or {RHO_MIN:g} m): every "
              "theta2 is a nearest point"),
    ]


def closest_point_jacobian(x_r) -> sp.Matrix:
    """J_vr = d theta / d x_r (3.136), by differentiating the closest-point map."""
    theta = closest_point(x_r)
    return sp.simplify(theta.jacobian(sp.Matrix(x_r)))


def error_jacobian(jv: sp.Matrix, jvr: sp.Matrix, rv: sp.Matrix) -> sp.Matrix:
    """J_e = J_v [J_vr 0] blkdiag(R_v, R_v) - I (4.17): D-frame velocity error per D-frame twist."""
    select = jvr.row_join(sp.zeros(jvr.rows, 3))           # [J_vr 0], 2 x 6
    blk = sp.diag(rv, rv)
    return jv * select * blk - sp.eye(6)


def _at_closest_point(expr: sp.Matrix, x_r, theta_syms) -> sp.Matrix:
    # No simplify: the C backend's common-subexpression elimination shares the
    # square roots, and simplify on these matrices costs minutes.
    return expr.subs(trig_at_closest_point(x_r, theta_syms))


# -- the spec ----------------------------------------------------------------

def derive() -> ModelSpec:
    th = THETA.symbols
    xr = X_R.symbols

    e = sp.simplify(position(th))
    rv = sp.simplify(frame(th))
    jv = jacobian(th)
    s = null_space_filter(jv)

    theta_r = closest_point(xr)
    jvr = closest_point_jacobian(xr)
    rv_r = _at_closest_point(rv, xr, th)
    jv_r = _at_closest_point(jv, xr, th)
    e_r = _at_closest_point(e, xr, th)
    s_r = _at_closest_point(s, xr, th)
    je = error_jacobian(jv_r, jvr, rv_r)
    guards = closest_point_guards(xr)
    theta_guards = [input_guard(THETA)]

    twist_doc = "rows [v_x v_y v_z w_x w_y w_z] in frame D"
    functions = [
        FunctionSpec("position", "End point E of the virtual manipulator in frame F.",
                     "(3.115)", [THETA], [Output.from_matrix("E", e, "m", "E in frame F")],
                     theta_guards),
        FunctionSpec("frame", "Orientation of the end-point frame D: F-coordinates = R_v "
                     "D-coordinates.", "(3.118)-(3.121)", [THETA],
                     [Output.from_matrix("R_v", rv, "1", "rotation F<-D, columns i2 j2 k2")],
                     theta_guards),
        FunctionSpec("jacobian", "Jacobian J_v: D-frame twist of the end point = J_v "
                     "theta_dot.", "(3.122)-(3.129)", [THETA],
                     [Output.from_matrix("J_v", jv, "m/rad (rows 1-3), 1 (rows 4-6)",
                                         f"6x2, {twist_doc}")], theta_guards),
        FunctionSpec("null_space_filter", "Null-space filter S = I - J_v (J_v^T J_v)^-1 J_v^T.",
                     "(5.6)", [THETA],
                     [Output.from_matrix("S", s, "1", "6x6 orthogonal projector onto "
                                         "null(J_v^T)")], theta_guards),
        FunctionSpec("closest_point", "Joint angles of the point of the torus nearest to x_r.",
                     "(3.135), corrected", [X_R],
                     [Output.from_matrix("theta", theta_r, "rad", "theta1 in (-pi, pi], "
                                         "theta2 in (-pi, pi]")], guards),
        FunctionSpec("closest_point_jacobian", "J_vr = d theta / d x_r of the closest-point "
                     "map.", "(3.136)-(3.143)", [X_R],
                     [Output.from_matrix("J_vr", jvr, "rad/m", "2x3, d theta_i / d x_r_j")],
                     guards),
        FunctionSpec("error_jacobian", "J_e = J_v [J_vr 0] blkdiag(R_v, R_v) - I at the "
                     "closest point of x_r.", "(4.17), (5.28)", [X_R],
                     [Output.from_matrix("J_e", je, "1", "6x6, D-frame velocity error "
                                         "per D-frame twist of R")], guards),
        FunctionSpec("impedance_terms", "Everything the impedance law (5.13) needs at x_r, "
                     "in one call: closest point, desired position, frame, S and J_e.",
                     "(3.115), (3.121), (3.135), (4.17), (5.6)", [X_R],
                     [Output.from_matrix("theta", theta_r, "rad", "closest-point joint angles"),
                      Output.from_matrix("x_vd", e_r, "m", "nearest point of the torus, "
                                         "frame F"),
                      Output.from_matrix("R_v", rv_r, "1", "frame D at the nearest point"),
                      Output.from_matrix("S", s_r, "1", "null-space filter at the nearest "
                                         "point"),
                      Output.from_matrix("J_e", je, "1", "error Jacobian at x_r")], guards),
    ]
    return ModelSpec(
        name=NAME,
        doc="2-DOF virtual manipulator whose end point traces a torus, with the "
            "closest-point map, its Jacobian and the null-space filter of chapter 5.",
        source="Zafer (2000), section 3.3, equations (3.114)-(3.143); (4.17); (5.6)",
        params=PARAMS,
        functions=guard_parameters(functions, PARAMS, GUARD_PARAMS_NOT_FINITE,
                                   param_domain_guards(), SIZE),
    )
