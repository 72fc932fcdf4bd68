"""Kane's method for rigid bodies that move with one reference frame D.

Kane & Levinson (1985), the method of thesis section 3.2: for generalized speeds u_r,

    F*_r + F_r = 0,   F*_r = sum_b  v_b,r . (-m_b a_b) + w_b,r . T*_b,
                      F_r  = sum_b  v_b,r . F_b      + w_b,r . M_b,
    T*_b = -(I_b alpha_b + w_b x I_b w_b),

with v_b,r = d v_b / d u_r and w_b,r = d w_b / d u_r the partial velocities of the mass
centre and the partial angular velocities.  The vocabulary is sympy.physics.mechanics':
``mass_matrix`` M and ``forcing`` f with M du/dt = f.

Why our own small implementation rather than ``KanesMethod``: the orientation enters only
through the direction cosines of D, so we keep it as a rotation-matrix symbol
``rot`` = ^F R^D with d rot/dt = rot [w_D]x.  The generated functions then take the
rotation matrix, and the same code serves the thesis' ZYX Euler angles (3.44) and a
singularity-free quaternion.

Vectors are kept as the thesis writes them, part in F components and part in D components
(``Vec``): a dot product of two D parts then never produces rot^T rot, which is the identity
only up to rounding.  Angular velocities are in D components, central inertias constant in
D axes (the axle, and wheels
that are axisymmetric about i_D: a wheel turning about i_D relative to D leaves its
inertia in D axes unchanged).  Constraints are imposed the Kane way: the caller writes
each body's velocities in terms of the *independent* speeds of a mode (u = C u_i), and the
partial velocities with respect to those speeds eliminate the workless constraint forces.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp


def skew(w) -> sp.Matrix:
    """[w]x, so that skew(w) * v = w x v."""
    return sp.Matrix([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


@dataclass
class Vec:
    """A vector as F components plus D components: the vector is f + rot d."""
    f: sp.Matrix
    d: sp.Matrix

    @classmethod
    def in_f(cls, m):
        return cls(sp.Matrix(m), sp.zeros(3, 1))

    @classmethod
    def in_d(cls, m):
        return cls(sp.zeros(3, 1), sp.Matrix(m))

    def __add__(self, o):
        return Vec(self.f + o.f, self.d + o.d)

    def __neg__(self):
        return Vec(-self.f, -self.d)

    def __sub__(self, o):
        return self + (-o)

    def scale(self, c):
        return Vec(c * self.f, c * self.d)

    def diff(self, s):
        return Vec(self.f.diff(s), self.d.diff(s))

    def dot(self, o, rot) -> sp.Expr:
        return (self.f.dot(o.f) + self.d.dot(o.d) + self.f.dot(rot * o.d)
                + o.f.dot(rot * self.d))

    def in_frame_f(self, rot) -> sp.Matrix:
        return self.f + rot * self.d


@dataclass
class Body:
    name: str
    mass: sp.Expr
    inertia: sp.Matrix           # central inertia dyadic, D axes (constant in D)
    velocity: Vec                # of the mass centre
    angular_velocity: sp.Matrix  # D components
    force: Vec                   # resultant applied force through the mass centre
    moment: sp.Matrix            # applied moment, D components


class TimeDerivative:
    """d/dt of expressions in the direction cosines ``rot``, the speeds and other symbols."""

    def __init__(self, rot: sp.Matrix, omega_d: sp.Matrix, rates: dict):
        self.rot = rot
        self.omega_d = omega_d
        rot_dot = rot * skew(omega_d)
        self.rates = {rot[i]: rot_dot[i] for i in range(9)}
        self.rates.update(rates)

    def __call__(self, expr):
        if isinstance(expr, Vec):     # D parts: d/dt of the components plus w_D x d
            return Vec(self(expr.f), self(expr.d) + self.omega_d.cross(expr.d))
        expr = sp.sympify(expr)
        if isinstance(expr, sp.MatrixBase):
            return expr.applyfunc(self)
        free = expr.free_symbols
        return sum((expr.diff(s) * r for s, r in self.rates.items() if s in free), sp.S.Zero)


def angular_acceleration(body: Body, dt: TimeDerivative) -> sp.Matrix:
    """alpha_b in D components: d/dt of the D components plus w_D x w_b (transport)."""
    w = body.angular_velocity
    return dt(w) + dt.omega_d.cross(w)


def kane(bodies: list[Body], speeds, speed_rates, dt: TimeDerivative):
    """Kane's equations for ``speeds``: returns (mass_matrix, forcing), M du/dt = f.

    ``speed_rates`` are the symbols standing for d(speeds)/dt in ``dt``; M = -dF*/du_dot
    and f = F + F*|_(du/dt = 0), since F* is linear in the speed rates."""
    n = len(speeds)
    f_star = sp.zeros(n, 1)
    f_act = sp.zeros(n, 1)
    for b in bodies:
        a = dt(b.velocity)
        alpha = angular_acceleration(b, dt)
        w = b.angular_velocity
        t_star = -(b.inertia * alpha + w.cross(b.inertia * w))
        r_star = a.scale(-b.mass)
        for r, u in enumerate(speeds):
            v_r = b.velocity.diff(u)
            w_r = w.diff(u)
            f_star[r] += v_r.dot(r_star, dt.rot) + w_r.dot(t_star)
            f_act[r] += v_r.dot(b.force, dt.rot) + w_r.dot(b.moment)
    f_star = f_star.applyfunc(sp.expand)
    mass = -f_star.jacobian(sp.Matrix(speed_rates))
    zero = {s: 0 for s in speed_rates}
    forcing = (f_act + f_star.xreplace(zero)).applyfunc(sp.expand)
    return mass.applyfunc(sp.expand), forcing


def kinetic_energy(bodies: list[Body], rot) -> sp.Expr:
    return sp.expand(sum((b.mass * b.velocity.dot(b.velocity, rot)
                          + b.angular_velocity.dot(b.inertia * b.angular_velocity)) / 2
                         for b in bodies))
