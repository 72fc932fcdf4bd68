"""Jacobians against differences of the functions they differentiate: double-precision
central differences of the compiled C, and 50-digit differences of the derivation."""
import numpy as np
import sympy as sp

from hapgen.derivations.spec import input_symbols, param_symbols


def _central(f, x, h):
    cols = []
    for j in range(len(x)):
        e = np.zeros(len(x))
        e[j] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.stack(cols, axis=-1)


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def test_jvr_matches_finite_differences_of_the_closest_point_map(c_torus, samples):
    worst = 0.0
    for s in samples[:300]:
        p = s.params
        theta0 = c_torus.call("closest_point", s.x_r, params=p)[0]

        def theta(x):  # unwrap across the +-pi cut relative to theta0
            return theta0 + _wrap(c_torus.call("closest_point", x, params=p)[0] - theta0)

        jvr = c_torus.call("closest_point_jacobian", s.x_r, params=p)[0]
        h = 1e-6 * (p["L1"] + p["L2"])
        fd = _central(theta, s.x_r, h)
        worst = max(worst, np.abs(fd - jvr).max() / max(1.0, np.abs(jvr).max()))
    assert worst < 1e-5, f"worst relative difference {worst:.2e}"


def test_jvr_matches_50_digit_differences_of_the_derivation(spec, c_torus, samples):
    """d theta / d x_r by central differences with h = 1e-20 at 60 digits: independent of
    sympy's differentiation and of the C printer."""
    f = spec.function("closest_point")
    theta = f.outputs[0].exprs
    xs = input_symbols(f)
    worst = 0.0
    for s in samples[:12]:
        base = {sym: sp.Float(repr(float(v)), 60) for sym, v in zip(param_symbols(spec.params),
                [s.params.get(q.name, q.default) for q in spec.params])}
        h = sp.Float("1e-20", 60)
        fd = np.zeros((2, 3))
        for j in range(3):
            plus = {**base, **{x: sp.Float(repr(float(v)), 60) + (h if k == j else 0)
                               for k, (x, v) in enumerate(zip(xs, s.x_r))}}
            minus = {**base, **{x: sp.Float(repr(float(v)), 60) - (h if k == j else 0)
                                for k, (x, v) in enumerate(zip(xs, s.x_r))}}
            for i in range(2):
                fd[i, j] = float((theta[i].evalf(60, subs=plus) - theta[i].evalf(60, subs=minus))
                                 / (2 * h))
        jvr = c_torus.call("closest_point_jacobian", s.x_r, params=s.params)[0]
        worst = max(worst, np.abs(fd - jvr).max() / np.abs(fd).max())
    assert worst <= 1e-12, f"worst relative difference {worst:.2e}"


def _vee(m):
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def test_jv_is_the_body_twist_of_position_and_frame(c_torus, samples):
    """J_v column i = [R_v^T dE/dtheta_i ; vee(R_v^T dR_v/dtheta_i)], by differences."""
    worst = 0.0
    for s in samples[:300]:
        p = s.params
        rv = c_torus.call("frame", s.theta, params=p)[0]
        jv = c_torus.call("jacobian", s.theta, params=p)[0]
        h = 1e-6
        de = _central(lambda t: c_torus.call("position", t, params=p)[0], s.theta, h)
        dr = _central(lambda t: c_torus.call("frame", t, params=p)[0], s.theta, h)
        fd = np.vstack([rv.T @ de, np.stack([_vee(rv.T @ dr[:, :, i]) for i in range(2)], 1)])
        worst = max(worst, np.abs(fd - jv).max())
    assert worst < 1e-8, f"worst difference {worst:.2e}"


def test_error_jacobian_is_the_velocity_error(c_torus, samples):
    """De_dot = J_e Dx_dot_r (4.16): for a translation of R, the D-frame velocity of the
    nearest point minus that of R, by differences along a random direction."""
    rng = np.random.default_rng(11)
    worst = 0.0
    for s in samples[:200]:
        p = s.params
        theta, x_vd, rv, S, je = c_torus.call("impedance_terms", s.x_r, params=p)
        v = rng.normal(size=3)
        h = 1e-6 * (p["L1"] + p["L2"])
        xp = c_torus.call("impedance_terms", s.x_r + h * v, params=p)[1]
        xm = c_torus.call("impedance_terms", s.x_r - h * v, params=p)[1]
        xvd_dot = (xp - xm) / (2 * h)
        e_dot = rv.T @ (xvd_dot - v)          # D components of the F-frame velocity error
        twist = np.concatenate([rv.T @ v, np.zeros(3)])
        worst = max(worst, np.abs((je @ twist)[:3] - e_dot).max() / max(1, np.abs(e_dot).max()))
    assert worst < 1e-5, f"worst relative difference {worst:.2e}"
