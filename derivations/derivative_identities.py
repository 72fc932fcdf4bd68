"""Numeric identity checks of the dynamics' derivatives (URDF models): against central
differences of the generated inverse and forward dynamics (tolerance 1e-6, relative), and
dqdd/dtau H = I exactly (1e-12)."""
from __future__ import annotations

import numpy as np

from hapgen.derivations.identities import NumericIdentity
from hapgen.derivations.robot_identities import FD, IDENTITIES, _call, _rel, samples  # noqa: F401

H_STEP = 1e-6


def _jac(f, x, h=H_STEP):
    """Central-difference Jacobian of f at x, column k = df/dx_k."""
    return np.stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(len(x))], axis=1)


def r_dtau(ev, s):
    dq, dqd = ev.call("inverse_dynamics_derivatives", s.q, s.qd, s.qdd, s.F, params=s.params)
    fq = _jac(lambda q: _call(ev, "inverse_dynamics", q, s.qd, s.qdd, s.F, s=s), s.q)
    fv = _jac(lambda v: _call(ev, "inverse_dynamics", s.q, v, s.qdd, s.F, s=s), s.qd)
    return max(_rel(dq - fq, np.abs(fq).max() + 1.0), _rel(dqd - fv, np.abs(fv).max() + 1.0))


def r_dqdd(ev, s):
    tau = _call(ev, "inverse_dynamics", s.q, s.qd, s.qdd, s.F, s=s)
    fq, fv, finv = ev.call("forward_dynamics_derivatives", s.q, s.qd, tau, s.F, params=s.params)
    rq = _jac(lambda q: _call(ev, "forward_dynamics", q, s.qd, tau, s.F, s=s), s.q)
    rv = _jac(lambda v: _call(ev, "forward_dynamics", s.q, v, tau, s.F, s=s), s.qd)
    rt = _jac(lambda t: _call(ev, "forward_dynamics", s.q, s.qd, t, s.F, s=s), tau)
    return max(_rel(a - b, np.abs(b).max() + 1.0) for a, b in ((fq, rq), (fv, rv), (finv, rt)))


def r_minv(ev, s):
    finv = ev.call("forward_dynamics_derivatives", s.q, s.qd, np.zeros(len(s.q)), s.F,
                   params=s.params)[2]
    h = _call(ev, "inertia", s.q, s=s)
    return _rel(finv @ h - np.eye(len(s.q)), np.ones(1))


DERIVATIVE_IDENTITIES = [
    NumericIdentity("dtau/dq, dtau/dqd (central differences)", "(3.5)", r_dtau, FD),
    NumericIdentity("dqdd/dq, dqdd/dqd, dqdd/dtau (central differences)", "(3.5)", r_dqdd, FD),
    NumericIdentity("dqdd/dtau H = I", "(3.5)", r_minv, 1e-12),
]


def checks_of(name: str):
    """(identities, sampler) of the URDF model ``name`` (the key of
    ``derivations/urdf_models.toml``): the robot identities at states of its size, and the
    derivative ones where the model has the derivative functions."""
    from hapgen.derivations import urdf_model, urdf_robot
    entry = urdf_model.registry()[name]
    n = urdf_robot.load(entry["urdf"], entry["tip"]).n
    ids = list(IDENTITIES) + (DERIVATIVE_IDENTITIES if entry["derivatives"] else [])
    return ids, lambda n_points, seed: samples(n_points, seed, n=n)
