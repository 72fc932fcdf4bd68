"""Independent numeric reference for serial revolute robots (numpy only).

This module is a deliberately small, first-principles implementation of
forward kinematics, geometric Jacobians and the recursive Newton-Euler
algorithm (RNEA) for serial robots described by Denavit-Hartenberg tables.
It shares no code with the symbolic derivation in the project and is meant to
be used by tests as an independent check of it.

Conventions
-----------
* All joints are revolute; the joint angle is ``theta_i = q_i + offset_i``.
* ``convention="standard"`` (distal DH)::

      T_{i-1,i} = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)

  Joint i rotates about ``z_{i-1}`` (the z axis of frame i-1, through the
  origin of frame i-1).  Link i is rigidly attached to frame i, which sits at
  the *distal* end of link i.

* ``convention="modified"`` (proximal DH, Craig)::

      T_{i-1,i} = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)

  Table row i holds ``alpha[i] = alpha_{i-1}``, ``a[i] = a_{i-1}``,
  ``d[i] = d_i``, ``offset[i]``.  Joint i rotates about ``z_i`` (the z axis of
  frame i, through the origin of frame i).  Link i is rigidly attached to
  frame i, which sits at the *proximal* joint (joint i) of link i.

* ``com[i]`` and ``inertia[i]`` are expressed in link i's own frame, i.e.
  frame i for both conventions (distal frame for standard DH, proximal frame
  for modified DH).  ``inertia[i]`` is taken about the centre of mass, with
  axes parallel to frame i.
* The flange frame is frame n: ``fkine(robot, q) = T_{0,1} ... T_{n-1,n}``
  (no extra tool transform).
* ``armature[i]`` is the reflected rotor inertia ``Jm * G**2`` on the joint
  side; it contributes only ``armature[i] * qdd[i]`` to ``tau[i]`` and
  ``0.5 * armature[i] * qd[i]**2`` to the kinetic energy (no rotor gyroscopic
  coupling).
* Twists/Jacobians are ordered ``[linear velocity (3); angular velocity (3)]``
  of the flange origin; wrenches are ordered ``[force (3); moment (3)]``.

External wrench sign convention
-------------------------------
``f_ext = [f; m]`` is the wrench that the *environment exerts ON the last
link* (link n), expressed in the axes of the last frame (frame n = flange) and
with the moment taken about the origin of frame n.  With this definition

    rnea(robot, q, qd, qdd, f_ext) = H(q) qdd + C(q, qd) qd + g(q)
                                      - jacobian_tool(robot, q).T @ f_ext

i.e. a force pushing on the flange reduces the torque the motors must supply
(the joint torque that merely holds the robot static against an external
push is ``-J^T f_ext``).  Equivalently, with the same wrench expressed in base
axes (``f_base = blockdiag(R_0n, R_0n) @ f_ext``, still about the flange
origin), the term is ``- jacobian_base(robot, q).T @ f_base``.

Implementation notes
--------------------
The RNEA is written in base-frame coordinates: the outward recursion
propagates angular velocity, angular acceleration and the linear
acceleration of each joint-axis point; gravity enters as a base acceleration
of ``-g``.  The inward recursion propagates the force and moment (about the
joint-axis point) exerted on link i by link i-1; the joint torque is the
projection of that moment on the joint axis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Robot",
    "link_transforms",
    "fkine",
    "rnea",
    "mass_matrix",
    "bias",
    "gravity_torque",
    "jacobian_base",
    "jacobian_tool",
    "kinetic_energy",
    "potential_energy",
    "random_robot",
]


@dataclass
class Robot:
    """Serial revolute robot described by a DH table plus inertial data.

    Fields (n = number of joints):
      convention: "standard" or "modified".
      a, d, alpha, offset: (n,) DH parameters in m / rad (see module doc for
          the meaning of row i in each convention).
      mass: (n,) kg.
      com: (n, 3) m, centre of mass of link i in frame i.
      inertia: (n, 3, 3) kg m^2, about the COM, axes of frame i.
      armature: (n,) kg m^2, reflected motor inertia Jm*G^2 (joint side).
      gravity: (3,) m/s^2 gravitational acceleration in the base frame,
          e.g. [0, 0, -9.81].
    """

    convention: str
    a: np.ndarray
    d: np.ndarray
    alpha: np.ndarray
    offset: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray = None
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))

    def __post_init__(self):
        if self.convention not in ("standard", "modified"):
            raise ValueError("convention must be 'standard' or 'modified'")
        self.a = np.asarray(self.a, dtype=float).reshape(-1)
        n = self.a.size
        self.d = np.asarray(self.d, dtype=float).reshape(n)
        self.alpha = np.asarray(self.alpha, dtype=float).reshape(n)
        self.offset = np.asarray(self.offset, dtype=float).reshape(n)
        self.mass = np.asarray(self.mass, dtype=float).reshape(n)
        self.com = np.asarray(self.com, dtype=float).reshape(n, 3)
        self.inertia = np.asarray(self.inertia, dtype=float).reshape(n, 3, 3)
        if self.armature is None:
            self.armature = np.zeros(n)
        self.armature = np.asarray(self.armature, dtype=float).reshape(n)
        self.gravity = np.asarray(self.gravity, dtype=float).reshape(3)

    @property
    def n(self) -> int:
        return self.a.size


# ---------------------------------------------------------------------------
# elementary homogeneous transforms
# ---------------------------------------------------------------------------

def _rotz(t):
    c, s = np.cos(t), np.sin(t)
    T = np.eye(4)
    T[0, 0], T[0, 1], T[1, 0], T[1, 1] = c, -s, s, c
    return T


def _rotx(t):
    c, s = np.cos(t), np.sin(t)
    T = np.eye(4)
    T[1, 1], T[1, 2], T[2, 1], T[2, 2] = c, -s, s, c
    return T


def _transz(d):
    T = np.eye(4)
    T[2, 3] = d
    return T


def _transx(a):
    T = np.eye(4)
    T[0, 3] = a
    return T


# ---------------------------------------------------------------------------
# kinematics
# ---------------------------------------------------------------------------

def link_transforms(robot: Robot, q) -> list:
    """Return [T_{0,1}, T_{1,2}, ..., T_{n-1,n}] (each 4x4)."""
    q = np.asarray(q, dtype=float).reshape(robot.n)
    out = []
    for i in range(robot.n):
        th = q[i] + robot.offset[i]
        if robot.convention == "standard":
            T = _rotz(th) @ _transz(robot.d[i]) @ _transx(robot.a[i]) @ _rotx(robot.alpha[i])
        else:
            T = _rotx(robot.alpha[i]) @ _transx(robot.a[i]) @ _rotz(th) @ _transz(robot.d[i])
        out.append(T)
    return out


def _frames(robot: Robot, q) -> list:
    """Return [T_00 = I, T_01, ..., T_0n] (base-to-frame-i transforms)."""
    Ts = [np.eye(4)]
    for A in link_transforms(robot, q):
        Ts.append(Ts[-1] @ A)
    return Ts


def fkine(robot: Robot, q) -> np.ndarray:
    """Base-to-flange transform T_{0,n} (4x4)."""
    return _frames(robot, q)[-1]


def _joint_axes(robot: Robot, Ts):
    """Joint axes z (n,3) and points on them o (n,3), in base coordinates."""
    n = robot.n
    z = np.empty((n, 3))
    o = np.empty((n, 3))
    for i in range(n):
        k = i if robot.convention == "standard" else i + 1  # frame holding axis
        z[i] = Ts[k][:3, 2]
        o[i] = Ts[k][:3, 3]
    return z, o


def jacobian_base(robot: Robot, q) -> np.ndarray:
    """6xn geometric Jacobian of the flange origin, base coordinates.

    Rows [v; w]. Column i = [z_i x (p_n - o_i); z_i] with (z_i, o_i) the
    axis of joint i: frame i-1 for standard DH, frame i for modified DH.
    """
    Ts = _frames(robot, q)
    z, o = _joint_axes(robot, Ts)
    pn = Ts[-1][:3, 3]
    J = np.zeros((6, robot.n))
    for i in range(robot.n):
        J[:3, i] = np.cross(z[i], pn - o[i])
        J[3:, i] = z[i]
    return J


def jacobian_tool(robot: Robot, q) -> np.ndarray:
    """6xn Jacobian of the flange origin twist expressed in flange (frame n) axes."""
    R = fkine(robot, q)[:3, :3]
    J = jacobian_base(robot, q)
    return np.vstack([R.T @ J[:3], R.T @ J[3:]])


# ---------------------------------------------------------------------------
# dynamics
# ---------------------------------------------------------------------------

def rnea(robot: Robot, q, qd, qdd, f_ext=None, gravity=True) -> np.ndarray:
    """Inverse dynamics by recursive Newton-Euler.

    Parameters
    ----------
    q, qd, qdd : (n,) joint positions, velocities, accelerations.
    f_ext : optional (6,) wrench [force; moment] exerted BY THE ENVIRONMENT ON
        the last link (link n), expressed in frame n (flange) axes, moment
        about the origin of frame n.
    gravity : True -> use robot.gravity; False -> no gravity; or an explicit
        3-vector (base frame).

    Returns
    -------
    tau : (n,) joint torques satisfying
        tau = H(q) qdd + C(q,qd) qd + g(q) - jacobian_tool(robot, q).T @ f_ext
        (armature[i]*qdd[i] included in H).
    """
    n = robot.n
    q = np.asarray(q, dtype=float).reshape(n)
    qd = np.asarray(qd, dtype=float).reshape(n)
    qdd = np.asarray(qdd, dtype=float).reshape(n)
    if gravity is True:
        g = robot.gravity
    elif gravity is False or gravity is None:
        g = np.zeros(3)
    else:
        g = np.asarray(gravity, dtype=float).reshape(3)

    Ts = _frames(robot, q)
    z, o = _joint_axes(robot, Ts)
    pn = Ts[-1][:3, 3]
    Rn = Ts[-1][:3, :3]
    # points o_1..o_n, plus o_{n+1} := flange origin (where f_ext acts)
    pts = np.vstack([o, pn[None, :]])

    # link i is attached to frame i+1 in 0-based Ts indexing (frame i, 1-based)
    R = [Ts[i + 1][:3, :3] for i in range(n)]
    pc = np.array([Ts[i + 1][:3, :3] @ robot.com[i] + Ts[i + 1][:3, 3] for i in range(n)])

    # ---- outward recursion (base coordinates) ----
    w = np.zeros(3)        # angular velocity of previous link (base at rest)
    dw = np.zeros(3)       # angular acceleration of previous link
    a_o = -g.copy()        # linear acceleration of o_1 (fixed to base) incl. gravity
    W, DW, AC = [], [], []
    for i in range(n):
        w_new = w + z[i] * qd[i]
        dw = dw + z[i] * qdd[i] + np.cross(w, z[i] * qd[i])
        w = w_new
        # o_i lies on the joint axis: same acceleration for link i-1 and link i
        rc = pc[i] - pts[i]
        a_c = a_o + np.cross(dw, rc) + np.cross(w, np.cross(w, rc))
        W.append(w)
        DW.append(dw)
        AC.append(a_c)
        r_next = pts[i + 1] - pts[i]
        a_o = a_o + np.cross(dw, r_next) + np.cross(w, np.cross(w, r_next))

    # ---- inward recursion ----
    # f, nm: force / moment (about pts[i+1]) exerted on link i+1 by link i,
    # i.e. for the virtual "link n+1" = environment: minus the wrench the
    # environment exerts on link n.
    if f_ext is None:
        f = np.zeros(3)
        nm = np.zeros(3)
    else:
        fe = np.asarray(f_ext, dtype=float).reshape(6)
        f = -(Rn @ fe[:3])
        nm = -(Rn @ fe[3:])
    tau = np.zeros(n)
    for i in range(n - 1, -1, -1):
        Iw = R[i] @ robot.inertia[i] @ R[i].T
        F = robot.mass[i] * AC[i]
        N = Iw @ DW[i] + np.cross(W[i], Iw @ W[i])
        rc = pc[i] - pts[i]
        r_next = pts[i + 1] - pts[i]
        # force/moment about o_i exerted on link i by link i-1
        nm = N + np.cross(rc, F) + nm + np.cross(r_next, f)
        f = F + f
        tau[i] = nm @ z[i] + robot.armature[i] * qdd[i]
    return tau


def mass_matrix(robot: Robot, q) -> np.ndarray:
    """Joint-space inertia matrix H(q) (n x n), column i = rnea(e_i), no gravity, qd=0."""
    n = robot.n
    H = np.zeros((n, n))
    zero = np.zeros(n)
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        H[:, i] = rnea(robot, q, zero, e, gravity=False)
    return H


def bias(robot: Robot, q, qd) -> np.ndarray:
    """C(q,qd) qd + g(q) = rnea(q, qd, 0)."""
    return rnea(robot, q, qd, np.zeros(robot.n), gravity=True)


def gravity_torque(robot: Robot, q) -> np.ndarray:
    """g(q) = rnea(q, 0, 0) = dV/dq."""
    z = np.zeros(robot.n)
    return rnea(robot, q, z, z, gravity=True)


# ---------------------------------------------------------------------------
# energies (independent of the RNEA)
# ---------------------------------------------------------------------------

def kinetic_energy(robot: Robot, q, qd) -> float:
    """Sum over links of 0.5 m |v_c|^2 + 0.5 w.I w, plus 0.5 armature qd^2.

    Link velocities are built directly from the joint axes (velocity-level
    Jacobians of each COM), not from the RNEA.
    """
    n = robot.n
    qd = np.asarray(qd, dtype=float).reshape(n)
    Ts = _frames(robot, q)
    z, o = _joint_axes(robot, Ts)
    T = 0.0
    for i in range(n):
        Ri = Ts[i + 1][:3, :3]
        pc = Ri @ robot.com[i] + Ts[i + 1][:3, 3]
        v = np.zeros(3)
        w = np.zeros(3)
        for j in range(i + 1):
            v += np.cross(z[j], pc - o[j]) * qd[j]
            w += z[j] * qd[j]
        Iw = Ri @ robot.inertia[i] @ Ri.T
        T += 0.5 * robot.mass[i] * (v @ v) + 0.5 * (w @ Iw @ w)
    T += 0.5 * float(np.sum(robot.armature * qd ** 2))
    return float(T)


def potential_energy(robot: Robot, q) -> float:
    """V(q) = -sum_i m_i g . p_ci (base frame)."""
    Ts = _frames(robot, q)
    V = 0.0
    for i in range(robot.n):
        pc = Ts[i + 1][:3, :3] @ robot.com[i] + Ts[i + 1][:3, 3]
        V -= robot.mass[i] * (robot.gravity @ pc)
    return float(V)


# ---------------------------------------------------------------------------
# helper for tests
# ---------------------------------------------------------------------------

def random_robot(n: int, convention: str = "standard", rng=None) -> Robot:
    """A random, physically valid robot (positive-definite, triangle-valid inertias)."""
    rng = np.random.default_rng(rng)
    inertia = np.empty((n, 3, 3))
    for i in range(n):
        # principal moments from a random box-like body -> triangle inequality holds
        s = rng.uniform(0.05, 0.3, 3)
        m = 1.0
        Ip = m / 12.0 * np.array([s[1] ** 2 + s[2] ** 2, s[0] ** 2 + s[2] ** 2, s[0] ** 2 + s[1] ** 2])
        Qm, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        inertia[i] = Qm @ np.diag(Ip) @ Qm.T
    return Robot(
        convention=convention,
        a=rng.uniform(-0.5, 0.5, n),
        d=rng.uniform(-0.5, 0.5, n),
        alpha=rng.uniform(-np.pi, np.pi, n),
        offset=rng.uniform(-np.pi, np.pi, n),
        mass=rng.uniform(0.5, 5.0, n),
        com=rng.uniform(-0.2, 0.2, (n, 3)),
        inertia=inertia,
        armature=rng.uniform(0.0, 0.5, n),
        gravity=np.array([0.0, 0.0, -9.81]),
    )
