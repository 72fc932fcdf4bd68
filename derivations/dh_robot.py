"""Kinematics and Lagrange dynamics of any serial robot with revolute joints, from a DH table.

The robot of thesis (3.5):

    H(q) qdd + C(q, qd) qd + f(qd) + g(q) = tau - J_r^T F_r

* Forward kinematics 0_6T (3.1) by the standard (Rz(theta) Tz(d) Tx(a) Rx(alpha)) or the
  modified, Craig (Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)) convention.
* Geometric Jacobians of the flange: J_0 in the base frame and J_r = blkdiag(R^T, R^T) J_0
  in the flange frame, rows [v; w] (3.4); and Jdot_r qd.
* H = sum_i m_i Jv_i^T Jv_i + Jw_i^T R_i I_i R_i^T Jw_i + diag(armature), built from the
  geometric Jacobians of the link mass centres (no differentiation).
* C from the Christoffel symbols of H (``christoffel``), differentiated on a CSE'd graph.
* g = dP/dq with P = -sum_i m_i g0 . p_ci (the potential energy).
* f: joint friction, viscous plus Coulomb with separate values for each direction, the
  Coulomb step smoothed by tanh(qd / v_s) so that the plant has a Lipschitz right-hand
  side (the discontinuity at qd = 0 is the numerical hard case; v_s is a parameter).
* F_r: the wrench the flange exerts on its environment (the user's hand), [force; moment]
  in the flange frame, which is the sign of (3.5).

Parameters (lengths a, d, link masses, centres of mass, inertias, armature, friction and
gravity) are symbols, so generated code takes them from a parameter struct;
``robot_spec(..., folded=True)`` substitutes the numbers for the folded variant.  No blanket simplify:
expressions are built in an order that keeps them small and CSE does the rest.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from hapgen.derivations.graph import Graph  # noqa: F401  (re-exported: robot_spec uses it)
from hapgen.derivations.spec import Guard, Param

# the pieces the recursive form (dh_recursive) shares; AXES, INERTIA re-exported
from hapgen.derivations.dh_links import (AXES, INERTIA, exact_trig, link_inertial,  # noqa: F401
                                         rot_x, rot_z)


@dataclass(frozen=True)
class DHRobot:
    """A revolute-joint serial robot.  ``alpha`` (rad) and ``offset`` (rad) are structural and
    folded into the expressions; a (m) and d (m) are parameters with the given defaults.
    For the modified convention row i holds alpha_{i-1}, a_{i-1}, as in Craig."""
    name: str
    convention: str               # "standard" or "modified"
    alpha: tuple[float, ...]
    a: tuple[float, ...]
    d: tuple[float, ...]
    offset: tuple[float, ...]
    mass: tuple[float, ...]                               # kg
    com: tuple[tuple[float, float, float], ...]           # m, in link frame i
    inertia: tuple[tuple[float, ...], ...]                # kg m^2 about the COM: xx yy zz xy yz xz
    armature: tuple[float, ...]                           # kg m^2, joint side (G^2 Jm)
    viscous_pos: tuple[float, ...]                        # N m s/rad
    viscous_neg: tuple[float, ...]
    coulomb_pos: tuple[float, ...]                        # N m, > 0
    coulomb_neg: tuple[float, ...]                        # N m, < 0
    gravity: float = 9.81                                 # m/s^2 along -z0
    friction_velocity: float = 1e-3                       # rad/s, width of the tanh step

    def __post_init__(self):
        n = len(self.alpha)
        if self.convention not in ("standard", "modified"):
            raise ValueError(f"convention: expected 'standard' or 'modified', got "
                             f"{self.convention!r}")
        for field in ("a", "d", "offset", "mass", "com", "inertia", "armature", "viscous_pos",
                      "viscous_neg", "coulomb_pos", "coulomb_neg"):
            if len(getattr(self, field)) != n:
                raise ValueError(f"{field}: expected {n} entries (one per joint), got "
                                 f"{len(getattr(self, field))}")

    @property
    def n(self) -> int:
        return len(self.alpha)


# -- parameters ------------------------------------------------------------------

def params(robot: DHRobot) -> list[Param]:
    """The parameter struct: lengths, inertial parameters, armature, friction, gravity."""
    out = []
    for i in range(robot.n):
        j = i + 1
        out.append(Param(f"a_{j}", "m", f"DH length a of row {j}", robot.a[i]))
        out.append(Param(f"d_{j}", "m", f"DH offset d of row {j}", robot.d[i]))
    for i in range(robot.n):
        j = i + 1
        out.append(Param(f"m_{j}", "kg", f"mass of link {j}", robot.mass[i]))
        for k, ax in enumerate(AXES):
            out.append(Param(f"r_{j}_{ax}", "m", f"centre of mass of link {j}, {ax} in frame {j}",
                             robot.com[i][k]))
        for k, comp in enumerate(INERTIA):
            out.append(Param(f"I_{j}_{comp}", "kg m^2", f"inertia of link {j} about its centre "
                             f"of mass, {comp} in frame {j} axes", robot.inertia[i][k]))
    for i in range(robot.n):
        j = i + 1
        out.append(Param(f"Ja_{j}", "kg m^2", f"armature (reflected motor inertia) of joint {j}",
                         robot.armature[i]))
        out.append(Param(f"B_pos_{j}", "N m s/rad", f"viscous friction of joint {j}, qd > 0",
                         robot.viscous_pos[i]))
        out.append(Param(f"B_neg_{j}", "N m s/rad", f"viscous friction of joint {j}, qd < 0",
                         robot.viscous_neg[i]))
        out.append(Param(f"Tc_pos_{j}", "N m", f"Coulomb friction of joint {j}, qd > 0 (>= 0)",
                         robot.coulomb_pos[i]))
        out.append(Param(f"Tc_neg_{j}", "N m", f"Coulomb friction of joint {j}, qd < 0 (<= 0)",
                         robot.coulomb_neg[i]))
    out.append(Param("g0", "m/s^2", "gravitational acceleration along -z of the base frame",
                     robot.gravity))
    out.append(Param("v_s", "rad/s", "joint speed over which the Coulomb friction rises "
                     "(tanh(qd/v_s)); must be > 0", robot.friction_velocity))
    return out


def _sym(name):
    return sp.Symbol(name, real=True)


# -- kinematics ------------------------------------------------------------------

def link_transforms(robot: DHRobot, q):
    """[(R_{i-1,i}, p_{i-1,i})] for i = 1..n."""
    out = []
    for i in range(robot.n):
        ca, sa = exact_trig(robot.alpha[i])
        th = q[i] + robot.offset[i] if robot.offset[i] else q[i]
        ct, st = sp.cos(th), sp.sin(th)
        a, d = _sym(f"a_{i + 1}"), _sym(f"d_{i + 1}")
        if robot.convention == "standard":     # Rz(th) Tz(d) Tx(a) Rx(alpha)
            r = rot_z(ct, st) * rot_x(ca, sa)
            p = sp.Matrix([a * ct, a * st, d])
        else:                                  # Rx(alpha) Tx(a) Rz(th) Tz(d)
            r = rot_x(ca, sa) * rot_z(ct, st)
            p = sp.Matrix([a, 0, 0]) + rot_x(ca, sa) * sp.Matrix([0, 0, d])
        out.append((r, p))
    return out


def frames(robot: DHRobot, q):
    """Base-frame (R_0i, o_i) of frames 0..n, composed link by link."""
    r, o = sp.eye(3), sp.zeros(3, 1)
    out = [(r, o)]
    for ri, pi in link_transforms(robot, q):
        o = o + r * pi
        r = r * ri
        out.append((r, o))
    return out


def joint_axes(robot: DHRobot, fr):
    """Base-frame (z, origin) of the axis of each joint."""
    if robot.convention == "standard":      # joint i turns about z_{i-1}
        return [(fr[i][0][:, 2], fr[i][1]) for i in range(robot.n)]
    return [(fr[i + 1][0][:, 2], fr[i + 1][1]) for i in range(robot.n)]


def point_jacobian(axes, point, upto: int):
    """6 x n geometric Jacobian [v; w] of a point moved by joints 1..upto."""
    n = len(axes)
    jv, jw = sp.zeros(3, n), sp.zeros(3, n)
    for j in range(upto):
        z, o = axes[j]
        jv[:, j] = z.cross(point - o)
        jw[:, j] = z
    return jv, jw


@dataclass
class Kinematics:
    R: sp.Matrix      # 0_6R
    p: sp.Matrix      # flange origin, base frame
    J0: sp.Matrix     # 6 x n, base frame
    Jr: sp.Matrix     # 6 x n, flange frame


def kinematics(robot: DHRobot, q) -> Kinematics:
    fr = frames(robot, q)
    axes = joint_axes(robot, fr)
    r, p = fr[-1]
    jv, jw = point_jacobian(axes, p, robot.n)
    j0 = jv.col_join(jw)
    jr = (r.T * jv).col_join(r.T * jw)
    return Kinematics(r, p, j0, jr)


def jacobian_dot_qd(j: sp.Matrix, q, qd) -> sp.Matrix:
    """Jdot qd = sum_k d(J qd)/dq_k qd_k."""
    jq = j * sp.Matrix(qd)
    return sum((jq.diff(qk) * qdk for qk, qdk in zip(q, qd)), sp.zeros(j.rows, 1))


# -- dynamics --------------------------------------------------------------------

def link_frame_index(robot: DHRobot, i: int) -> int:
    """Index into frames() of the frame link i (0-based) is attached to."""
    return i + 1


def mass_matrix(robot: DHRobot, q) -> sp.Matrix:
    fr = frames(robot, q)
    axes = joint_axes(robot, fr)
    h = sp.zeros(robot.n, robot.n)
    for i in range(robot.n):
        m, r, inertia = link_inertial(robot, i)
        rot, org = fr[link_frame_index(robot, i)]
        pc = org + rot * r
        jv, jw = point_jacobian(axes, pc, i + 1)
        jw_local = rot.T * jw          # angular velocity in link axes: I stays constant
        h += m * (jv.T * jv) + jw_local.T * inertia * jw_local
    for i in range(robot.n):
        h[i, i] += _sym(f"Ja_{i + 1}")
    return h


def potential_energy(robot: DHRobot, q):
    fr = frames(robot, q)
    g0 = _sym("g0")
    pe = 0
    for i in range(robot.n):
        m, r, _ = link_inertial(robot, i)
        rot, org = fr[link_frame_index(robot, i)]
        pe += m * g0 * (org + rot * r)[2]
    return pe


def gravity_vector(robot: DHRobot, q) -> sp.Matrix:
    pe = potential_energy(robot, q)
    return sp.Matrix([pe.diff(qi) for qi in q])


def christoffel(dh: list, qd) -> sp.Matrix:
    """C from the Christoffel symbols of H, given dh[i] = dH/dq_i:
    C_kj = sum_i 1/2 (dH_kj/dq_i + dH_ki/dq_j - dH_ij/dq_k) qd_i, so Hdot - 2C is skew."""
    n = len(qd)
    c = sp.zeros(n, n)
    for k in range(n):
        for j in range(n):
            c[k, j] = sum(sp.Rational(1, 2) * (dh[i][k, j] + dh[j][k, i] - dh[k][i, j]) * qd[i]
                          for i in range(n))
    return c


def friction(robot: DHRobot, qd) -> sp.Matrix:
    v_s = _sym("v_s")
    out = []
    for i in range(robot.n):
        j = i + 1
        t = sp.tanh(qd[i] / v_s)
        viscous = (_sym(f"B_pos_{j}") * sp.Max(qd[i], 0) + _sym(f"B_neg_{j}") * sp.Min(qd[i], 0))
        coulomb = (_sym(f"Tc_pos_{j}") * sp.Max(t, 0) - _sym(f"Tc_neg_{j}") * sp.Min(t, 0))
        out.append(viscous + coulomb)
    return sp.Matrix(out)


# -- the spec --------------------------------------------------------------------

FORMS = ("recursive", "lagrange")


def spec_params(robot: DHRobot, folded: bool = False) -> list[Param]:
    """The parameter struct: every parameter of ``params`` that is not a structural zero
    (``dh_recursive.structural_zeros``); folded, only g0 and v_s."""
    from hapgen.derivations.dh_recursive import structural_zeros
    zeros = structural_zeros(robot)
    kept = [p for p in params(robot) if p.symbol not in zeros]
    return [p for p in kept if p.name in ("g0", "v_s")] if folded else kept


def robot_spec(robot: DHRobot, name: str, doc: str, source: str, folded: bool = False,
               form: str = "recursive", forward: str = "ldl", derivatives: bool = False):
    """Every function of (3.1)-(3.5) for ``robot`` as a ModelSpec.

    ``form``: "recursive" (what is emitted: Newton-Euler, composite rigid bodies and the
    flange-acceleration recursion of ``dh_recursive``) or "lagrange" (the derivation of
    record: H from the link Jacobians, C from its Christoffel symbols, g = dP/dq), with the
    same functions, parameters and guards.  ``forward`` ("ldl" or "aba"): the recursive
    forward dynamics, LDL^T of the composite-rigid-body H with the Newton-Euler bias, or
    the articulated-body algorithm.  ``folded``: substitute the numbers of every parameter
    except g0 and v_s (which stay in the struct so that gravity can be turned off and the
    friction step tuned).  ``derivatives`` (recursive form): also
    ``inverse_dynamics_derivatives`` and ``forward_dynamics_derivatives``
    (``dynamics_derivatives``)."""
    from hapgen.derivations import dh_recursive as rec
    from hapgen.derivations.spec import Argument, FunctionSpec, ModelSpec, Output

    if form not in FORMS:
        raise ValueError(f"form: expected one of {FORMS}, got {form!r}")
    if forward not in ("ldl", "aba"):
        raise ValueError(f"forward: expected 'ldl' or 'aba', got {forward!r}")
    n = robot.n
    q_arg = Argument("q", (n,), "rad", "joint angles")
    qd_arg = Argument("qd", (n,), "rad/s", "joint velocities")
    qdd_arg = Argument("qdd", (n,), "rad/s^2", "joint accelerations")
    tau_arg = Argument("tau", (n,), "N m", "joint torques")
    f_arg = Argument("F_r", (6,), "N, N m", "wrench [force; moment] the flange exerts on its "
                     "environment, in the flange frame (3.5)")
    q, qd, qdd, tau, f_r = (a.symbols for a in (q_arg, qd_arg, qdd_arg, tau_arg, f_arg))

    zeros = rec.structural_zeros(robot)
    spec_ps = spec_params(robot, folded)
    kept = {p.symbol for p in spec_ps}
    numbers = dict(zeros)
    if folded:
        numbers.update({p.symbol: sp.Float(p.default, 17) for p in params(robot)
                        if p.symbol not in kept and p.symbol not in zeros})

    def fx(e):
        return sp.sympify(e).xreplace(numbers)

    kin = kinematics(robot, q)
    fr = fx(friction(robot, qd))
    jr = fx(kin.Jr)
    j0 = fx(kin.J0)
    t06 = fx(kin.R.row_join(kin.p).col_join(sp.Matrix([[0, 0, 0, 1]])))
    pe = fx(potential_energy(robot, q))
    g0 = _sym("g0")
    zero = [0] * n

    # One graph for everything; each function takes the locals it needs from it, so the
    # functions of a model share their recursions' locals.
    gr = Graph("w")
    jrr = sp.Matrix(6, n, gr.add(list(jr)))
    pose = pose_on_graph(gr, t06, jr)
    if form == "lagrange":
        h = fx(mass_matrix(robot, q))
        g = fx(gravity_vector(robot, q))
        hr = sp.Matrix(n, n, gr.add(list(h)))
        dh = [hr.applyfunc(lambda e, v=v: gr.diff(e, v)) for v in q]
        c_mat = christoffel(dh, qd)
        hdot = sum((dh[i] * qd[i] for i in range(n)), sp.zeros(n, n))
        cq = c_mat * sp.Matrix(qd)
        jq = jrr * sp.Matrix(qd)
        jdot_qd = sp.Matrix([sum(gr.diff(jq[r], qk) * qdk for qk, qdk in zip(q, qd))
                             for r in range(6)])
        tau_id = hr * sp.Matrix(qdd) + cq + fr + g + jrr.T * sp.Matrix(f_r)
        bias = cq + fr + g + jrr.T * sp.Matrix(f_r)
        qdd_fd, pivots = gr.spd_solve(hr, sp.Matrix(gr.add(list(sp.Matrix(tau) - bias))))
        fd_doc = "by an unrolled LDL^T factorisation of H (Lagrange form)"
    else:
        ch = rec.chain(robot, zeros)
        for jt in ch.joints:
            jt.pos, jt.mass, jt.com = fx(jt.pos), fx(jt.mass), fx(jt.com)
            jt.inertia, jt.armature = fx(jt.inertia), fx(jt.armature)
        ch.flange_pos = fx(ch.flange_pos)
        (hr, c_mat, hdot, cq, g, jdot_qd, tau_id, qdd_fd, pivots,
         fd_doc) = recursive_dynamics(gr, ch, q, qd, qdd, tau, f_r, fr, forward)

    functions = chain_functions(gr, form, (q_arg, qd_arg, qdd_arg, tau_arg, f_arg), t06, j0,
                                jrr, jdot_qd, hr, c_mat, cq, hdot, g, pe, fr, tau_id, qdd_fd,
                                pivots, fd_doc, pose)
    guard_pivots = {"forward_dynamics": pivots}
    if derivatives:
        if form != "recursive":
            raise ValueError("derivatives: only with form='recursive'")
        from hapgen.derivations import dynamics_derivatives
        extra, piv = dynamics_derivatives.function_specs(
            gr, ch, (q_arg, qd_arg, qdd_arg, tau_arg, f_arg), fr, numbers)
        functions += extra
        guard_pivots["forward_dynamics_derivatives"] = piv
    _add_guards(functions, spec_ps, guard_pivots, gr)
    return ModelSpec(name=name, doc=doc, source=source, params=spec_ps, functions=functions)


def recursive_dynamics(gr: Graph, ch, q, qd, qdd, tau, f_r, fr, forward: str = "ldl"):
    """The recursive forms on the graph ``gr`` for the joint-frame chain ``ch``
    (``dh_recursive.Chain``): H, C, Hdot, C qd, g, Jdot_r qd, inverse dynamics with the
    friction ``fr``, forward dynamics (``forward``: "ldl" or "aba"), its pivots and how."""
    from hapgen.derivations import dh_recursive as rec
    n, g0, zero = len(ch.joints), _sym("g0"), [0] * len(ch.joints)
    b = rec.Builder(gr)
    hr = rec.crba(b, ch, q)
    c_mat_dh = [hr.applyfunc(lambda e, v=v: gr.diff(e, v)) for v in q]
    c_mat = christoffel(c_mat_dh, qd)
    hdot = rec.time_derivative(b, hr, dict(zip(q, qd)))
    cq = sp.Matrix(rec.rnea(b, ch, q, qd, zero, 0))
    g = sp.Matrix(rec.gravity(b, ch, q, g0))
    jdot_qd = rec.flange_acceleration(b, ch, q, qd)
    tau_id = sp.Matrix(rec.rnea(b, ch, q, qd, qdd, g0, f_r)) + fr
    if forward == "ldl":
        bias = sp.Matrix(rec.rnea(b, ch, q, qd, zero, g0, f_r)) + fr
        rhs = b.vec(sp.Matrix(tau) - bias)
        qdd_fd, pivots = gr.spd_solve(hr, rhs)
        fd_doc = ("by an unrolled LDL^T factorisation of the composite-rigid-body H with "
                  "the Newton-Euler bias")
    else:
        qdd_list, pivots = rec.aba(b, ch, q, qd, list(b.vec(sp.Matrix(tau) - fr)), g0, f_r)
        qdd_fd = sp.Matrix(qdd_list)
        fd_doc = "by the articulated-body algorithm"
    return hr, c_mat, hdot, cq, g, jdot_qd, tau_id, qdd_fd, pivots, fd_doc


def pose_on_graph(gr: Graph, t06, jr):
    """0_6T and J_r (plain expressions) CSE'd together, for the pose function: one set of
    sin and cos."""
    both = gr.add(list(t06) + list(jr))
    return sp.Matrix(4, 4, both[:16]), sp.Matrix(6, len(both[16:]) // 6, both[16:])


def chain_functions(gr: Graph, form: str, args, t06, j0, jrr, jdot_qd, hr, c_mat, cq, hdot, g,
                    pe, fr, tau_id, qdd_fd, pivots, fd_doc, pose=None) -> list:
    """The FunctionSpecs of (3.1)-(3.5) from their expressions on ``gr``; ``pose``: the
    (T, J_r) of ``pose_on_graph``, else no pose function."""
    from hapgen.derivations.spec import FunctionSpec, Output
    q_arg, qd_arg, qdd_arg, tau_arg, f_arg = args
    t_pose, j_pose = pose if pose is not None else (None, None)

    def uses(*mats):
        return gr.needed([e for m in mats for e in m])

    how = {"recursive": {"H": "composite-rigid-body algorithm", "ID": "recursive Newton-Euler"},
           "lagrange": {"H": "sum of the link Jacobians' inertias", "ID": "H qdd + C qd + ..."}}
    how = how[form]
    twist = "6xn, rows [v; w]"
    functions = [
        FunctionSpec("fkine", "Pose of the flange frame in the base frame, 0_6T.", "(3.1)-(3.3)",
                     [q_arg], [Output.from_matrix("T", t06, "m (column 4), 1", "4x4 homogeneous "
                                                  "transform base <- flange")]),
        FunctionSpec("jacobian_base", "Geometric Jacobian of the flange origin in the base "
                     "frame.", "(3.4)", [q_arg],
                     [Output.from_matrix("J_0", j0, "m/rad (rows 1-3), 1", f"{twist}, base frame")]),
        FunctionSpec("jacobian", "Jacobian J_r of the flange in the flange frame, as the thesis "
                     "uses it (^R x_dot_r = J_r qd).", "(3.4), APPENDIX", [q_arg],
                     [Output.from_matrix("J_r", jrr, "m/rad (rows 1-3), 1", f"{twist}, flange frame")],
                     locals=uses(jrr)),
        FunctionSpec("jacobian_dot_qd", "Jdot_r qd, the velocity-product term of the flange "
                     "acceleration in the flange frame (d/dt of the components of J_r)"
                     + (", by the velocity and acceleration recursion at qdd = 0."
                        if form == "recursive" else "."),
                     "(4.4)-(4.5)", [q_arg, qd_arg],
                     [Output.from_matrix("Jdot_qd", jdot_qd, "m/s^2, rad/s^2", "6")],
                     locals=uses(jdot_qd)),
        FunctionSpec("inertia", f"Joint-space inertia matrix H(q), armature included, by the "
                     f"{how['H']}.", "(3.5)",
                     [q_arg], [Output.from_matrix("H", hr, "kg m^2", "nxn, symmetric positive "
                                                  "definite")], locals=uses(hr)),
        FunctionSpec("coriolis", "C(q, qd) from the Christoffel symbols of H.", "(3.5), (5.41)",
                     [q_arg, qd_arg], [Output.from_matrix("C", c_mat, "kg m^2/s", "nxn")],
                     locals=uses(c_mat)),
        FunctionSpec("coriolis_vector", "C(q, qd) qd" + (", by recursive Newton-Euler at "
                     "qdd = 0 without gravity." if form == "recursive" else "."), "(3.5)",
                     [q_arg, qd_arg], [Output.from_matrix("Cqd", cq, "N m", "n")],
                     locals=uses(cq)),
        FunctionSpec("inertia_dot", "dH/dt along qd" + (" (forward-mode derivative of the "
                     "composite-rigid-body recursion)." if form == "recursive" else "."),
                     "(5.41)", [q_arg, qd_arg],
                     [Output.from_matrix("Hdot", hdot, "kg m^2/s", "nxn")],
                     locals=uses(hdot)),
        FunctionSpec("gravity", "g(q) = dP/dq" + (", from the first moments of the "
                     "composite rigid bodies." if form == "recursive" else "."), "(3.5)", [q_arg],
                     [Output.from_matrix("g", g, "N m", "n")], locals=uses(g)),
        FunctionSpec("potential_energy", "Potential energy P(q) of the links in gravity.",
                     "(3.5)", [q_arg], [Output.from_matrix("P", sp.Matrix([pe]), "J", "1")]),
        FunctionSpec("friction", "Joint friction f(qd): viscous plus Coulomb, separate values "
                     "for each direction, the Coulomb step smoothed by tanh(qd/v_s).",
                     "(3.5), APPENDIX", [qd_arg], [Output.from_matrix("f", fr, "N m", "n")]),
        FunctionSpec("inverse_dynamics", f"tau = H qdd + C qd + f + g + J_r^T F_r, by "
                     f"{how['ID']}.", "(3.5)",
                     [q_arg, qd_arg, qdd_arg, f_arg],
                     [Output.from_matrix("tau", tau_id, "N m", "n")], locals=uses(tau_id)),
        FunctionSpec("forward_dynamics", "qdd = H^-1 (tau - C qd - f - g - J_r^T F_r), "
                     + fd_doc + ".", "(3.5)",
                     [q_arg, qd_arg, tau_arg, f_arg],
                     [Output.from_matrix("qdd", qdd_fd, "rad/s^2", "n")],
                     locals=uses(qdd_fd, pivots)),
        FunctionSpec("dynamics_terms", "H(q), C(q, qd) qd and g(q) in one call, what a "
                     "computed-torque controller takes each sample: one sine and cosine per "
                     "joint and one copy of the locals the three recursions share.", "(3.5)",
                     [q_arg, qd_arg],
                     [Output.from_matrix("H", hr, "kg m^2", "nxn, symmetric positive definite"),
                      Output.from_matrix("Cqd", cq, "N m", "n"),
                      Output.from_matrix("g", g, "N m", "n")],
                     locals=uses(hr, cq, g)),
    ]
    if pose is not None:       # after the Jacobians: what a Cartesian controller calls
        functions.insert(3, FunctionSpec(
                         "pose", "0_6T and J_r together, sharing the sin and cos of each joint "
                         "(what a Cartesian controller needs every sample).", "(3.1)-(3.4)", [q_arg],
                         [Output.from_matrix("T", t_pose, "m (column 4), 1", "4x4 homogeneous "
                                             "transform base <- flange"),
                          Output.from_matrix("J_r", j_pose, "m/rad (rows 1-3), 1",
                                             f"{twist}, flange frame")],
                         locals=uses(t_pose, j_pose)))
    return functions


def _tree_sum(gr: Graph, exprs):
    """The sum of ``exprs`` as a balanced tree of locals: its latency is log2(n) additions,
    not n (a C compiler may not reorder a chain of floating-point additions)."""
    terms = list(exprs)
    while len(terms) > 1:
        pairs = [terms[i:i + 2] for i in range(0, len(terms), 2)]
        terms = [gr.new(sp.Add(*p), "_sum") if len(p) == 2 else p[0] for p in pairs]
    return terms[0] if terms else sp.Integer(0)


def _with(gr: Graph, locals_, total):
    """``locals_`` and the locals ``total`` needs, in the graph's order."""
    need = {n for n, _ in locals_} | {n for n, _ in gr.needed([total])}
    if total.is_Symbol:
        need.add(total)
    return [(n, e) for n, e in gr.locals if n in need]


def _add_guards(functions, spec_ps, pivots: dict, gr: Graph) -> None:
    """Every function refuses a NaN or Inf input (or one above 1e150), and returns only
    finite outputs: a NaN, infinite or huge parameter shows in them, so one check of the
    outputs (cheaper than one of every parameter) names it.  Also refused: v_s <= 0
    wherever the smoothed Coulomb step enters (v_s < 0 would turn friction into a motor),
    a mass or armature <= 0 that the function uses, and, in the forward dynamics, an H that
    is not positive definite (a pivot of its factorisation <= 0)."""
    v_s = _sym("v_s")
    for f in functions:
        inputs = [s for a in f.inputs for s in a.symbols]
        f.guards.insert(0, Guard("INPUT_NOT_FINITE", 1, sp.Float(1e300) - sum(s**2 for s in inputs),
                                 "an input is NaN or infinite (or absurdly large)"))
        used = set().union(*(e.free_symbols for o in f.outputs for e in o.exprs),
                           *(e.free_symbols for _, e in f.locals))
        ps = [p.symbol for p in spec_ps if p.symbol in used]
        positive = [s for s in ps if s.name.startswith(("m_", "Ja_"))]
        if positive:
            f.guards.append(Guard("MASS_NOT_POSITIVE", 4, sp.Min(*positive),
                                  "parameters m_i (kg) and Ja_i (kg m^2) must be > 0"))
        if v_s in used:
            f.guards.append(Guard("V_S_NOT_POSITIVE", 2, v_s,
                                  "parameter v_s (rad/s) must be > 0"))
        if f.name in pivots:
            f.guards.append(Guard("H_NOT_POSITIVE_DEFINITE", 5, sp.Min(*pivots[f.name]),
                                  "H(q) is not positive definite (inertia parameters that "
                                  "are not a physical robot)"))
        if ps:
            # One sum that is NaN or inf if any output is.  The outputs must each enter it
            # once: C has entries x and -x, and a plain sum of all outputs cancelled them
            # symbolically (sympy turns x - x into 0 before any C is printed), so an
            # infinite pair went unseen.  Outputs that are locals (or negated locals) are
            # distinct atoms once the signs are dropped: their sum cannot cancel (n
            # operations, a tree of locals).  Other outputs enter as |e| (a bit mask each),
            # so that no term of one can cancel another's.
            outs = [e for e in dict.fromkeys(e for o in f.outputs for e in o.exprs)
                    if not e.is_number]
            if outs and all(e.is_Atom or (-e).is_Atom for e in outs):
                atoms = list(dict.fromkeys(e if e.is_Atom else -e for e in outs))
                total = _tree_sum(gr, atoms)
                f.locals = _with(gr, f.locals, total)
                total = sp.Abs(total)
            else:
                total = sp.Add(*dict.fromkeys(sp.Abs(e) for e in outs))
            f.guards.append(Guard("PARAMS_NOT_FINITE", 3,
                                  sp.Float(1e300) - total,
                                  "a parameter is NaN, infinite or so large that the result "
                                  "is not finite"))
