"""URDF text for the tests: a standard-DH robot written as a URDF (the PUMA 560 from its DH
table), and small chains with prismatic joints, odd axes and merged links."""
from __future__ import annotations

import math


def _f(x) -> str:
    return repr(float(x))


def inertial(mass, xyz=(0, 0, 0), rpy=(0, 0, 0), six=(0.01, 0.02, 0.03, 0, 0, 0)) -> str:
    """<inertial>: six = xx yy zz xy yz xz about the COM, in the inertial frame's axes."""
    xx, yy, zz, xy, yz, xz = six
    return (f'<inertial><origin xyz="{" ".join(map(_f, xyz))}" rpy="{" ".join(map(_f, rpy))}"/>'
            f'<mass value="{_f(mass)}"/><inertia ixx="{_f(xx)}" iyy="{_f(yy)}" izz="{_f(zz)}" '
            f'ixy="{_f(xy)}" iyz="{_f(yz)}" ixz="{_f(xz)}"/></inertial>')


def link(name, body="") -> str:
    return f'<link name="{name}">{body}</link>'


def joint(name, kind, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=(0, 0, 1),
          extra="") -> str:
    limit = ('<limit effort="100" velocity="2" lower="-3" upper="3"/>'
             if kind in ("revolute", "prismatic") else "")
    ax = f'<axis xyz="{" ".join(map(_f, axis))}"/>' if kind != "fixed" else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{" ".join(map(_f, xyz))}" rpy="{" ".join(map(_f, rpy))}"/>{ax}{limit}'
            f'{extra}</joint>')


def robot(name, parts) -> str:
    return f'<?xml version="1.0"?>\n<robot name="{name}">\n' + "\n".join(parts) + "\n</robot>\n"


def dh_standard(dh) -> str:
    """A standard-DH ``DHRobot`` as a URDF: joint i turns a massless rotor link about z of
    DH frame i-1; a fixed joint Tz(d) Tx(a) Rx(alpha) carries it to DH frame i, the link
    frame with the link's inertial (merged into joint i's body when read back)."""
    assert dh.convention == "standard"
    parts = [link("base_link")]
    parent = "base_link"
    for i in range(dh.n):
        j = i + 1
        parts.append(link(f"rotor{j}"))
        parts.append(joint(f"joint{j}", "revolute", parent, f"rotor{j}", rpy=(0, 0, dh.offset[i])))
        six = dh.inertia[i]
        parts.append(link(f"link{j}", inertial(dh.mass[i], dh.com[i], six=six)))
        parts.append(joint(f"dh{j}", "fixed", f"rotor{j}", f"link{j}", xyz=(dh.a[i], 0, dh.d[i]),
                           rpy=(dh.alpha[i], 0, 0)))
        parent = f"link{j}"
    return robot(dh.name, parts)


def mixed_chain() -> str:
    """Revolute, prismatic and continuous joints with axes along -x, y and a general
    direction, origins with arbitrary rpy, a link merged through a fixed joint, inertial
    origins with rpy, an off-path prismatic finger (locked), and a fixed tool frame."""
    s = math.sqrt(1 / 3)
    six = (0.02, 0.03, 0.025, 0.001, -0.002, 0.0015)
    parts = [
        link("base", inertial(5.0)),
        link("l1", inertial(2.0, (0.05, 0.01, 0.1), (0.3, -0.2, 0.1), six)),
        joint("j1", "revolute", "base", "l1", (0.0, 0.0, 0.2), (0.0, 0.0, 0.4), (-1, 0, 0)),
        link("l2", inertial(1.5, (0.0, 0.15, 0.02), (0, 0, 0), (0.01, 0.004, 0.012, 0, 0, 0))),
        joint("j2", "prismatic", "l1", "l2", (0.1, 0.0, 0.05), (math.pi / 2, 0.0, 0.0), (0, 1, 0),
              '<dynamics damping="0.5" friction="0.2"/>'),
        link("l2b", inertial(0.4, (0.02, 0.0, 0.0), (0.0, 0.5, 0.0), (0.001, 0.002, 0.0025, 0, 0, 0))),
        joint("fix2", "fixed", "l2", "l2b", (0.0, 0.3, 0.0), (0.1, 0.2, 0.3)),
        link("l3", inertial(0.8, (0.03, -0.02, 0.04), (0, 0, 0), six)),
        joint("j3", "continuous", "l2b", "l3", (0.0, 0.05, 0.1), (-0.3, 0.7, 1.1), (s, -s, s),
              '<dynamics damping="0.1"/>'),
        link("finger", inertial(0.1, (0.0, 0.01, 0.0))),
        joint("slide", "prismatic", "l3", "finger", (0.0, 0.0, 0.05), (0, 0, 0), (1, 0, 0)),
        link("tool"),
        joint("tool_joint", "fixed", "l3", "tool", (0.0, 0.0, 0.12), (0.0, -math.pi / 2, 0.0)),
    ]
    return robot("mixed", parts)
