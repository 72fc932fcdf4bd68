"""Independent peers of the generated robot dynamics: Pinocchio, and a CasADi SX
implementation of the recursive algorithms, for any ``hapgen.derivations.dh_robot.DHRobot``.

Neither shares code with the symbolic derivation (``derivations/dh_robot.py``): both take
the DH table and the link parameters and build the robot as a kinematic tree of
revolute-z joints, as Pinocchio does.

* :func:`pinocchio_model` - the robot as a ``pinocchio.Model`` (joint placements from the
  DH table, inertias from mass / COM / inertia about the COM, ``model.armature``, gravity
  g0 along -z0, and an operational frame ``flange`` at DH frame n).  Friction is not in
  Pinocchio: :func:`friction` is the project's law in numpy, and :class:`PinocchioPeer`
  adds it, and J_r^T F_r, where inverse and forward dynamics need them.
* :func:`casadi_functions` - RNEA, C qd, g, CRBA and ABA written generically on spatial
  vectors in CasADi SX, as Featherstone and Pinocchio do them (motion [v; w], force
  [f; n], rigid inertias as (m, h = m c, I about the frame origin), articulated inertias
  6 x 6), for a parameter vector ``p`` of the names given (by default every parameter, in
  the order of ``dh_robot.params(robot)``; for a generated model, the names of its struct),
  the numbers of all others folded in.  :func:`emit_c` passes them through CasADi's C
  generator.

Conventions (those of ``dh_robot.link_transforms``): standard DH
T_{i-1,i} = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i), link i's parameters in frame i,
joint i turning about z_{i-1}; modified DH T_{i-1,i} = Rx(alpha_i) Tx(a_i) Rz(q_i +
offset_i) Tz(d_i), joint i turning about z_i.  Joint frame i of the tree is the frame that
turns with q_i: standard, F_{i-1} Rz(offset_i) Rz(q_i), and DH frame i is joint frame i
times X_i = Tz(d_i) Tx(a_i) Rx(alpha_i); modified, DH frame i itself.  SI units: m, rad,
kg, kg m^2, N, N m, s.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

# the spec functions the peers compute, with their inputs after q
FUNCTIONS = {"inverse_dynamics": ("q", "qd", "qdd", "F_r"), "coriolis_vector": ("q", "qd"),
             "gravity": ("q",), "inertia": ("q",), "forward_dynamics": ("q", "qd", "tau", "F_r")}


# -- structural geometry (shared by both peers; numbers only) ---------------------------

def _exact_cs(angle: float) -> tuple[float, float]:
    """cos, sin of a structural angle, exact (0, +-1) at multiples of pi/2 as in dh_robot."""
    k = angle / (math.pi / 2)
    if abs(k - round(k)) < 1e-12:
        return [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][int(round(k)) % 4]
    return math.cos(angle), math.sin(angle)


def _rx(angle):
    c, s = _exact_cs(angle)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _rz(angle):
    c, s = _exact_cs(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def tree(robot, a=None, d=None):
    """The robot as a chain of revolute-z joints: per joint i (0-based)
    ``(R_i, p_i, R_link_i, p_link_i)``: the placement (rotation, translation in m) of joint
    frame i in joint frame i-1 (the base for i = 0), and of DH frame i (where link i's COM
    and inertia are given) in joint frame i; plus the flange (DH frame n) in joint frame n-1.
    ``a``, ``d``: the lengths (m), default the robot's; any objects with + and * (numbers or
    CasADi SX), so that the same table serves both peers."""
    n = robot.n
    a = list(robot.a if a is None else a)
    d = list(robot.d if d is None else d)
    out = []
    for i in range(n):
        if robot.convention == "standard":
            # joint i's placement is X_{i-1} Rz(offset_i); X_{-1} = identity
            if i == 0:
                r, p = _rz(robot.offset[0]), [0.0, 0.0, 0.0]
            else:
                r, p = _rx(robot.alpha[i - 1]) @ _rz(robot.offset[i]), [a[i - 1], 0.0, d[i - 1]]
            r_link, p_link = _rx(robot.alpha[i]), [a[i], 0.0, d[i]]
        else:
            rxa = _rx(robot.alpha[i])
            r = rxa @ _rz(robot.offset[i])
            p = [a[i] + rxa[0, 2] * d[i], rxa[1, 2] * d[i], rxa[2, 2] * d[i]]  # Tx(a) Rx Tz(d)
            r_link, p_link = np.eye(3), [0.0, 0.0, 0.0]
        out.append((r, p, r_link, p_link))
    flange = (out[-1][2], out[-1][3])
    return out, flange


# -- Pinocchio ----------------------------------------------------------------------------

def _inertia_matrix(six):
    xx, yy, zz, xy, yz, xz = six
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], float)


def pinocchio_model(robot):
    """``robot`` (a DHRobot) as a ``pinocchio.Model`` with revolute-z joints ``joint1..n``,
    link inertias, ``model.armature`` (kg m^2), gravity [0, 0, -g0] (m/s^2) and an
    OP_FRAME ``flange`` at DH frame n (the frame of J_r and 0_6T)."""
    import pinocchio as pin

    model = pin.Model()
    model.name = robot.name
    joints, (rf, pf) = tree(robot)
    parent = 0
    for i, (r, p, r_link, p_link) in enumerate(joints):
        parent = model.addJoint(parent, pin.JointModelRZ(), pin.SE3(r, np.array(p, float)),
                                f"joint{i + 1}")
        inertia = pin.Inertia(robot.mass[i], np.array(robot.com[i], float),
                              _inertia_matrix(robot.inertia[i]))
        model.appendBodyToJoint(parent, inertia, pin.SE3(r_link, np.array(p_link, float)))
    model.addFrame(pin.Frame("flange", parent, pin.SE3(rf, np.array(pf, float)),
                             pin.FrameType.OP_FRAME))
    model.armature[:] = np.array(robot.armature, float)
    model.gravity.linear = np.array([0.0, 0.0, -robot.gravity])
    return model


def friction(robot, qd, v_s=None) -> np.ndarray:
    """The project's joint friction (N m) at qd (rad/s): B+ max(qd, 0) + B- min(qd, 0) +
    Tc+ max(t, 0) - Tc- min(t, 0), t = tanh(qd / v_s), v_s (rad/s) default the robot's."""
    qd = np.asarray(qd, float)
    t = np.tanh(qd / (robot.friction_velocity if v_s is None else v_s))
    return (np.array(robot.viscous_pos) * np.maximum(qd, 0)
            + np.array(robot.viscous_neg) * np.minimum(qd, 0)
            + np.array(robot.coulomb_pos) * np.maximum(t, 0)
            - np.array(robot.coulomb_neg) * np.minimum(t, 0))


class PinocchioPeer:
    """The spec's robot functions computed by Pinocchio (Python bindings) plus the
    project's friction: ``call(function, *inputs)`` returns the spec's outputs (H as n x n,
    J_r as 6 x n, 0_6T as 4 x 4, vectors as (n,))."""

    def __init__(self, robot):
        import pinocchio as pin
        self.pin, self.robot = pin, robot
        self.model = pinocchio_model(robot)
        self.data = self.model.createData()
        self.flange = self.model.getFrameId("flange")

    def jacobian(self, q) -> np.ndarray:
        """J_r (6 x n, rows [v; w], flange frame): pin.LOCAL Jacobian of the flange frame."""
        pin, m, d = self.pin, self.model, self.data
        return pin.computeFrameJacobian(m, d, np.asarray(q, float), self.flange,
                                        pin.ReferenceFrame.LOCAL).copy()

    def call(self, function: str, *inputs) -> list[np.ndarray]:
        pin, m, d, robot = self.pin, self.model, self.data, self.robot
        x = [np.asarray(v, float).reshape(-1) for v in inputs]
        q = x[0]
        zero = np.zeros(robot.n)
        if function == "inverse_dynamics":
            qd, qdd, f_r = x[1:]
            tau = pin.rnea(m, d, q, qd, qdd) + friction(robot, qd) + self.jacobian(q).T @ f_r
            return [tau]
        if function == "forward_dynamics":
            qd, tau, f_r = x[1:]
            return [pin.aba(m, d, q, qd, tau - friction(robot, qd) - self.jacobian(q).T @ f_r)]
        if function == "inertia":
            h = pin.crba(m, d, q)
            return [np.triu(h) + np.triu(h, 1).T]      # Pinocchio fills the upper triangle
        if function == "gravity":
            return [pin.computeGeneralizedGravity(m, d, q).copy()]
        if function == "coriolis_vector":
            g = m.gravity.linear.copy()
            m.gravity.linear = np.zeros(3)
            try:
                return [pin.rnea(m, d, q, x[1], zero).copy()]
            finally:
                m.gravity.linear = g
        if function == "jacobian":
            return [self.jacobian(q)]
        if function == "fkine":
            pin.framesForwardKinematics(m, d, q)
            return [d.oMf[self.flange].homogeneous.copy()]
        if function == "friction":
            return [friction(robot, x[0])]
        raise KeyError(f"function: expected one of {sorted(FUNCTIONS) + ['jacobian', 'fkine']},"
                       f" got {function!r}")


# -- CasADi SX: spatial algebra ------------------------------------------------------------
# A placement (R, p) maps child coordinates to parent: x_parent = R x_child + p.  Motion
# vectors are (v, w) (linear, angular; Pinocchio's [v; w]), forces (f, n); both about the
# frame origin.  3-vectors are SX 3 x 1, rotations SX 3 x 3.

def _ca():
    import casadi
    return casadi


def _act_motion(r, p, v, w):          # child -> parent
    ca = _ca()
    w2 = ca.mtimes(r, w)
    return ca.mtimes(r, v) + ca.cross(p, w2), w2


def _act_inv_motion(r, p, v, w):      # parent -> child
    ca = _ca()
    return ca.mtimes(r.T, v - ca.cross(p, w)), ca.mtimes(r.T, w)


def _act_force(r, p, f, n):           # child -> parent
    ca = _ca()
    f2 = ca.mtimes(r, f)
    return f2, ca.mtimes(r, n) + ca.cross(p, f2)


def _cross_motion(v1, w1, v2, w2):    # (v1, w1) x (v2, w2)
    ca = _ca()
    return ca.cross(w1, v2) + ca.cross(v1, w2), ca.cross(w1, w2)


def _cross_force(v, w, f, n):         # (v, w) x* (f, n)
    ca = _ca()
    return ca.cross(w, f), ca.cross(w, n) + ca.cross(v, f)


def _skew(x):
    ca = _ca()
    return ca.vertcat(ca.horzcat(0, -x[2], x[1]), ca.horzcat(x[2], 0, -x[0]),
                      ca.horzcat(-x[1], x[0], 0))


class _Rigid:
    """A rigid-body inertia about a frame origin: mass m (kg), first moment h = m c (kg m)
    and the rotational inertia about the origin (kg m^2), so that sums are plain sums."""

    def __init__(self, m, h, i_o):
        self.m, self.h, self.i_o = m, h, i_o

    @classmethod
    def from_com(cls, m, c, i_c):
        sc = _skew(c)
        return cls(m, m * c, i_c - m * _ca().mtimes(sc, sc))

    def apply(self, v, w):
        """The momentum (f, n) of the body moving with (v, w)."""
        ca = _ca()
        return self.m * v - ca.cross(self.h, w), ca.cross(self.h, v) + ca.mtimes(self.i_o, w)

    def act(self, r, p):
        """The same body expressed in the parent frame of placement (r, p)."""
        ca = _ca()
        rh = ca.mtimes(r, self.h)
        sp, srh = _skew(p), _skew(rh)
        i_o = (ca.mtimes([r, self.i_o, r.T]) - ca.mtimes(srh, sp) - ca.mtimes(sp, srh)
               - self.m * ca.mtimes(sp, sp))
        return _Rigid(self.m, rh + self.m * p, i_o)

    def __add__(self, other):
        return _Rigid(self.m + other.m, self.h + other.h, self.i_o + other.i_o)

    def matrix(self):
        """6 x 6 spatial inertia acting on [v; w], giving [f; n]."""
        ca = _ca()
        sh = _skew(self.h)
        return ca.vertcat(ca.horzcat(self.m * ca.SX.eye(3), -sh),
                          ca.horzcat(sh, self.i_o))


# -- CasADi SX: the robot and the algorithms -----------------------------------------------

FOLDED = ("g0", "v_s")      # what the folded models keep in their struct


def param_values(robot) -> dict:
    """{name: value} of every parameter of ``dh_robot.params(robot)`` (SI units)."""
    from hapgen.derivations import dh_robot
    return {p.name: float(p.default) for p in dh_robot.params(robot)}


class SXRobot:
    """A DHRobot with its parameters as CasADi SX: the names in ``free`` (default: all, in
    the order of ``dh_robot.params(robot)``) are the entries of ``self.p`` in that order;
    every other parameter is its number, folded in."""

    def __init__(self, robot, free=None):
        ca = _ca()
        self.robot = robot
        values = param_values(robot)
        free = list(values) if free is None else list(free)
        unknown = [k for k in free if k not in values]
        if unknown:
            raise KeyError(f"free: {unknown} are not parameters of {robot.name}; expected "
                           f"names of dh_robot.params(robot), e.g. {list(values)[:4]}")
        self.param_names = free
        self.p = ca.SX.sym("p", len(free))
        sym = {name: self.p[k] for k, name in enumerate(free)}
        self._get = lambda name: sym[name] if name in sym else ca.SX(values[name])
        n = robot.n
        g = self._get
        self.a = [g(f"a_{j}") for j in range(1, n + 1)]
        self.d = [g(f"d_{j}") for j in range(1, n + 1)]
        joints, (rf, pf) = tree(robot, self.a, self.d)
        self.joints = []
        for i, (r, p, r_link, p_link) in enumerate(joints):
            j = i + 1
            m = g(f"m_{j}")
            c = ca.vertcat(*[g(f"r_{j}_{ax}") for ax in "xyz"])
            xx, yy, zz, xy, yz, xz = (g(f"I_{j}_{k}") for k in ("xx", "yy", "zz", "xy", "yz", "xz"))
            i_c = ca.vertcat(ca.horzcat(xx, xy, xz), ca.horzcat(xy, yy, yz), ca.horzcat(xz, yz, zz))
            body = _Rigid.from_com(m, c, i_c).act(ca.SX(r_link), ca.vertcat(*p_link))
            self.joints.append((ca.SX(r), ca.vertcat(*p), body))
        self.flange = (ca.SX(rf), ca.vertcat(*pf))
        self.armature = [g(f"Ja_{j}") for j in range(1, n + 1)]
        self.g0 = g("g0")

    def friction(self, qd):
        ca, g = _ca(), self._get
        out = []
        for i in range(self.robot.n):
            j = i + 1
            t = ca.tanh(qd[i] / g("v_s"))
            out.append(g(f"B_pos_{j}") * ca.fmax(qd[i], 0) + g(f"B_neg_{j}") * ca.fmin(qd[i], 0)
                       + g(f"Tc_pos_{j}") * ca.fmax(t, 0) - g(f"Tc_neg_{j}") * ca.fmin(t, 0))
        return ca.vertcat(*out)

    def placements(self, q):
        """Placement (R, p) of joint frame i in joint frame i-1 at q: R_i Rz(q_i), p_i."""
        ca = _ca()
        out = []
        for i, (r, p, _) in enumerate(self.joints):
            c, s = ca.cos(q[i]), ca.sin(q[i])
            rz = ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
            out.append((ca.mtimes(r, rz), p))
        return out

    def _flange_force(self, f_r):
        """F_r ([force; moment] at the flange, flange axes) in joint frame n."""
        return _act_force(*self.flange, f_r[0:3], f_r[3:6])

    def rnea(self, q, qd, qdd, f_r=None, gravity=True, armature=True):
        """tau = M qdd + b (N m), Featherstone's RNEA; gravity as a base acceleration +g0 z;
        F_r (the wrench the flange exerts) enters as a force on the last body."""
        ca = _ca()
        n = self.robot.n
        zero = ca.SX.zeros(3, 1)
        ez = ca.SX([0, 0, 1])
        v, w = zero, zero
        a_v = self.g0 * ez if gravity else zero
        a_w = zero
        xs = self.placements(q)
        forces = []
        for i, ((r, p), (_, _, body)) in enumerate(zip(xs, self.joints)):
            v, w = _act_inv_motion(r, p, v, w)
            w = w + ez * qd[i]
            a_v, a_w = _act_inv_motion(r, p, a_v, a_w)
            cv, cw = _cross_motion(v, w, zero, ez * qd[i])
            a_v, a_w = a_v + cv, a_w + cw + ez * qdd[i]
            f1, n1 = body.apply(a_v, a_w)
            hv, hw = body.apply(v, w)
            f2, n2 = _cross_force(v, w, hv, hw)
            forces.append([f1 + f2, n1 + n2])
        if f_r is not None:
            ff, fn = self._flange_force(f_r)
            forces[-1] = [forces[-1][0] + ff, forces[-1][1] + fn]
        tau = [None] * n
        for i in reversed(range(n)):
            f, m = forces[i]
            tau[i] = m[2] + (self.armature[i] * qdd[i] if armature else 0)
            if i > 0:
                pf, pm = _act_force(*xs[i], f, m)
                forces[i - 1] = [forces[i - 1][0] + pf, forces[i - 1][1] + pm]
        return ca.vertcat(*tau)

    def inverse_dynamics(self, q, qd, qdd, f_r):
        return self.rnea(q, qd, qdd, f_r) + self.friction(qd)

    def coriolis_vector(self, q, qd):
        ca = _ca()
        return self.rnea(q, qd, ca.SX.zeros(self.robot.n, 1), gravity=False)

    def gravity(self, q):
        ca = _ca()
        z = ca.SX.zeros(self.robot.n, 1)
        return self.rnea(q, z, z)

    def crba(self, q):
        """H (kg m^2) by the composite-rigid-body algorithm, armature on the diagonal."""
        ca = _ca()
        n = self.robot.n
        xs = self.placements(q)
        comp = [body for _, _, body in self.joints]
        h = [[None] * n for _ in range(n)]
        zero, ez = ca.SX.zeros(3, 1), ca.SX([0, 0, 1])
        for i in reversed(range(n)):
            f, m = comp[i].apply(zero, ez)            # composite inertia times S_i
            for j in range(i, -1, -1):
                h[j][i] = h[i][j] = m[2] + (self.armature[i] if j == i else 0)
                if j > 0:
                    f, m = _act_force(*xs[j], f, m)
            if i > 0:
                comp[i - 1] = comp[i - 1] + comp[i].act(*xs[i])
        return ca.vertcat(*[ca.horzcat(*row) for row in h])

    def aba(self, q, qd, tau, f_r=None):
        """qdd (rad/s^2) by the articulated-body algorithm, armature in D_i; tau is the
        joint torque net of friction; F_r as in :meth:`rnea`."""
        ca = _ca()
        n = self.robot.n
        xs = self.placements(q)
        zero, ez = ca.SX.zeros(3, 1), ca.SX([0, 0, 1])
        s = ca.SX([0, 0, 0, 0, 0, 1])
        v, w = zero, zero
        ia, pa, c = [], [], []
        for i, ((r, p), (_, _, body)) in enumerate(zip(xs, self.joints)):
            v, w = _act_inv_motion(r, p, v, w)
            w = w + ez * qd[i]
            cv, cw = _cross_motion(v, w, zero, ez * qd[i])
            c.append(ca.vertcat(cv, cw))
            hv, hw = body.apply(v, w)
            bf, bn = _cross_force(v, w, hv, hw)
            ia.append(body.matrix())
            pa.append(ca.vertcat(bf, bn))
        if f_r is not None:
            ff, fn = self._flange_force(f_r)
            pa[-1] = pa[-1] + ca.vertcat(ff, fn)
        u_vec, d_inv, u_sc = [None] * n, [None] * n, [None] * n
        for i in reversed(range(n)):
            u_vec[i] = ca.mtimes(ia[i], s)
            d_inv[i] = 1 / (ca.mtimes(s.T, u_vec[i]) + self.armature[i])
            u_sc[i] = tau[i] - ca.mtimes(s.T, pa[i])
            if i > 0:
                i_a = ia[i] - ca.mtimes(u_vec[i], u_vec[i].T) * d_inv[i]
                p_a = pa[i] + ca.mtimes(i_a, c[i]) + u_vec[i] * (u_sc[i] * d_inv[i])
                xm = _x_motion_inv(*xs[i])         # X* Ia X^-1 = X^-T Ia X^-1
                ia[i - 1] = ia[i - 1] + ca.mtimes([xm.T, i_a, xm])
                pf, pm = _act_force(*xs[i], p_a[0:3], p_a[3:6])
                pa[i - 1] = pa[i - 1] + ca.vertcat(pf, pm)
        acc = ca.vertcat(self.g0 * ez, zero)
        qdd = [None] * n
        for i in range(n):
            av, aw = _act_inv_motion(*xs[i], acc[0:3], acc[3:6])
            acc = ca.vertcat(av, aw) + c[i]
            qdd[i] = (u_sc[i] - ca.mtimes(u_vec[i].T, acc)) * d_inv[i]
            acc = acc + s * qdd[i]
        return ca.vertcat(*qdd)

    def forward_dynamics(self, q, qd, tau, f_r):
        return self.aba(q, qd, tau - self.friction(qd), f_r)


def _x_motion_inv(r, p):
    """6 x 6 matrix of the motion action parent -> child on [v; w]."""
    ca = _ca()
    return ca.vertcat(ca.horzcat(r.T, -ca.mtimes(r.T, _skew(p))),
                      ca.horzcat(ca.SX.zeros(3, 3), r.T))


def casadi_functions(robot, name: str, free=None) -> dict:
    """{spec function: casadi.Function ``<name>_<function>_peer``}, inputs as the spec's
    (q, qd, ... as column vectors) then ``p`` (the parameters named in ``free``, see
    :class:`SXRobot`), one output with the spec's name and shape (H n x n; CasADi stores it
    column-major, H is symmetric)."""
    ca = _ca()
    sx = SXRobot(robot, free)
    n = robot.n
    args = {"q": ca.SX.sym("q", n), "qd": ca.SX.sym("qd", n), "qdd": ca.SX.sym("qdd", n),
            "tau": ca.SX.sym("tau", n), "F_r": ca.SX.sym("F_r", 6)}
    outs = {"inverse_dynamics": ("tau", sx.inverse_dynamics),
            "coriolis_vector": ("Cqd", sx.coriolis_vector), "gravity": ("g", sx.gravity),
            "inertia": ("H", sx.crba), "forward_dynamics": ("qdd", sx.forward_dynamics)}
    fns = {}
    for fname, inputs in FUNCTIONS.items():
        out_name, method = outs[fname]
        x = [args[k] for k in inputs]
        fns[fname] = ca.Function(f"{name}_{fname}_peer", [*x, sx.p], [method(*x)],
                                 [*inputs, "p"], [out_name])
    return fns


def arithmetic_ops(fn) -> int:
    """Instructions of an SX Function that compute something (not inputs, outputs or
    constants): the counterpart of sympy's count_ops for our C."""
    ca = _ca()
    skip = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER}
    return sum(1 for k in range(fn.n_instructions()) if fn.instruction_id(k) not in skip)


def emit_c(fns: dict, out_dir: Path, basename: str) -> tuple[Path, Path]:
    """CasADi's C for ``fns`` (casadi_real double, CasADi's calling convention
    ``int f(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int
    mem)``) into ``out_dir/<basename>.{c,h}``."""
    ca = _ca()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cg = ca.CodeGenerator(f"{basename}.c", {"with_header": True, "casadi_real": "double"})
    for f in fns.values():
        cg.add(f)
    cg.generate(str(out_dir) + "/")
    return out_dir / f"{basename}.c", out_dir / f"{basename}.h"


class CasadiPeer:
    """The SX peers through CasADi (``route='vm'``: the Functions themselves; or
    ``library``: their generated C compiled, via ``casadi.external``), with the spec's output
    shapes; ``params``: the parameter vector (default: the robot's values)."""

    def __init__(self, robot, name: str, free=None, library: Path | None = None):
        ca = _ca()
        self.robot, self.fns = robot, casadi_functions(robot, name, free)
        if library is not None:
            self.fns = {k: ca.external(f.name(), str(library)) for k, f in self.fns.items()}
        values = param_values(robot)
        self.p = np.array([values[k] for k in (values if free is None else free)])

    def call(self, function: str, *inputs) -> list[np.ndarray]:
        n = self.robot.n
        res = np.array(self.fns[function](*[np.asarray(x, float).reshape(-1) for x in inputs],
                                           self.p).full())
        return [res.reshape(n, n).T if function == "inertia" else res.reshape(-1)]


def main(argv=None) -> int:
    """``python3 -m hapgen.codegen.bench.peers [--out DIR]``: emit the C of both PUMA peers (the
    parameters of the puma560 and of the puma560_folded struct) into DIR (default
    build/peers) and print their operation counts."""
    import argparse

    from hapgen.derivations import puma560

    from hapgen.codegen.paths import BUILD
    ap = argparse.ArgumentParser(prog="hapgen.codegen.bench.peers", description=main.__doc__)
    ap.add_argument("--out", type=Path, default=BUILD / "peers")
    args = ap.parse_args(argv)
    from hapgen.codegen import handle
    for model in ("puma560", "puma560_folded"):
        free = [p.name for p in handle.spec(model).params]
        fns = casadi_functions(puma560.robot(), model, free)
        c, h = emit_c(fns, args.out, f"peers_{model}")
        counts = ", ".join(f"{k} {arithmetic_ops(f)}" for k, f in fns.items())
        print(f"{c} (+ {h.name}): arithmetic SX operations: {counts}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
