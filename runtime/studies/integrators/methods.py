"""The integrators of the PUMA plant, on plain numpy arrays: explicit Euler, semi-implicit
Euler, explicit midpoint and RK4 on (q, qd), and the implicit midpoint rule in canonical
coordinates (q, p) solved by fixed-point iteration (see the package docstring for why
(q, p))."""
from __future__ import annotations

import math

import numpy as np

from .settings import IMID_MAX_ITER, IMID_TOL


class IterationError(RuntimeError):
    """The implicit midpoint's fixed-point iteration did not converge."""


def euler_step(acc, q, qd, h):
    """Explicit Euler on (q, qd); ``acc(q, qd)`` is the joint acceleration."""
    return q + h * qd, qd + h * acc(q, qd)


def semi_implicit_euler_step(acc, q, qd, h):
    """Semi-implicit (symplectic) Euler: qd first, then q from the new qd.  Symplectic for
    a separable Hamiltonian (constant mass matrix); with H(q) it is not."""
    qd1 = qd + h * acc(q, qd)
    return q + h * qd1, qd1


def midpoint_step(acc, q, qd, h):
    """Explicit midpoint (2nd order)."""
    a = acc(q, qd)
    qm, vm = q + 0.5 * h * qd, qd + 0.5 * h * a
    return q + h * vm, qd + h * acc(qm, vm)


def rk4_step(acc, q, qd, h):
    """Classical RK4."""
    a1 = acc(q, qd)
    q2, v2 = q + 0.5 * h * qd, qd + 0.5 * h * a1
    a2 = acc(q2, v2)
    q3, v3 = q + 0.5 * h * v2, qd + 0.5 * h * a2
    a3 = acc(q3, v3)
    q4, v4 = q + h * v3, qd + h * a3
    a4 = acc(q4, v4)
    return (q + h / 6 * (qd + 2 * v2 + 2 * v3 + v4),
            qd + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4))


EXPLICIT = {"euler": euler_step, "semi_implicit_euler": semi_implicit_euler_step,
            "midpoint": midpoint_step, "rk4": rk4_step}


def implicit_midpoint_step(vel, force, q, p, h, guess=None, tol=IMID_TOL,
                           max_iter=IMID_MAX_ITER):
    """One implicit midpoint step of q' = vel(q, p), p' = force(q, vel(q, p)) in canonical
    coordinates (q, p): returns (q1, p1, iterations, F at the midpoint).  The stage
    Y = y_n + h/2 F(Y) is solved by fixed-point iteration from y_n + h/2 ``guess``
    (``guess`` = F at the previous midpoint; None: F(y_n), one extra evaluation)."""
    def F(qm, pm):
        v = vel(qm, pm)
        return v, force(qm, v)
    extra = 0
    if guess is None:
        guess, extra = F(q, p), 1
    dq, dp = guess
    qm, pm = q + 0.5 * h * dq, p + 0.5 * h * dp
    sq, sp = max(1.0, float(np.abs(q).max())), max(1.0, float(np.abs(p).max()))
    for it in range(1, max_iter + 1):
        dq, dp = F(qm, pm)
        qn, pn = q + 0.5 * h * dq, p + 0.5 * h * dp
        change = max(float(np.abs(qn - qm).max()) / sq, float(np.abs(pn - pm).max()) / sp)
        qm, pm = qn, pn
        if not math.isfinite(change):
            raise IterationError("implicit midpoint iteration gave a non-finite value")
        if change <= tol:
            return 2 * qm - q, 2 * pm - p, it + extra, (dq, dp)
    raise IterationError(f"implicit midpoint iteration did not converge in {max_iter} "
                         f"iterations (last change {change:.1e})")
