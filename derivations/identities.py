"""Identity checks: symbolic proofs on the derivation, numeric checks on any backend.

Each numeric identity is a residual function evaluated at seeded random points
through an evaluator (see ``codegen/evaluate.py``), so the same check runs on the
sympy expressions, on our compiled C and on CasADi.  A residual is a worst-case
absolute error of a quantity of order one; it passes when it is <= its
tolerance.  The checks are written against the *meaning* of each function
(projector, nullspace, closest point), never against another output of the same
code path, so a wrong model fails them (see tests/test_identities.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

# the pieces every identity module shares, re-exported here (the checks' public API)
from hapgen.derivations.identity_core import (TOL, NumericIdentity, Result,  # noqa: F401
                                              run_numeric, symbolic_zero)

GATE_POINTS = {"torus": 200}   # points per identity in the gate of `hapgen regenerate`
GATE_POINTS_DEFAULT = 20


# -- sampling -----------------------------------------------------------------

@dataclass
class TorusSample:
    params: dict
    theta: np.ndarray     # (2,)
    x_r: np.ndarray       # (3,) a point with a unique nearest point
    v: np.ndarray         # (6,) an arbitrary vector
    offset: float         # signed normal offset, |offset| < min(L2, L1 - L2)


def torus_samples(n: int, seed: int = 20001) -> list[TorusSample]:
    """Random ring tori and points: L1 in [0.1, 1] m, 0 < L2 < 0.9 L1, any base point,
    theta anywhere in (-pi, pi]^2, x_r anywhere in a box three times the torus size
    but at least 1 mm from the axis and the centre circle."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        l1 = rng.uniform(0.1, 1.0)
        l2 = rng.uniform(0.02, 0.9) * l1
        c = rng.uniform(-1.0, 1.0, 3)
        d = rng.uniform(-1.5, 1.5, 3) * (l1 + l2)
        rho = np.hypot(d[0], d[2])
        if rho < 1e-3 or np.hypot(rho - l1, d[1]) < 1e-3:
            continue
        out.append(TorusSample(
            params={"L1": l1, "L2": l2, "x_C": c[0], "y_C": c[1], "z_C": c[2]},
            theta=rng.uniform(-np.pi, np.pi, 2), x_r=c + d, v=rng.normal(size=6),
            offset=rng.uniform(-0.95, 0.95) * min(l2, l1 - l2)))
    return out


# -- residuals of the torus model ---------------------------------------------

def _mat(ev, fn, *args, params):
    return ev.call(fn, *args, params=params)


def _S(ev, s):
    return _mat(ev, "null_space_filter", s.theta, params=s.params)[0]


def _surface_point(ev, s):
    """A point at signed normal distance s.offset from E(theta), and E, R_v there."""
    e = _mat(ev, "position", s.theta, params=s.params)[0]
    rv = _mat(ev, "frame", s.theta, params=s.params)[0]
    return e + s.offset * rv[:, 2], e, rv


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def r_symmetric(ev, s):
    S = _S(ev, s)
    return np.abs(S - S.T).max()


def r_idempotent(ev, s):
    S = _S(ev, s)
    return np.abs(S @ S - S).max()


def r_psd(ev, s):
    return max(0.0, -np.linalg.eigvalsh(_S(ev, s)).min())


def r_rank(ev, s):
    """Singular values of a rank-(6-m) orthogonal projector are 6-m ones and m zeros."""
    sv = np.sort(np.linalg.svd(_S(ev, s), compute_uv=False))
    m = 2
    return max(np.abs(sv[:m]).max(), np.abs(sv[m:] - 1).max())


def r_bounded(ev, s):
    S = _S(ev, s)
    return max(0.0, (np.linalg.norm(S @ s.v) - np.linalg.norm(s.v)) / np.linalg.norm(s.v))


def r_annihilates_jv(ev, s):
    S = _S(ev, s)
    jv = _mat(ev, "jacobian", s.theta, params=s.params)[0]
    return np.abs(S @ jv).max() / max(1.0, np.abs(jv).max())


def r_s_plus_s_je(ev, s):
    theta, x_vd, rv, S, je = _mat(ev, "impedance_terms", s.x_r, params=s.params)
    return np.abs(S + S @ je).max()


def r_s_plus_je_t_s(ev, s):
    theta, x_vd, rv, S, je = _mat(ev, "impedance_terms", s.x_r, params=s.params)
    return np.abs(S + je.T @ S).max()


def r_s_plus_s_je_separate(ev, s):
    """(5.47) with S from null_space_filter(closest_point(x_r)) and J_e from error_jacobian."""
    theta = _mat(ev, "closest_point", s.x_r, params=s.params)[0]
    S = _mat(ev, "null_space_filter", theta, params=s.params)[0]
    je = _mat(ev, "error_jacobian", s.x_r, params=s.params)[0]
    return np.abs(S + S @ je).max()


def r_sx_closed_form(ev, s):
    """S_x (5.33) is diag(1/(1+(L1+L2 cos th2)^2), 1/(1+L2^2), 1): symmetric positive
    definite of rank 3, as (5.34)-(5.40) claim.  Checked against that hand-derived form."""
    S = _S(ev, s)
    a = s.params["L1"] + s.params["L2"] * np.cos(s.theta[1])
    expected = np.diag([1 / (1 + a * a), 1 / (1 + s.params["L2"] ** 2), 1.0])
    sx = S[:3, :3]
    return np.abs(sx - expected).max() + max(0.0, -np.linalg.eigvalsh(sx).min())


def r_spring_unfiltered(ev, s):
    """At the nearest point the error De = R_v^T (x_vd - x_r) is normal to the torus,
    so De = [0 0 e_z 0 0 0] and S De = De: the spring term of (5.11) passes S unchanged."""
    theta, x_vd, rv, S, je = _mat(ev, "impedance_terms", s.x_r, params=s.params)
    de = np.concatenate([rv.T @ (x_vd - s.x_r), np.zeros(3)])
    scale = max(1.0, np.linalg.norm(de))
    return max(np.abs(de[:2]).max(), np.abs(S @ de - de).max()) / scale


def r_closest_point_fixed(ev, s):
    """theta(E(theta) + d k2(theta)) = theta for |d| < min(L2, L1 - L2), inside and
    outside the tube (a larger outward d at the inner equator crosses the axis)."""
    x, _, _ = _surface_point(ev, s)
    theta = _mat(ev, "closest_point", x, params=s.params)[0]
    return np.abs(_wrap(theta - s.theta)).max()


def r_nearest_is_normal(ev, s):
    """x_r - x_vd is parallel to the normal k2 at the nearest point (3.131)."""
    theta, x_vd, rv, S, je = _mat(ev, "impedance_terms", s.x_r, params=s.params)
    d = s.x_r - x_vd
    return np.linalg.norm(np.cross(d, rv[:, 2])) / max(1.0, np.linalg.norm(d))


def r_jvr_inverts_tangent(ev, s):
    """On the torus, J_vr dE/dtheta = I (the closest-point map inverts E)."""
    x, e, rv = _surface_point(ev, s.__class__(s.params, s.theta, s.x_r, s.v, 0.0))
    jvr = _mat(ev, "closest_point_jacobian", e, params=s.params)[0]
    jv = _mat(ev, "jacobian", s.theta, params=s.params)[0]
    de_dtheta = rv @ jv[:3, :]          # F-frame tangents
    return np.abs(jvr @ de_dtheta - np.eye(2)).max()


def r_je_singular_on_torus(ev, s):
    """On the torus J_e J_v = 0: J_e is singular there, so the J_e^-T of (5.45)/(5.54)
    does not exist at the equilibrium."""
    _, e, _ = _surface_point(ev, s.__class__(s.params, s.theta, s.x_r, s.v, 0.0))
    je = _mat(ev, "error_jacobian", e, params=s.params)[0]
    jv = _mat(ev, "jacobian", s.theta, params=s.params)[0]
    return np.abs(je @ jv).max() / max(1.0, np.abs(jv).max())


def r_frame_orthonormal(ev, s):
    rv = _mat(ev, "frame", s.theta, params=s.params)[0]
    return max(np.abs(rv.T @ rv - np.eye(3)).max(), abs(np.linalg.det(rv) - 1))


TORUS_IDENTITIES = [
    NumericIdentity("R_v orthonormal, det 1", "(3.121)", r_frame_orthonormal),
    NumericIdentity("S symmetric", "(5.6)", r_symmetric),
    NumericIdentity("S idempotent: S S = S", "(5.6)", r_idempotent),
    NumericIdentity("S positive semidefinite", "(5.6)", r_psd),
    NumericIdentity("rank S = 6 - m (singular values 0 or 1)", "(5.33)", r_rank),
    NumericIdentity("|S v| <= |v|", "(5.6)", r_bounded),
    NumericIdentity("S J_v = 0", "(5.50)-(5.52)", r_annihilates_jv),
    NumericIdentity("S + S J_e = 0", "(5.47), (5.53)", r_s_plus_s_je),
    NumericIdentity("S + S J_e = 0 (separate functions)", "(5.47)", r_s_plus_s_je_separate),
    NumericIdentity("S + J_e^T S = 0", "(5.54)", r_s_plus_je_t_s),
    NumericIdentity("S_x = diag(1/(1+a^2), 1/(1+L2^2), 1) > 0", "(5.34)-(5.40)",
                    r_sx_closed_form),
    NumericIdentity("S De = De (spring term is normal)", "(5.11), (5.29)", r_spring_unfiltered),
    NumericIdentity("x_r - x_vd parallel to k2", "(3.131)", r_nearest_is_normal),
    NumericIdentity("theta(E(theta) + d k2) = theta, |d| < min(L2, L1-L2)", "(3.135)", r_closest_point_fixed),
    NumericIdentity("J_vr dE/dtheta = I on the torus", "(3.136)", r_jvr_inverts_tangent),
    NumericIdentity("J_e J_v = 0 on the torus (J_e singular)", "(5.45)", r_je_singular_on_torus),
]


# -- symbolic proofs ----------------------------------------------------------

def torus_symbolic(null_space_filter=None) -> list[Result]:
    """Proofs by sympy on the derivation itself (residual 0 means proved).

    ``null_space_filter`` (J_v -> S) replaces the derivation's filter, so a test can
    show that the proofs fail for a wrong one."""
    from hapgen.derivations import torus as t

    th = t.THETA.symbols
    jv = t.jacobian(th)
    S = (null_space_filter or t.null_space_filter)(jv)
    X = sp.Matrix(2, 3, sp.symbols("X0:6", real=True))   # any closest-point Jacobian
    rv = t.frame(th)
    je = t.error_jacobian(jv, X, rv)
    a = t.L1 + t.L2 * sp.cos(th[1])
    xr = t.X_R.symbols
    theta_r = t.closest_point(xr)
    trig = t.trig_at_closest_point(xr, th)
    e_r = t.position(th).subs(trig)
    k2_r = rv[:, 2].subs(trig)

    zero = symbolic_zero

    def normal_condition():
        cross = (sp.Matrix(xr) - e_r).cross(k2_r)
        return zero(cross.applyfunc(sp.radsimp))

    def trig_consistent():
        # the algebraic cos/sin of theta(x_r) are those of the atan2 angles
        return zero([sp.cos(theta_r[0]) - trig[sp.cos(th[0])],
                     sp.sin(theta_r[0]) - trig[sp.sin(th[0])],
                     sp.cos(theta_r[1]) - trig[sp.cos(th[1])],
                     sp.sin(theta_r[1]) - trig[sp.sin(th[1])]])

    proofs = [
        ("S symmetric", "(5.6)", lambda: zero(S - S.T)),
        ("S idempotent: S S = S", "(5.6)", lambda: zero(S * S - S)),
        ("S = S^T S, so v^T S v = |S v|^2 >= 0 (PSD)", "(5.6)", lambda: zero(S - S.T * S)),
        ("S^T S + (I-S)^T (I-S) = I, so |S v| <= |v|", "(5.6)",
         lambda: zero(S.T * S + (sp.eye(6) - S).T * (sp.eye(6) - S) - sp.eye(6))),
        ("trace S = 6 - m, so rank S = 6 - m", "(5.33)", lambda: zero([S.trace() - 4])),
        ("S J_v = 0", "(5.50)-(5.52)", lambda: zero(S * jv)),
        ("S + S J_e = 0 for any J_vr", "(5.47), (5.53)", lambda: zero(S + S * je)),
        ("S + J_e^T S = 0 for any J_vr", "(5.54)", lambda: zero(S + je.T * S)),
        ("S_x = diag(1/(1+a^2), 1/(1+L2^2), 1)", "(5.34)-(5.40)",
         lambda: zero(S[:3, :3] - sp.diag(1 / (1 + a**2), 1 / (1 + t.L2**2), 1))),
        ("x_r - E(theta(x_r)) parallel to k2", "(3.131)-(3.135)", normal_condition),
        ("cos/sin of theta(x_r) algebraic forms", "(3.135)", trig_consistent),
    ]
    return [Result(name, eq, "sympy (symbolic)", 0, fn(), 0.0) for name, eq, fn in proofs]


# -- entry points -------------------------------------------------------------

def check_model(name: str, spec, backend: str = "sympy", evaluator=None,
                n_points: int = 200, seed: int = 20001) -> list[Result]:
    """Numeric identity checks of model ``name`` through one evaluator."""
    if name not in CHECKS:
        raise KeyError(f"no identity checks registered for model {name!r}")
    if evaluator is None:
        from hapgen.derivations.spec_evaluator import SympyEvaluator
        if backend != "sympy":
            raise ValueError("pass an evaluator for backends other than 'sympy'")
        evaluator = SympyEvaluator(spec)
    identities_, sampler = CHECKS[name]()
    return run_numeric(identities_, evaluator, sampler(n_points, seed))


def format_table(results: list[Result]) -> str:
    rows = [("identity", "thesis", "checked on", "points", "worst residual", "tol", "")]
    for r in results:
        rows.append((r.identity, r.equation, r.where, str(r.points) if r.points else "proof",
                     f"{r.residual:.2e}", f"{r.tolerance:.0e}", "ok" if r.passed else "FAIL"))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _torus_checks():
    return TORUS_IDENTITIES, torus_samples


def _robot_checks():
    from hapgen.derivations import robot_identities
    return robot_identities.IDENTITIES, robot_identities.samples


def _dumbbell_checks():
    from hapgen.derivations import dumbbell_identities
    return dumbbell_identities.IDENTITIES, dumbbell_identities.samples


CHECKS = {"torus": _torus_checks, "puma560": _robot_checks, "puma560_folded": _robot_checks,
          "dumbbell": _dumbbell_checks}
