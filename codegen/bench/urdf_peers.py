"""Independent peers of the URDF models (``derivations/urdf_model.py``): Pinocchio loading
the very same URDF file, and the CasADi SX recursions of ``codegen/bench/peers.py`` on the chain.

* :class:`PinocchioURDF` - ``pin.buildModelFromUrdf`` of the model's URDF; the joints that
  ``urdf_robot`` locks (off the root -> tip path) locked at 0 by ``pin.buildReducedModel``;
  with ``snap`` (default), the rotation entries of the joint and frame placements within
  1e-9 of 0 or +-1 made exact as ``urdf_robot`` does (without it: the URDF's floats).
  Friction (the project's law, from the URDF's damping / friction) and J_r^T F_r are added
  where the inverse and forward dynamics need them; the derivatives are Pinocchio's
  ``computeRNEADerivatives`` / ``computeABADerivatives`` with the friction's derivative.
* :func:`sx_chain` - a ``peers.SXRobot`` on the URDF chain (revolute joints), the
  parameters named by the generated struct free, so that :func:`casadi_functions` (RNEA,
  C qd, g, CRBA, ABA, and their Jacobians by CasADi's AD) run through CasADi's C.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from hapgen.codegen.bench import peers


def friction_robot(uc, params: dict | None = None):
    """The URDF chain's friction parameters in the shape ``peers.friction`` reads."""
    p = params or {}
    n = uc.n
    get = (lambda name, i, default: p.get(f"{name}_{i + 1}", default))
    return SimpleNamespace(
        n=n, viscous_pos=[get("B_pos", i, uc.damping[i]) for i in range(n)],
        viscous_neg=[get("B_neg", i, uc.damping[i]) for i in range(n)],
        coulomb_pos=[get("Tc_pos", i, uc.friction[i]) for i in range(n)],
        coulomb_neg=[get("Tc_neg", i, -uc.friction[i]) for i in range(n)],
        friction_velocity=p.get("v_s", 1e-3))


def friction_derivative(fr, qd) -> np.ndarray:
    """diag(d f_i / d qd_i) of ``peers.friction`` for ``fr`` (viscous_pos, ..., as a
    DHRobot has them); at qd = 0 the mean of both sides."""
    qd = np.asarray(qd, float)
    t = np.tanh(qd / fr.friction_velocity)
    sg = np.sign(qd)
    bp, bn = np.array(fr.viscous_pos), np.array(fr.viscous_neg)
    tp, tn = np.array(fr.coulomb_pos), np.array(fr.coulomb_neg)
    return np.diag((bp + bn) / 2 + (bp - bn) / 2 * sg + (1 - t**2) / fr.friction_velocity
                   * ((tp - tn) / 2 + (tp + tn) / 2 * sg))


def _snap(r):
    r = np.array(r, float)
    for target in (0.0, 1.0, -1.0):
        r[np.abs(r - target) < 1e-9] = target
    return r


class PinocchioURDF:
    """The spec functions of a URDF model computed by Pinocchio from the URDF file."""

    def __init__(self, urdf, uc, snap: bool = True):
        import pinocchio as pin
        self.pin, self.uc = pin, uc
        model = pin.buildModelFromUrdf(str(urdf))
        if uc.locked:
            model = pin.buildReducedModel(model, [model.getJointId(j) for j in uc.locked],
                                          pin.neutral(model))
        if [model.names[i] for i in range(1, model.njoints)] != uc.joint_names:
            raise ValueError(f"Pinocchio's joints {list(model.names)[1:]} are not the chain "
                             f"{uc.joint_names}")
        if snap:
            for i in range(1, model.njoints):
                m = model.jointPlacements[i]
                model.jointPlacements[i] = pin.SE3(_snap(m.rotation), m.translation)
            for k in range(len(model.frames)):
                fr = model.frames[k]
                fr.placement = pin.SE3(_snap(fr.placement.rotation), fr.placement.translation)
                model.frames[k] = fr
        model.gravity.linear = np.array([0.0, 0.0, -9.81])
        self.model, self.data = model, model.createData()
        self.flange = model.getFrameId(uc.tip)
        self.fr = friction_robot(uc)
        self._nq = [model.joints[i].nq for i in range(1, model.njoints)]

    def config(self, q):
        """Pinocchio's configuration of joint positions q: (cos, sin) for a continuous
        (unbounded) joint."""
        out = []
        for qi, nq in zip(np.asarray(q, float), self._nq):
            out += [np.cos(qi), np.sin(qi)] if nq == 2 else [qi]
        return np.array(out)

    def jacobian(self, q, frame=None):
        pin = self.pin
        frame = pin.ReferenceFrame.LOCAL if frame is None else frame
        return pin.computeFrameJacobian(self.model, self.data, self.config(q),
                                        self.flange, frame).copy()

    def _fext(self, q, f_r):
        """The flange's wrench on its environment as Pinocchio's external forces: the
        environment exerts -F_r on the tip body (joint n), at the flange frame."""
        pin = self.pin
        pin.framesForwardKinematics(self.model, self.data, self.config(q))
        frame = self.model.frames[self.flange]
        fext = [pin.Force.Zero() for _ in range(self.model.njoints)]
        fext[frame.parentJoint] = -frame.placement.act(pin.Force(np.asarray(f_r, float)))
        return fext

    def _dfriction(self, qd):
        return friction_derivative(self.fr, qd)

    def call(self, function: str, *inputs) -> list[np.ndarray]:
        pin, m, d = self.pin, self.model, self.data
        x = [np.asarray(v, float).reshape(-1) for v in inputs]
        n = self.uc.n
        if function in ("friction",):
            return [peers.friction(self.fr, x[0])]
        q_in, q = x[0], self.config(x[0])
        sym = (lambda a: np.triu(a) + np.triu(a, 1).T)
        if function == "inverse_dynamics":
            qd, qdd, f_r = x[1:]
            return [pin.rnea(m, d, q, qd, qdd, self._fext(q_in, f_r)).copy()
                    + peers.friction(self.fr, qd)]
        if function == "forward_dynamics":
            qd, tau, f_r = x[1:]
            return [pin.aba(m, d, q, qd, tau - peers.friction(self.fr, qd),
                            self._fext(q_in, f_r)).copy()]
        if function == "inverse_dynamics_derivatives":
            qd, qdd, f_r = x[1:]
            pin.computeRNEADerivatives(m, d, q, qd, qdd, self._fext(q_in, f_r))
            return [d.dtau_dq.copy(), d.dtau_dv.copy() + self._dfriction(qd)]
        if function == "forward_dynamics_derivatives":
            qd, tau, f_r = x[1:]
            pin.computeABADerivatives(m, d, q, qd, tau - peers.friction(self.fr, qd),
                                      self._fext(q_in, f_r))
            minv = sym(d.Minv)
            return [d.ddq_dq.copy(), d.ddq_dv.copy() - minv @ self._dfriction(qd), minv]
        if function == "inertia":
            return [sym(pin.crba(m, d, q))]
        if function == "gravity":
            return [pin.computeGeneralizedGravity(m, d, q).copy()]
        if function == "coriolis_vector":
            g = m.gravity.linear.copy()
            m.gravity.linear = np.zeros(3)
            try:
                return [pin.rnea(m, d, q, x[1], np.zeros(n)).copy()]
            finally:
                m.gravity.linear = g
        if function == "jacobian":
            return [self.jacobian(q_in)]
        if function == "jacobian_base":
            return [self.jacobian(q_in, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)]
        if function == "fkine":
            pin.framesForwardKinematics(m, d, q)
            return [d.oMf[self.flange].homogeneous.copy()]
        raise KeyError(f"function {function!r}: no Pinocchio counterpart")


FUNCTIONS = {**peers.FUNCTIONS, "inverse_dynamics_derivatives": ("q", "qd", "qdd", "F_r"),
             "forward_dynamics_derivatives": ("q", "qd", "tau", "F_r")}


class SXChain(peers.SXRobot):
    """``peers.SXRobot`` on a URDF chain: joint placements from ``urdf_robot``, each body's
    inertia in its joint frame; the parameters in ``free`` are the entries of ``self.p``."""

    def __init__(self, uc, free=None):
        import casadi as ca
        from hapgen.derivations import urdf_model
        if "prismatic" in uc.kinds:
            raise NotImplementedError("the SX peer has revolute joints only")
        values = {p.name: float(p.default) for p in urdf_model.params(uc)}
        free = list(values) if free is None else list(free)
        self.robot = SimpleNamespace(n=uc.n, name=uc.name)
        self.param_names = free
        self.p = ca.SX.sym("p", len(free))
        sym = {name: self.p[k] for k, name in enumerate(free)}
        g = self._get = lambda name: sym[name] if name in sym else ca.SX(values[name])
        self.joints = []
        for i in range(uc.n):
            j = i + 1
            c = ca.vertcat(*[g(f"r_{j}_{ax}") for ax in "xyz"])
            xx, yy, zz, xy, yz, xz = (g(f"I_{j}_{k}") for k in ("xx", "yy", "zz", "xy", "yz", "xz"))
            i_c = ca.vertcat(ca.horzcat(xx, xy, xz), ca.horzcat(xy, yy, yz), ca.horzcat(xz, yz, zz))
            body = peers._Rigid.from_com(g(f"m_{j}"), c, i_c)
            self.joints.append((ca.SX(uc.rots[i]), ca.SX(uc.poss[i]), body))
        self.flange = (ca.SX(uc.flange_rot), ca.SX(uc.flange_pos))
        self.armature = [g(f"Ja_{j}") for j in range(1, uc.n + 1)]
        self.g0 = g("g0")


def casadi_functions(uc, name: str, free=None) -> dict:
    """{function: casadi.Function ``<name>_<function>_peer``} as ``peers.casadi_functions``,
    plus the derivatives: the Jacobians of the SX RNEA (+ friction) in q and qd and of the
    SX ABA in q, qd and tau, by CasADi's algorithmic differentiation."""
    import casadi as ca
    sx = SXChain(uc, free)
    n = uc.n
    a = {"q": ca.SX.sym("q", n), "qd": ca.SX.sym("qd", n), "qdd": ca.SX.sym("qdd", n),
         "tau": ca.SX.sym("tau", n), "F_r": ca.SX.sym("F_r", 6)}
    exprs = {"inverse_dynamics": [sx.inverse_dynamics(a["q"], a["qd"], a["qdd"], a["F_r"])],
             "coriolis_vector": [sx.coriolis_vector(a["q"], a["qd"])],
             "gravity": [sx.gravity(a["q"])], "inertia": [sx.crba(a["q"])],
             "forward_dynamics": [sx.forward_dynamics(a["q"], a["qd"], a["tau"], a["F_r"])]}
    tau = exprs["inverse_dynamics"][0]
    qdd = exprs["forward_dynamics"][0]
    exprs["inverse_dynamics_derivatives"] = [ca.jacobian(tau, a["q"]), ca.jacobian(tau, a["qd"])]
    exprs["forward_dynamics_derivatives"] = [ca.jacobian(qdd, a["q"]), ca.jacobian(qdd, a["qd"]),
                                             ca.jacobian(qdd, a["tau"])]
    fns = {}
    for fname, inputs in FUNCTIONS.items():
        x = [a[k] for k in inputs]
        fns[fname] = ca.Function(f"{name}_{fname}_peer", [*x, sx.p], exprs[fname],
                                 [*inputs, "p"], [f"out{k}" for k in range(len(exprs[fname]))])
    return fns
