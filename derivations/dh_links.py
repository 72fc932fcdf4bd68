"""What the two forms of a DH robot share: the inertial parameters of a link, exact rotations.

The Lagrange form (:mod:`hapgen.derivations.dh_robot`) and the recursive form
(:mod:`hapgen.derivations.dh_recursive`) name a link's parameters alike (m_j, r_j_x..,
I_j_xx..) and turn by the same exact rotations; this module holds those pieces so that
neither form imports the other for them.
"""
from __future__ import annotations

import sympy as sp

AXES = "xyz"
INERTIA = ("xx", "yy", "zz", "xy", "yz", "xz")


def _sym(name):
    return sp.Symbol(name, real=True)


def exact_trig(angle: float):
    """cos and sin of a structural angle, exact for multiples of pi/2."""
    k = angle / (sp.pi.evalf() / 2)
    if abs(k - round(float(k))) < 1e-12:
        r = sp.pi / 2 * int(round(float(k)))
        return sp.cos(r), sp.sin(r)
    return sp.cos(sp.Float(angle, 17)), sp.sin(sp.Float(angle, 17))


def rot_z(c, s):
    return sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rot_x(c, s):
    return sp.Matrix([[1, 0, 0], [0, c, -s], [0, s, c]])


def link_inertial(robot, i: int):
    """Mass, centre of mass (3x1, link frame) and inertia (3x3) of link i (0-based) of
    ``robot`` (a DHRobot) as parameter symbols: m_j, r_j_x.., I_j_xx.. with j = i + 1."""
    j = i + 1
    m = _sym(f"m_{j}")
    r = sp.Matrix([_sym(f"r_{j}_{ax}") for ax in AXES])
    xx, yy, zz, xy, yz, xz = (_sym(f"I_{j}_{c}") for c in INERTIA)
    inertia = sp.Matrix([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    return m, r, inertia
