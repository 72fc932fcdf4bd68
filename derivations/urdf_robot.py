"""A fixed-base serial robot from its URDF, as the joint-frame chain of ``dh_recursive``.

The URDF is read by ``yourdfpy`` (the XML is its business); what it means for the dynamics
is decided here:

* the chain is the path from the root link to the tip link (``tip``; by default the one
  leaf with the most movable joints above it); its revolute, continuous and prismatic
  joints are the model's joints, in order;
* fixed joints are merged: a link joined by a fixed joint moves with its parent, its
  inertia is added to the body it hangs from (composed placements, parallel axes);
  movable joints *off* the path (a gripper's fingers) are locked at q = 0 and merged the
  same way (listed in ``URDFChain.locked``); links that do not move (the base) are dropped;
* joint i's frame is the URDF joint frame (parent link frame moved by the joint origin
  xyz, rpy) turned so that the joint axis is its z: the constant rotation A with A z =
  axis, exact for +-x, +-y, +-z.  Link i's frame is joint frame i times A^T, so link
  inertias, the next joint's origin and the flange are carried into joint frame i by A^T;
* rotation-matrix entries within 1e-9 of 0 or +-1 are made exactly 0 or +-1 (URDF rpy like
  1.57079632679 stand for pi/2); every such snap is recorded in ``URDFChain.snapped`` with
  the largest change, so that a comparison with a model that does not snap knows its size;
* inertias: the URDF <inertial> origin (xyz, rpy) and the inertia about the COM are taken
  to joint frame i: COM in joint frame i, inertia about the COM in joint frame i's axes;
* friction: <dynamics damping> as viscous (both directions), <dynamics friction> as the
  Coulomb level (+ and -); zero (and then structurally absent) where not given.

Refused, with the element named: a moving body without inertia (no <inertial>, or zero
mass and inertia), an inertia that is not positive semi-definite (the triangle inequality is
not required: lumped tables like the PUMA's break it), a negative mass, a closed loop (a link with two parent joints, or no root), a
floating base (floating or planar joints), an unsupported joint type (and mimic joints).
SI units throughout (m, rad, kg, kg m^2).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SNAP = 1e-9                 # |entry - {0, +-1}| below which a rotation entry is exact
MOVABLE = ("revolute", "continuous", "prismatic")


class URDFError(ValueError):
    """A URDF this toolchain cannot model; the message names the element."""


@dataclass
class Body:
    """A moving body (links merged), in its joint frame: mass kg, COM m, inertia about the
    COM kg m^2 (3x3, joint frame axes), and the URDF links it is made of."""
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    links: list = field(default_factory=list)
    has_inertial: bool = False


@dataclass
class URDFChain:
    name: str
    joint_names: list[str]
    kinds: list[str]            # "revolute" or "prismatic" (continuous is revolute)
    rots: list[np.ndarray]      # joint frame i-1 <- joint frame i at q_i = 0 (exact entries)
    poss: list[np.ndarray]      # origin of joint frame i in frame i-1, m
    bodies: list[Body]
    damping: list[float]        # N m s/rad (N s/m prismatic)
    friction: list[float]       # N m (N prismatic)
    tip: str
    flange_rot: np.ndarray      # last joint frame <- tip link frame
    flange_pos: np.ndarray      # m
    snapped: list[str] = field(default_factory=list)
    merged: list[str] = field(default_factory=list)
    locked: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        return len(self.kinds)


def _snap_to(r: np.ndarray, where: str, record: list, tol: float = SNAP) -> np.ndarray:
    out = np.array(r, float)
    worst = 0.0
    for target in (0.0, 1.0, -1.0):
        near = np.abs(out - target) < tol
        if near.any():
            worst = max(worst, float(np.max(np.abs(out[near] - target))))
            out[near] = target
    if worst > 0:
        record.append(f"{where}: rotation entries made exact (largest change {worst:.1e})")
    return out


def axis_rotation(axis, where: str) -> np.ndarray:
    """A with A z = axis (unit): exact signed permutations for the coordinate axes."""
    a = np.asarray(axis, float)
    norm = np.linalg.norm(a)
    if not np.isfinite(norm) or norm < 1e-12:
        raise URDFError(f"{where}: axis {list(a)} is not a direction")
    a = a / norm
    exact = {(0, 0, 1): np.eye(3), (0, 0, -1): np.diag([1.0, -1.0, -1.0]),
             (1, 0, 0): np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]]),     # Ry(pi/2)
             (-1, 0, 0): np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]),    # Ry(-pi/2)
             (0, 1, 0): np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),     # Rx(-pi/2)
             (0, -1, 0): np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])}    # Rx(pi/2)
    for key, rot in exact.items():
        if np.max(np.abs(a - np.array(key, float))) < SNAP:      # an axis, not a rotation
            return rot
    # Rodrigues: the rotation about z x a by the angle between them
    k = np.cross([0.0, 0.0, 1.0], a)
    s, c = np.linalg.norm(k), a[2]
    k = k / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def _load(path):
    import yourdfpy
    path = Path(path)
    if not path.exists():
        raise URDFError(f"{path}: no such file")
    try:
        return yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False,
                                  build_collision_scene_graph=False,
                                  load_collision_meshes=False).robot
    except Exception as err:            # yourdfpy's own parse errors, with the file named
        raise URDFError(f"{path}: not a readable URDF ({err})") from err


def _float(x, default=0.0):
    return default if x is None else float(x)


def load(path, tip: str | None = None, snap: float = SNAP) -> URDFChain:
    """The serial chain root -> ``tip`` of the URDF at ``path`` (see the module doc);
    ``snap``: the tolerance of exact rotation entries (0: take the URDF's floats as they are,
    e.g. to compare with a model that does not snap)."""
    robot = _load(path)

    def _snap(r, where, record):
        return _snap_to(r, where, record, snap)

    links = {lk.name: lk for lk in robot.links}
    parent_joint = {}
    children = {name: [] for name in links}
    for j in robot.joints:
        where = f"joint {j.name!r}"
        if j.type in ("floating", "planar"):
            raise URDFError(f"{where}: type {j.type!r} (a floating base or free body) is not "
                            "supported; hapgen models fixed-base serial chains")
        if j.type not in MOVABLE + ("fixed",):
            raise URDFError(f"{where}: unsupported joint type {j.type!r}; expected one of "
                            f"{MOVABLE + ('fixed',)}")
        for end in (j.parent, j.child):
            if end not in links:
                raise URDFError(f"{where}: link {end!r} is not defined")
        if j.child in parent_joint:
            raise URDFError(f"link {j.child!r} has two parent joints ({parent_joint[j.child].name!r}"
                            f", {j.name!r}): a closed loop, not a tree")
        parent_joint[j.child] = j
        children[j.parent].append(j)
    roots = [name for name in links if name not in parent_joint]
    if len(roots) != 1:
        raise URDFError(f"expected one root link, found {roots or 'none (a closed loop)'}")
    root = roots[0]
    # walk the tree; a link never reached sits on a loop cut off from the root
    order, todo = [], [root]
    while todo:
        name = todo.pop()
        order.append(name)
        todo.extend(j.child for j in children[name])
    if len(order) != len(links):
        lost = sorted(set(links) - set(order))
        raise URDFError(f"links {lost} are not reached from the root {root!r}: a closed loop")

    def path_to(name):
        out = []
        while name in parent_joint:
            out.append(parent_joint[name])
            name = parent_joint[name].parent
        return out[::-1]

    if tip is None:
        leaves = [name for name in links if not children[name]]
        count = {lf: sum(j.type in MOVABLE for j in path_to(lf)) for lf in leaves}
        best = max(count.values())
        tips = [lf for lf in leaves if count[lf] == best]
        if len(tips) != 1:
            raise URDFError(f"several chains with {best} movable joints end at links {tips}: "
                            "give the tip link (--tip)")
        tip = tips[0]
    if tip not in links:
        raise URDFError(f"tip link {tip!r} is not defined; links: {sorted(links)}")
    chain_joints = [j for j in path_to(tip) if j.type in MOVABLE]
    if not chain_joints:
        raise URDFError(f"no movable joint between the root {root!r} and the tip {tip!r}")
    index = {j.name: k for k, j in enumerate(chain_joints)}
    for j in chain_joints:
        if j.mimic is not None:
            raise URDFError(f"joint {j.name!r}: a mimic joint on the chain is not supported")

    snapped, merged, locked = [], [], []
    rots, poss, kinds = [None] * len(index), [None] * len(index), [None] * len(index)
    # link name -> (body index, -1 for the base; rotation and position in that joint frame)
    frame = {root: (-1, np.eye(3), np.zeros(3))}
    for name in order[1:]:
        j = parent_joint[name]
        b, r, p = frame[j.parent]
        origin = np.eye(4) if j.origin is None else np.asarray(j.origin, float)
        ro = _snap(origin[:3, :3], f"joint {j.name!r} origin", snapped)
        po = origin[:3, 3]
        if j.name in index:
            k = index[j.name]
            a = axis_rotation(j.axis if j.axis is not None else [1.0, 0, 0],
                              f"joint {j.name!r}")
            rots[k] = _snap(r @ ro @ a, f"joint {j.name!r} frame", snapped)
            poss[k] = r @ po + p
            kinds[k] = "prismatic" if j.type == "prismatic" else "revolute"
            frame[name] = (k, a.T, np.zeros(3))
        else:
            if j.type in MOVABLE:
                locked.append(j.name)
            elif b >= 0:
                merged.append(f"{name} (joint {j.name!r})")
            frame[name] = (b, _snap(r @ ro, f"link {name!r} frame", snapped), r @ po + p)

    bodies = [Body() for _ in index]
    for name in order:
        b, r, p = frame[name]
        if b < 0:
            continue                         # fixed to the base: no dynamics
        body = bodies[b]
        body.links.append(name)
        inert = links[name].inertial
        if inert is None:
            continue
        where = f"link {name!r} <inertial>"
        m = _float(inert.mass)
        ic = np.zeros((3, 3)) if inert.inertia is None else np.asarray(inert.inertia, float)
        if m < 0 or not np.isfinite(m):
            raise URDFError(f"{where}: mass {m} kg is not >= 0")
        if not np.all(np.isfinite(ic)) or np.max(np.abs(ic - ic.T)) > 0:
            raise URDFError(f"{where}: inertia is not a finite symmetric matrix")
        eig = np.linalg.eigvalsh(ic)
        if eig[0] < -1e-12 * max(eig[-1], 1e-300):
            raise URDFError(f"{where}: inertia about the centre of mass is not positive "
                            f"semi-definite (eigenvalues {eig} kg m^2)")
        body.has_inertial = True
        if m == 0 and not np.any(ic):
            continue
        origin = np.eye(4) if inert.origin is None else np.asarray(inert.origin, float)
        ri = _snap(r @ origin[:3, :3], f"{where} origin", snapped)
        c = r @ origin[:3, 3] + p
        _add(body, m, c, ri @ ic @ ri.T)
    for j, body in zip(chain_joints, bodies):
        if not body.has_inertial or (body.mass <= 0 and not np.any(body.inertia)):
            raise URDFError(f"joint {j.name!r} moves links {body.links} and none has an "
                            "<inertial> with mass or inertia: the dynamics need them")
    b, rf, pf = frame[tip]
    dyn = [j.dynamics for j in chain_joints]
    return URDFChain(
        name=robot.name, joint_names=[j.name for j in chain_joints], kinds=kinds, rots=rots,
        poss=poss, bodies=bodies,
        damping=[_float(d.damping) if d is not None else 0.0 for d in dyn],
        friction=[_float(d.friction) if d is not None else 0.0 for d in dyn],
        tip=tip, flange_rot=rf, flange_pos=pf, snapped=snapped, merged=merged, locked=locked)


def _add(body: Body, m, c, i_c):
    """Merge a rigid body (mass m at c, inertia i_c about c; m may be 0) into ``body``:
    the combined COM, and both inertias moved to it by the parallel-axis theorem."""
    c = np.asarray(c, float)
    if body.mass == 0 and not np.any(body.inertia):    # the first: its numbers as they are
        body.mass, body.com, body.inertia = m, c, np.array(i_c, float)
        return
    total = body.mass + m
    com = c if total == 0 else (body.mass * body.com + m * c) / total

    def steiner(mass, d):
        return mass * (float(d @ d) * np.eye(3) - np.outer(d, d))

    body.inertia = (body.inertia + steiner(body.mass, body.com - com)
                    + np.asarray(i_c, float) + steiner(m, c - com))
    body.mass, body.com = total, com
