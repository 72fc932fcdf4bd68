"""The spec of a URDF robot (``urdf_robot.load``): the functions of ``dh_robot.robot_spec``
from the same recursions (``dh_robot.recursive_dynamics`` on the joint-frame chain, the
same FunctionSpecs and guards), with FK and the flange Jacobians composed along the chain,
plus the derivatives of the dynamics (``dynamics_derivatives``).

Parameters (struct): per joint i the mass m_i, centre of mass r_i_{x,y,z} and inertia about
it I_i_{xx,...} of the body it moves (merged links, joint frame i), armature Ja_i,
friction B_pos_i, B_neg_i, Tc_pos_i, Tc_neg_i, and g0, v_s.  Those that are exactly zero are
structural (absent); the joint placements are structural numbers.  Folded: only g0, v_s.

The registry of URDF models is ``derivations/urdf_models.toml`` (written by
``hapgen add-model``); each model's URDF is copied to ``derivations/urdf/<name>.urdf`` so
that its generated code depends on a file of the repository.
"""
from __future__ import annotations

import tomllib
from pathlib import Path
from types import SimpleNamespace

import sympy as sp

from hapgen.derivations import dh_recursive as rec
from hapgen.derivations import dh_robot, dynamics_derivatives, urdf_robot
from hapgen.derivations.graph import Graph
from hapgen.derivations.spec import Param

HERE = Path(__file__).resolve().parent
REGISTRY = HERE / "urdf_models.toml"
URDF_DIR = HERE / "urdf"
AXES = "xyz"
INERTIA = dh_robot.INERTIA


def _sym(name):
    return sp.Symbol(name, real=True)


def _num(x: float):
    """A structural number: exact 0, +-1 (snapped rotations), else a 17-digit Float."""
    x = float(x)
    return sp.Integer(int(x)) if x in (0.0, 1.0, -1.0) else sp.Float(x, 17)


def _mat(a):
    return sp.Matrix(a.shape[0], a.shape[1] if a.ndim > 1 else 1,
                     [_num(v) for v in a.reshape(-1)])


def params(uc: urdf_robot.URDFChain, gravity=9.81, friction_velocity=1e-3) -> list[Param]:
    out = []
    unit_i = {"revolute": ("N m s/rad", "N m", "kg m^2"), "prismatic": ("N s/m", "N", "kg")}
    for i, body in enumerate(uc.bodies):
        j, link = i + 1, ", ".join(body.links)
        out.append(Param(f"m_{j}", "kg", f"mass moved by joint {j} ({link})", body.mass))
        for k, ax in enumerate(AXES):
            out.append(Param(f"r_{j}_{ax}", "m", f"centre of mass of body {j}, {ax} in joint "
                             f"frame {j}", float(body.com[k])))
        ii = body.inertia
        six = (ii[0, 0], ii[1, 1], ii[2, 2], ii[0, 1], ii[1, 2], ii[0, 2])
        for comp, v in zip(INERTIA, six):
            out.append(Param(f"I_{j}_{comp}", "kg m^2", f"inertia of body {j} about its centre "
                             f"of mass, {comp} in joint frame {j} axes", float(v)))
    for i, kind in enumerate(uc.kinds):
        j, (visc, coul, arm) = i + 1, unit_i[kind]
        out.append(Param(f"Ja_{j}", arm, f"armature (reflected motor inertia) of joint {j}", 0.0))
        out.append(Param(f"B_pos_{j}", visc, f"viscous friction of joint {j}, qd > 0 (URDF "
                         "damping)", uc.damping[i]))
        out.append(Param(f"B_neg_{j}", visc, f"viscous friction of joint {j}, qd < 0",
                         uc.damping[i]))
        out.append(Param(f"Tc_pos_{j}", coul, f"Coulomb friction of joint {j}, qd > 0 (URDF "
                         "friction, >= 0)", uc.friction[i]))
        out.append(Param(f"Tc_neg_{j}", coul, f"Coulomb friction of joint {j}, qd < 0 (<= 0)",
                         -uc.friction[i]))
    out.append(Param("g0", "m/s^2", "gravitational acceleration along -z of the base frame",
                     gravity))
    out.append(Param("v_s", "rad/s", "joint speed over which the Coulomb friction rises "
                     "(tanh(qd/v_s)); must be > 0", friction_velocity))
    return out


def numbers(uc, folded: bool) -> tuple[list[Param], dict]:
    """(the struct's parameters, {symbol: number} for the structural zeros and, folded,
    every other parameter but g0 and v_s)."""
    ps = params(uc)
    zeros = {p.symbol: sp.Integer(0) for p in ps if p.default == 0 and p.name not in ("g0", "v_s")}
    kept = [p for p in ps if p.symbol not in zeros]
    if folded:
        sub = dict(zeros)
        sub.update({p.symbol: sp.Float(p.default, 17) for p in kept if p.name not in ("g0", "v_s")})
        return [p for p in kept if p.name in ("g0", "v_s")], sub
    return kept, zeros


def chain(uc, values: dict) -> rec.Chain:
    """``uc`` as a ``dh_recursive.Chain``, its inertial parameters as symbols with
    ``values`` substituted."""
    joints = []
    for i, kind in enumerate(uc.kinds):
        j = i + 1
        m = _sym(f"m_{j}")
        com = sp.Matrix([_sym(f"r_{j}_{ax}") for ax in AXES])
        xx, yy, zz, xy, yz, xz = (_sym(f"I_{j}_{c}") for c in INERTIA)
        inertia = sp.Matrix([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        joints.append(rec.Joint(_mat(uc.rots[i]), _mat(uc.poss[i]), m.xreplace(values),
                                com.xreplace(values), inertia.xreplace(values),
                                _sym(f"Ja_{j}").xreplace(values), kind))
    return rec.Chain(joints, _mat(uc.flange_rot), _mat(uc.flange_pos))


def kinematics(ch: rec.Chain, q, g0):
    """(0_nT of the flange, J_0, J_r, potential energy) composed along the chain."""
    r, o = sp.eye(3), sp.zeros(3, 1)
    cols, pe = [], 0
    for jt, qi in zip(ch.joints, q):
        o = o + r * jt.pos
        r = r * jt.rot
        z = r[:, 2]
        if jt.kind == "prismatic":
            o = o + z * qi
            cols.append((z, None))
        else:
            cols.append((z, o))
            c, s = sp.cos(qi), sp.sin(qi)
            r = r * sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        pe += jt.mass * g0 * (o + r * jt.com)[2]
    p = o + r * ch.flange_pos
    rf = r * ch.flange_rot
    jv = sp.Matrix.hstack(*[z if org is None else z.cross(p - org) for z, org in cols])
    jw = sp.Matrix.hstack(*[sp.zeros(3, 1) if org is None else z for z, org in cols])
    t = rf.row_join(p).col_join(sp.Matrix([[0, 0, 0, 1]]))
    return t, jv.col_join(jw), (rf.T * jv).col_join(rf.T * jw), pe


def spec(uc, name: str, doc: str, source: str, folded: bool = False,
         derivatives: bool = True):
    """Every function of ``dh_robot.robot_spec`` for the URDF chain ``uc`` (and, with
    ``derivatives``, the partial derivatives of the inverse and forward dynamics)."""
    from hapgen.derivations.spec import Argument, FunctionSpec, ModelSpec, Output

    n = uc.n
    mixed = "prismatic" in uc.kinds
    unit = {"": "rad", "d": "rad/s", "dd": "rad/s^2", "tau": "N m"}
    if mixed:
        unit = {"": "rad or m", "d": "rad/s or m/s", "dd": "rad/s^2 or m/s^2",
                "tau": "N m or N"}
    kinds = ", ".join(f"{k} {jn}" for k, jn in zip(uc.kinds, uc.joint_names))
    q_arg = Argument("q", (n,), unit[""], f"joint positions ({kinds})")
    qd_arg = Argument("qd", (n,), unit["d"], "joint velocities")
    qdd_arg = Argument("qdd", (n,), unit["dd"], "joint accelerations")
    tau_arg = Argument("tau", (n,), unit["tau"], "joint torques (forces, prismatic)")
    f_arg = Argument("F_r", (6,), "N, N m", "wrench [force; moment] the flange exerts on its "
                     "environment, in the flange frame (3.5)")
    q, qd, qdd, tau, f_r = (a.symbols for a in (q_arg, qd_arg, qdd_arg, tau_arg, f_arg))
    spec_ps, values = numbers(uc, folded)
    ch = chain(uc, values)
    g0 = _sym("g0")
    t06, j0, jr, pe = kinematics(ch, q, g0)
    fr = dh_robot.friction(SimpleNamespace(n=n), qd).xreplace(values)

    gr = Graph("w")
    jrr = sp.Matrix(6, n, gr.add(list(jr)))
    pose = dh_robot.pose_on_graph(gr, t06, jr)
    (hr, c_mat, hdot, cq, g, jdot_qd, tau_id, qdd_fd, pivots,
     fd_doc) = dh_robot.recursive_dynamics(gr, ch, q, qd, qdd, tau, f_r, fr, "ldl")
    functions = dh_robot.chain_functions(gr, "recursive", (q_arg, qd_arg, qdd_arg, tau_arg, f_arg),
                                         t06, j0, jrr, jdot_qd, hr, c_mat, cq, hdot, g, pe, fr,
                                         tau_id, qdd_fd, pivots, fd_doc, pose)
    guard_pivots = {"forward_dynamics": pivots}
    if derivatives:
        extra, piv = dynamics_derivatives.function_specs(
            gr, ch, (q_arg, qd_arg, qdd_arg, tau_arg, f_arg), fr, values)
        functions += extra
        guard_pivots["forward_dynamics_derivatives"] = piv
    dh_robot._add_guards(functions, spec_ps, guard_pivots, gr)
    notes = uc.snapped + [f"merged: {m}" for m in uc.merged] + [f"locked at 0: {j}"
                                                                for j in uc.locked]
    if notes:
        doc = doc + " URDF reading: " + "; ".join(notes) + "."
    return ModelSpec(name=name, doc=doc, source=source, params=spec_ps, functions=functions)


# -- the registry --------------------------------------------------------------------

def registry() -> dict:
    """{model name: {"urdf": path, "tip": link or None, "folded": bool, "source": str}}."""
    if not REGISTRY.exists():
        return {}
    data = tomllib.loads(REGISTRY.read_text())
    out = {}
    for name, entry in data.items():
        urdf = HERE.parent / entry["urdf"]          # relative to the repository (or absolute)
        out[name] = {"urdf": urdf, "tip": entry.get("tip"), "folded": entry.get("folded", True),
                     "source": entry.get("source", str(entry["urdf"])),
                     "derivatives": entry.get("derivatives", True)}
    return out


def derive(name: str, folded: bool = False):
    entry = registry()[name]
    uc = urdf_robot.load(entry["urdf"], entry["tip"])
    full = f"{name}_folded" if folded else name
    what = ("with the parameter values folded in (g0 and v_s stay in the struct)" if folded
            else "(parameters in the struct)")
    doc = (f"{uc.name} from its URDF ({Path(entry['urdf']).name}, tip {uc.tip}): kinematics, "
           f"recursive dynamics and their derivatives {what}.")
    return spec(uc, full, doc, entry["source"], folded=folded, derivatives=entry["derivatives"])


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


def register(name: str, urdf, tip: str | None = None, folded: bool = True,
             derivatives: bool = True) -> urdf_robot.URDFChain:
    """Check that ``urdf`` reads as a chain (``urdf_robot.load``, which raises a URDFError
    naming the element otherwise), copy it to ``derivations/urdf/<name>.urdf`` and enter it
    in the registry (replacing an entry of the same name)."""
    import re
    import shutil
    if not re.fullmatch(r"[a-z][a-z0-9_]*", name) or name.endswith("_folded"):
        raise urdf_robot.URDFError(f"model name {name!r}: expected lower-case letters, digits "
                                   "and _, starting with a letter, not ending in _folded")
    uc = urdf_robot.load(urdf, tip)
    URDF_DIR.mkdir(exist_ok=True)
    copy = URDF_DIR / f"{name}.urdf"
    if Path(urdf).resolve() != copy.resolve():
        shutil.copyfile(urdf, copy)
    entries = tomllib.loads(REGISTRY.read_text()) if REGISTRY.exists() else {}
    root = HERE.parent
    where = copy.relative_to(root) if copy.resolve().is_relative_to(root) else copy
    entries[name] = {"urdf": str(where), "tip": uc.tip, "folded": folded,
                     "source": entries.get(name, {}).get("source", str(Path(urdf).name)),
                     "derivatives": derivatives}
    lines = ["# URDF models (read by codegen/models.py; written by `hapgen add-model NAME "
             "--urdf FILE`).",
             "# urdf: the copy in this repository; tip: the flange link; folded: also emit "
             "NAME_folded;", "# derivatives: also the derivatives of the dynamics.", ""]
    for key, entry in entries.items():
        lines.append(f"[{key}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in entry.items() if v is not None]
        lines.append("")
    REGISTRY.write_text("\n".join(lines))
    return uc
