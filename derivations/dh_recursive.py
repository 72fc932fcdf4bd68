"""Recursive dynamics of a revolute DH robot, derived symbolically on an expression graph.

The Lagrange model of ``dh_robot`` (H from the link Jacobians, C from the Christoffel
symbols of H, g = dP/dq) is the derivation of record: the identities are proved and
checked on it.  The functions emitted as code are the recursive forms below, which compute
the same quantities in a fraction of the operations (tests/test_recursive.py checks them
equal to the Lagrange model, exactly at rational points and to 1e-13 against 50 digits):

* ``rnea``  - recursive Newton-Euler (Luh, Walker & Paul 1980; Craig's form, as Khalil &
  Kleinfinger's customised model): tau = H qdd + C qd + g + f + J_r^T F_r;
  with qdd = 0 and g0 = 0 it is C qd, with qd = qdd = 0 it is g;
* ``crba``  - the composite-rigid-body algorithm (Walker & Orin 1982): H, armature included;
* ``aba``   - the articulated-body algorithm (Featherstone 1983): qdd without forming H;
* ``flange_acceleration`` - Jdot_r qd from the velocity and acceleration recursion.

Both DH conventions are first brought to one form, a chain of *joint frames*: frame i is
fixed to link i, its origin on joint i's axis and its z along it.  Joint i's frame is its
parent's moved by a constant placement (rotation G_i, exact for multiples of pi/2, and
offset p_i), then turned by Rz(q_i).  For the modified convention these are Craig's link
frames; for the standard one, frame i is the DH frame i-1 turned by q_i, and the link's
centre of mass and inertia are carried over from DH frame i by the constant transform
Tz(d_i) Tx(a_i) Rx(alpha_i).  In this form the placements are constant, so that

* a twist of 0 or +-pi/2 makes the rotations signed permutations (no arithmetic);
* zero lengths, masses and inertias are structural zeros (``structural_zeros``): terms with
  them are never formed;
* nothing depends on q_1 where the physics does not: gravity and joint 1's axis are both
  along z of the base, so the recursion never turns a vector by Rz(q_1)'s angle;
* sin and cos of each joint are computed once; rotations by Rz(q) of a symmetric inertia
  use the double angle (Rz J Rz^T costs 11 operations, not 45).

Every non-trivial component is a local of the shared graph (``hapgen.derivations.graph.Graph``),
with identical expressions merged, so functions share the recursion's locals and CSE in
the backend works on small expressions.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from hapgen.derivations.graph import Graph

Z = sp.Matrix([0, 0, 1])


def _sym(name):
    return sp.Symbol(name, real=True)


def structural_zeros(robot) -> dict:
    """{parameter symbol: 0} for the lengths, masses, centres of mass and inertias that are
    exactly zero in ``robot``: they are part of the robot's structure, not parameters (a
    robot with another value there is another DHRobot, derived anew)."""
    from hapgen.derivations.dh_links import AXES, INERTIA
    zeros = {}
    for i in range(robot.n):
        j = i + 1
        values = {f"a_{j}": robot.a[i], f"d_{j}": robot.d[i], f"m_{j}": robot.mass[i]}
        values.update({f"r_{j}_{ax}": robot.com[i][k] for k, ax in enumerate(AXES)})
        values.update({f"I_{j}_{c}": robot.inertia[i][k] for k, c in enumerate(INERTIA)})
        zeros.update({_sym(name): 0 for name, v in values.items() if v == 0})
    return zeros


# -- the chain in joint frames -------------------------------------------------------

@dataclass
class Joint:
    """Joint i: its frame is the parent's moved by (rot, pos), then turned by Rz(q_i)."""
    rot: sp.Matrix          # constant rotation, parent frame <- joint frame at q_i = 0
    pos: sp.Matrix          # offset of the joint frame's origin, parent frame, m
    mass: sp.Expr           # kg
    com: sp.Matrix          # centre of mass in the joint frame, m
    inertia: sp.Matrix      # about the centre of mass, joint frame axes, kg m^2
    armature: sp.Expr       # kg m^2 (kg for a prismatic joint)
    kind: str = "revolute"  # or "prismatic": the frame slides by q_i along its z instead


@dataclass
class Chain:
    joints: list[Joint]
    flange_rot: sp.Matrix   # last joint frame <- flange (DH frame n), constant
    flange_pos: sp.Matrix   # flange origin in the last joint frame, m


def _prismatic(jt: Joint) -> bool:
    return jt.kind == "prismatic"


def _offset(jt: Joint, qi):
    """The joint frame's origin in the parent frame at q_i: constant for a revolute joint,
    slid by q_i along the joint's z for a prismatic one."""
    return jt.pos + jt.rot * Z * qi if _prismatic(jt) else jt.pos


def _rx(angle):
    from hapgen.derivations.dh_links import exact_trig, rot_x
    return rot_x(*exact_trig(angle))


def _rz(angle):
    from hapgen.derivations.dh_links import exact_trig, rot_z
    return rot_z(*exact_trig(angle))


def chain(robot, zeros: dict | None = None) -> Chain:
    """``robot`` in joint frames, with its parameters as symbols (``zeros`` substituted)."""
    from hapgen.derivations.dh_links import link_inertial
    zeros = structural_zeros(robot) if zeros is None else zeros
    joints = []
    post_rot, post_pos = sp.eye(3), sp.zeros(3, 1)      # DH frame i-1 <- previous joint frame
    for i in range(robot.n):
        a, d = _sym(f"a_{i + 1}").xreplace(zeros), _sym(f"d_{i + 1}").xreplace(zeros)
        m, r, inertia = (sp.sympify(x).xreplace(zeros) for x in link_inertial(robot, i))
        offset = _rz(robot.offset[i])
        if robot.convention == "standard":
            # joint i turns DH frame i-1; link i's DH frame is that turned by
            # Tz(d) Tx(a) Rx(alpha), a constant transform of the joint frame
            rot, pos = post_rot * offset, post_pos
            q_rot, q_pos = _rx(robot.alpha[i]), sp.Matrix([a, 0, d])
        else:
            # Craig: Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(q_i) Tz(d_i); Tz(d) commutes with Rz(q)
            rx = _rx(robot.alpha[i])
            rot, pos = rx * offset, sp.Matrix([a, 0, 0]) + rx * sp.Matrix([0, 0, d])
            q_rot, q_pos = sp.eye(3), sp.zeros(3, 1)
        joints.append(Joint(rot, pos, m, q_pos + q_rot * r, q_rot * inertia * q_rot.T,
                            _sym(f"Ja_{i + 1}")))
        post_rot, post_pos = q_rot, q_pos
    return Chain(joints, post_rot, post_pos)


def axisymmetric_last_link(ch: Chain) -> bool:
    """The last link's mass centre is on its joint's axis and its inertia is symmetric
    about it (I_xx = I_yy, no products): then its dynamics do not depend on q_n, and it is
    computed in its joint frame before the turn (only the flange wrench sees q_n)."""
    jt = ch.joints[-1]
    i = jt.inertia
    return (not _prismatic(jt) and jt.com[0] == 0 and jt.com[1] == 0 and sp.expand(i[0, 0] - i[1, 1]) == 0
            and i[0, 1] == 0 and i[0, 2] == 0 and i[1, 2] == 0)


def _unturned(ch: Chain, q):
    """q with q_n = 0 where the last link is axisymmetric (Rz(0) = I: no sin, cos of q_n)."""
    return list(q[:-1]) + [0] if axisymmetric_last_link(ch) else list(q)


def _flange_wrench(b, ch: Chain, q, wrench):
    """F_r in the last joint's frame as the recursion uses it (turned by q_n if that frame
    is the unturned one): force, and moment about the frame's origin."""
    f = ch.flange_rot * sp.Matrix(wrench[:3])
    m = ch.flange_rot * sp.Matrix(wrench[3:])
    if axisymmetric_last_link(ch):
        c, s = b.cos_sin(q[-1])
        turn = sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        f, m = b.vec(turn * f), b.vec(turn * m)
        p = turn * ch.flange_pos
    else:
        f, m, p = b.vec(f), b.vec(m), ch.flange_pos
    return f, b.vec(m + _cross(p, f))


# -- building blocks on the graph ------------------------------------------------------

class Builder:
    """Locals of a Graph for vectors and matrices, with identical expressions merged and
    trivial ones (numbers, symbols, their negatives) left inline."""

    def __init__(self, graph: Graph):
        self.gr = graph
        self._memo: dict[sp.Expr, sp.Expr] = {}
        self._trig: dict = {}

    def scalar(self, e, tag=""):
        e = sp.sympify(e)
        if e.is_Atom or (e.is_Mul and len(e.args) == 2 and e.args[0].is_Number
                         and e.args[1].is_Atom):
            return e
        if e in self._memo:
            return self._memo[e]
        if -e in self._memo:
            return -self._memo[-e]
        s = self.gr.new(e, tag)
        self._memo[e] = s
        return s

    def vec(self, v, tag=""):
        return sp.Matrix([self.scalar(x, tag) for x in v])

    def mat(self, m, tag=""):
        return m.applyfunc(lambda x: self.scalar(x, tag))

    def cos_sin(self, q):
        if q not in self._trig:
            self._trig[q] = (self.scalar(sp.cos(q), "_c"), self.scalar(sp.sin(q), "_s"))
        return self._trig[q]

    # rotations by Rz(q) and the constant placement G: R = G Rz(q)
    def to_child(self, joint: Joint, q, v):
        """R^T v: a parent-frame vector in the joint's frame."""
        u = joint.rot.T * v
        if _prismatic(joint):
            return self.vec(u)
        c, s = self.cos_sin(q)
        return self.vec([c * u[0] + s * u[1], c * u[1] - s * u[0], u[2]])

    def to_parent(self, joint: Joint, q, v):
        """R v: a joint-frame vector in the parent's frame."""
        if _prismatic(joint):
            return self.vec(joint.rot * v)
        c, s = self.cos_sin(q)
        u = self.vec([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        return self.vec(joint.rot * u)

    def inertia_to_parent(self, joint: Joint, q, j):
        """R J R^T of a symmetric 3x3 J, through cos^2 q and cos q sin q: with
        d = J_xx - J_yy, (R J R^T)_xx = J_yy + d c^2 - 2 c s J_xy, _yy = J_xx - d c^2 +
        2 c s J_xy, _xy = d c s + (c^2 - s^2) J_xy (5 operations when J_xy = 0, where the
        half-sum and half-difference of the double-angle form took 10)."""
        if _prismatic(joint):
            return self.mat(joint.rot * j * joint.rot.T)
        c, s = self.cos_sin(q)
        cc = self.scalar(c * c, "_cc")
        cs = self.scalar(c * s, "_cs")
        d = self.scalar(j[0, 0] - j[1, 1])
        dcc = self.scalar(d * cc)
        xx, yy, xy = j[1, 1] + dcc, j[0, 0] - dcc, d * cs
        if j[0, 1] != 0:
            s2 = self.scalar(2 * cs, "_s2")            # sin 2q
            c2 = self.scalar(2 * cc - 1, "_c2")        # cos 2q
            off = self.scalar(j[0, 1] * s2)
            xx, yy, xy = xx - off, yy + off, xy + j[0, 1] * c2
        xx, yy, xy = self.scalar(xx), self.scalar(yy), self.scalar(xy)
        xz = self.scalar(c * j[0, 2] - s * j[1, 2])
        yz = self.scalar(s * j[0, 2] + c * j[1, 2])
        turned = sp.Matrix([[xx, xy, xz], [xy, yy, yz], [xz, yz, j[2, 2]]])
        return self.mat(joint.rot * turned * joint.rot.T)


def _cross(a, b):
    return sp.Matrix([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0]])


def _zcross(v, k):
    """v x (k z) = k (v_y, -v_x, 0)."""
    return sp.Matrix([v[1] * k, -v[0] * k, 0])


def _is_zero(v):
    return all(x == 0 for x in v)


# -- recursive Newton-Euler ------------------------------------------------------------

@dataclass
class Motion:
    """Per joint frame: angular velocity and acceleration, the origin's velocity and
    (classical) acceleration, all in the joint's own frame, and U = [dw]x + [w]x^2, the
    map from a point fixed in the link (from the origin) to its acceleration less the
    origin's (Khalil's trick: one 3x3 shared by the centre of mass and the next joint)."""
    w: list
    dw: list
    v: list
    dv: list
    U: list


def _products(b: Builder, w):
    """{(i, j): w_i w_j} for i <= j, each a local (or 0)."""
    return {(i, j): b.scalar(w[i] * w[j], "_ww") for i in range(3) for j in range(i, 3)}


def _u_matrix(b: Builder, w, dw):
    ww = _products(b, w)
    sq = {i: ww[i, i] for i in range(3)}
    return sp.Matrix([
        [-(sq[1] + sq[2]), ww[0, 1] - dw[2], ww[0, 2] + dw[1]],
        [ww[0, 1] + dw[2], -(sq[0] + sq[2]), ww[1, 2] - dw[0]],
        [ww[0, 2] - dw[1], ww[1, 2] + dw[0], -(sq[0] + sq[1])],
    ]).applyfunc(lambda e: b.scalar(e, "_U") if e != 0 else e)


def _gyroscopic(b: Builder, inertia, w):
    """w x (I w) as a linear combination of the products w_i w_j (which U already has):
    for a diagonal I it is ((I_zz - I_yy) w_y w_z, ...)."""
    ww = _products(b, w)
    out = []
    for comp in _cross(w, inertia * w):
        comp, total = sp.expand(comp), 0
        for (i, j), product in ww.items():
            monomial = sp.expand(w[i] * w[j])
            if monomial != 0:
                coeff = _coefficient(comp, monomial)
                if coeff != 0:
                    total += b.scalar(sp.factor_terms(coeff)) * product
        out.append(total)
    return sp.Matrix(out)


def _coefficient(expr, monomial):
    """Coefficient of the monomial (a product of two atoms, with a sign) in ``expr``."""
    c, atoms = monomial.as_coeff_Mul()
    return sp.Poly(expr, *sorted(atoms.free_symbols, key=str)).coeff_monomial(atoms) / c


def forward_pass(b: Builder, ch: Chain, q, qd, qdd, base_acc, velocity=False) -> Motion:
    """Velocities and accelerations from the base to the flange; ``qd``/``qdd`` may hold
    zeros (their terms vanish), ``base_acc`` is the classical acceleration of the base
    origin ([0, 0, g0] puts gravity in, as an upward acceleration of the base)."""
    w, dw = sp.zeros(3, 1), sp.zeros(3, 1)
    v, dv = sp.zeros(3, 1), sp.Matrix(base_acc)
    u = sp.zeros(3, 3)
    out = Motion([], [], [], [], [])
    for i, jt in enumerate(ch.joints):
        # the parent's origin acceleration carried to this joint's origin (parent frame)
        a_here, p = dv, _offset(jt, q[i])
        if not _is_zero(p):
            a_here = dv + u * p
            if velocity:
                v = b.vec(v + _cross(w, p))
        if velocity:
            v = b.to_child(jt, q[i], v)
        wp = b.to_child(jt, q[i], w)                  # parent's w in this frame
        dwp = b.to_child(jt, q[i], dw)
        dv = b.to_child(jt, q[i], b.vec(a_here))
        if _prismatic(jt):                            # sliding: Coriolis 2 w x v_rel
            w, dw = wp, dwp
            if velocity:
                v = b.vec(v + Z * qd[i])
            dv = b.vec(dv + 2 * _zcross(w, qd[i]) + Z * qdd[i])
        else:
            w = b.vec(wp + Z * qd[i])
            dw = b.vec(dwp + _zcross(wp, qd[i]) + Z * qdd[i])
        u = _u_matrix(b, w, dw)
        out.w.append(w)
        out.dw.append(dw)
        out.v.append(v)
        out.dv.append(dv)
        out.U.append(u)
    return out


def rnea(b: Builder, ch: Chain, q, qd, qdd, g0, wrench=None) -> list:
    """Joint torques H qdd + C qd + g + J_r^T F_r (armature in, friction not), from the
    recursion; ``wrench`` = F_r, [force; moment] the flange exerts, flange frame."""
    n = len(ch.joints)
    q_true, q = q, _unturned(ch, q)
    mo = forward_pass(b, ch, q, qd, qdd, [0, 0, g0])
    if wrench is not None:
        f, nm = _flange_wrench(b, ch, q_true, wrench)
    else:
        f, nm = sp.zeros(3, 1), sp.zeros(3, 1)
    tau = [None] * n
    for i in reversed(range(n)):
        jt = ch.joints[i]
        w, dw, dv = mo.w[i], mo.dw[i], mo.dv[i]
        # inertial force and moment (about the centre of mass) of link i
        if jt.mass != 0:
            force = b.vec(jt.mass * b.vec(dv + mo.U[i] * jt.com))
        else:
            force = sp.zeros(3, 1)
        moment = jt.inertia * dw + _gyroscopic(b, jt.inertia, w)
        if i + 1 < n:                                  # the child's wrench, in this frame
            nxt, qn = ch.joints[i + 1], q[i + 1]
            f_c = b.to_parent(nxt, qn, f)
            m_c = b.to_parent(nxt, qn, nm)
            f = b.vec(f_c + force)
            nm = b.vec(m_c + moment + _cross(jt.com, force) + _cross(_offset(nxt, qn), f_c))
        else:                                          # the flange's wrench, already here
            f_c = f
            f = b.vec(f_c + force)
            nm = b.vec(nm + moment + _cross(jt.com, force))
        tau[i] = (f[2] if _prismatic(jt) else nm[2]) + jt.armature * qdd[i]
    return tau


# -- composite rigid bodies ------------------------------------------------------------

def _about_origin(jt: Joint):
    """Mass, first moment h = m c and inertia about the joint frame's origin."""
    m, c = jt.mass, jt.com
    h = m * c
    j = jt.inertia + m * ((c.T * c)[0] * sp.eye(3) - c * c.T)
    return m, h, j


def _shift(mass, h, j, p):
    """A body's first moment and inertia, given about a point at p, taken about the origin:
    J_O = J_P - [p]x[h]x - [h]x[p]x - m [p]x^2,  h_O = h + m p."""
    if _is_zero(p):
        return h, j
    ph = (p.T * h)[0]
    pp = (p.T * p)[0]
    j_o = j + 2 * ph * sp.eye(3) - h * p.T - p * h.T + mass * (pp * sp.eye(3) - p * p.T)
    return h + mass * p, j_o


def composites(b: Builder, ch: Chain, q):
    """Mass, first moment and inertia about each joint frame's origin of the composite body
    of links i..n, in frame i's axes (the composite-rigid-body recursion)."""
    n = len(ch.joints)
    own = [_about_origin(jt) for jt in ch.joints]
    mass = [b.scalar(m) for m, _, _ in own]
    first = [b.vec(h) for _, h, _ in own]
    inert = [b.mat(j) for _, _, j in own]
    for i in reversed(range(n - 1)):                   # composite i = links i..n
        k, jt = i + 1, ch.joints[i + 1]
        h_k = b.to_parent(jt, q[k], first[k])
        j_k = b.inertia_to_parent(jt, q[k], inert[k])
        h_k, j_k = _shift(mass[k], h_k, j_k, _offset(jt, q[k]))
        mass[i] = b.scalar(mass[i] + mass[k])
        first[i] = b.vec(first[i] + h_k)
        inert[i] = b.mat(inert[i] + j_k)
    return mass, first, inert


def gravity(b: Builder, ch: Chain, q, g0) -> list:
    """g(q) from the composites' first moments: joint i holds links i..n against gravity,
    g_i = z . (h_i x a), with a = [0, 0, g0] of the base in frame i.  Exact where the
    physics has zeros: a joint whose axis is vertical gets exactly 0, and a joint that
    turns a composite about the axis its mass centre lies on never enters."""
    n = len(ch.joints)
    mass, first, _ = composites(b, ch, q)
    acc = sp.Matrix([0, 0, g0])
    out = []
    for i, jt in enumerate(ch.joints):
        acc = b.to_child(jt, q[i], acc)
        h = first[i]
        if _prismatic(jt):                             # the composite's weight along z
            out.append(b.scalar(mass[i] * acc[2]))
        else:
            out.append(b.scalar(h[0] * acc[1] - h[1] * acc[0]))
    return out


def crba(b: Builder, ch: Chain, q) -> sp.Matrix:
    """H by the composite-rigid-body algorithm; each joint's axis passes through its frame's
    origin, so H_ii is the zz entry of the composite's inertia there."""
    n = len(ch.joints)
    q = _unturned(ch, q)
    mass, first, inert = composites(b, ch, q)
    h = sp.zeros(n, n)
    for j in range(n):
        # the wrench that gives composite j a unit qdd_j from rest, about its origin
        if _prismatic(ch.joints[j]):
            h[j, j] = b.scalar(mass[j] + ch.joints[j].armature)
            f = sp.Matrix([0, 0, mass[j]])                       # m z
            m = sp.Matrix([first[j][1], -first[j][0], 0])       # h x z
        else:
            h[j, j] = b.scalar(inert[j][2, 2] + ch.joints[j].armature)
            f = sp.Matrix([-first[j][1], first[j][0], 0])          # z x h
            m = inert[j][:, 2]                                       # J z
        for k in range(j, 0, -1):                              # carried towards the base
            jt = ch.joints[k]
            f = b.to_parent(jt, q[k], f)
            m = b.vec(b.to_parent(jt, q[k], m) + _cross(_offset(jt, q[k]), f))
            h[k - 1, j] = h[j, k - 1] = f[2] if _prismatic(ch.joints[k - 1]) else m[2]
    return h


# -- articulated bodies ----------------------------------------------------------------

def _spatial_inertia(jt: Joint):
    """6x6 spatial inertia about the joint frame's origin, [angular; linear] order."""
    m, h, j = _about_origin(jt)
    hx = _skew(h)
    return sp.BlockMatrix([[j, hx], [hx.T, m * sp.eye(3)]]).as_explicit()


def _skew(v):
    return sp.Matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def aba(b: Builder, ch: Chain, q, qd, tau, g0, wrench=None):
    """qdd by the articulated-body algorithm (Featherstone), spatial vectors [w; v] about
    each joint frame's origin in its axes; gravity as an upward acceleration of the base.
    ``tau`` already has friction taken off.  Returns (qdd, pivots D_i + armature)."""
    n = len(ch.joints)

    def xf_to_child(jt, qi, m):        # motion vector, parent origin -> this origin
        w, v = m[:3, 0], m[3:, 0]
        if not _is_zero(_offset(jt, qi)):
            v = v + _cross(w, _offset(jt, qi))
        return b.vec(b.to_child(jt, qi, w).col_join(b.to_child(jt, qi, v)))

    def xf_force_to_parent(jt, qi, f):  # force [n; f] about this origin -> parent origin
        nn = b.to_parent(jt, qi, f[:3, 0])
        ff = b.to_parent(jt, qi, f[3:, 0])
        if not _is_zero(_offset(jt, qi)):
            nn = nn + _cross(_offset(jt, qi), ff)
        return b.vec(nn.col_join(ff))

    def inertia_to_parent(jt, qi, ia):  # X^T I X for the force/motion pair above
        # rotate the 3x3 blocks, then shift the origin by p: [[A, B], [B^T, C]]
        a_, b_, c_ = ia[:3, :3], ia[:3, 3:], ia[3:, 3:]
        rot = b.inertia_to_parent
        a_r, c_r = rot(jt, qi, a_), rot(jt, qi, c_)
        # B is not symmetric: R B R^T by columns
        b_r = sp.Matrix.hstack(*[b.to_parent(jt, qi, b_[:, k]) for k in range(3)])
        b_r = sp.Matrix.hstack(*[b.to_parent(jt, qi, b_r.T[:, k]) for k in range(3)]).T
        p = _offset(jt, qi)
        if not _is_zero(p):
            px = _skew(p)
            # X = [[1, 0], [-px, 1]] (motion: v_child = v + w x p = v - px w);
            # X^T I X = [[A - B px - (B px)^T + px C px ... ]]: compose explicitly
            x = sp.BlockMatrix([[sp.eye(3), sp.zeros(3)], [-px, sp.eye(3)]]).as_explicit()
            full = sp.BlockMatrix([[a_r, b_r], [b_r.T, c_r]]).as_explicit()
            return b.mat(x.T * full * x)
        return b.mat(sp.BlockMatrix([[a_r, b_r], [b_r.T, c_r]]).as_explicit())

    axes = [sp.Matrix([0, 0, 0, 0, 0, 1]) if _prismatic(jt) else sp.Matrix([0, 0, 1, 0, 0, 0])
            for jt in ch.joints]
    col = [5 if _prismatic(jt) else 2 for jt in ch.joints]     # S_i picks this row
    vel, bias_acc, art, pa = [], [], [], []
    v = sp.zeros(6, 1)
    for i, jt in enumerate(ch.joints):
        vp = xf_to_child(jt, q[i], v) if i else sp.zeros(6, 1)
        v = b.vec(vp + axes[i] * qd[i])
        # c = v x (S qd) (motion cross product); S qd = qd z (angular, or linear if sliding)
        w, lin = v[:3, 0], v[3:, 0]
        if _prismatic(jt):
            c = sp.zeros(3, 1).col_join(_zcross(w, qd[i]))
        else:
            c = _zcross(w, qd[i]).col_join(_zcross(lin, qd[i]))
        c = b.vec(c) if i else sp.zeros(6, 1)      # joint 1 turns from rest: v x Sqd = 0
        ia = _spatial_inertia(jt)
        iv = b.vec(ia * v)
        # p = v x* (I v)
        wv, lv = iv[:3, 0], iv[3:, 0]
        p = _cross(w, wv) + _cross(lin, lv)
        p = p.col_join(_cross(w, lv))
        vel.append(v)
        bias_acc.append(c)
        art.append(b.mat(ia))
        pa.append(b.vec(p))
    if wrench is not None:   # the flange's wrench on the environment loads link n
        fr = b.vec(ch.flange_rot * sp.Matrix(wrench[:3]))
        mr = b.vec(ch.flange_rot * sp.Matrix(wrench[3:]) + _cross(ch.flange_pos, fr))
        pa[-1] = b.vec(pa[-1] + mr.col_join(fr))
    u_vec, d_piv, u_sc = [None] * n, [None] * n, [None] * n
    for i in reversed(range(n)):
        jt = ch.joints[i]
        U = art[i][:, col[i]]
        d_piv[i] = b.scalar(U[col[i]] + jt.armature, "_D")
        u_sc[i] = b.scalar(tau[i] - pa[i][col[i]])
        u_vec[i] = U
        if i:
            inv = b.scalar(1 / d_piv[i], "_iD")
            ia = art[i] - U * U.T * inv
            pp = pa[i] + ia * bias_acc[i] + U * (u_sc[i] * inv)
            ia, pp = b.mat(ia), b.vec(pp)
            art[i - 1] = b.mat(art[i - 1] + inertia_to_parent(jt, q[i], ia))
            pa[i - 1] = b.vec(pa[i - 1] + xf_force_to_parent(jt, q[i], pp))
    qdd = [None] * n
    a = sp.Matrix([0, 0, 0, 0, 0, g0])
    for i, jt in enumerate(ch.joints):
        ap = b.vec(xf_to_child(jt, q[i], a) + bias_acc[i])
        qdd[i] = b.scalar((u_sc[i] - (u_vec[i].T * ap)[0]) / d_piv[i], "_qdd")
        a = b.vec(ap + axes[i] * qdd[i])
    return qdd, d_piv


# -- flange acceleration ---------------------------------------------------------------

def flange_acceleration(b: Builder, ch: Chain, q, qd) -> sp.Matrix:
    """Jdot_r qd: d/dt of J_r qd's flange-frame components at qdd = 0,
    [R^T a_F - w_F x v_F; R^T dw], no gravity."""
    n = len(ch.joints)
    mo = forward_pass(b, ch, q, qd, [0] * n, [0, 0, 0], velocity=True)
    w, dw, v, dv = mo.w[-1], mo.dw[-1], mo.v[-1], mo.dv[-1]
    p = ch.flange_pos
    if not _is_zero(p):
        v = v + _cross(w, p)
        dv = dv + _cross(dw, p) + _cross(w, b.vec(_cross(w, p)))
    rt = ch.flange_rot.T
    w_f, v_f, a_f = rt * w, b.vec(rt * v), rt * dv
    return b.vec((a_f - _cross(w_f, v_f)).col_join(rt * dw))


# -- time derivatives through the graph -------------------------------------------------

def time_derivative(b: Builder, m: sp.Matrix, rates: dict) -> sp.Matrix:
    """d/dt of ``m`` (over the graph's locals) when the symbols in ``rates`` move at the
    given rates (q -> qd): forward mode, one pass, each local's derivative a local."""
    defs = dict(b.gr.locals)
    memo = b.__dict__.setdefault("_dt", {})

    def dt(e):
        e = sp.sympify(e)
        out = 0
        for s in sorted(e.free_symbols, key=str):
            ds = rates.get(s, 0) if s not in defs else local(s)
            if ds != 0:
                out += e.diff(s) * ds
        return out

    def local(s):
        key = (s, tuple(sorted(rates.items(), key=str)))
        if key not in memo:
            memo[key] = b.scalar(dt(defs[s]), "_dt")
        return memo[key]

    return m.applyfunc(lambda e: b.scalar(dt(e)))
