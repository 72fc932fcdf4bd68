"""The identity checks pass on every backend, and they catch broken models."""
import subprocess

import numpy as np
import pytest
import sympy as sp

from hapgen.codegen import c_backend
from hapgen.codegen.evaluate import CEvaluator, SympyEvaluator
from hapgen.derivations import identities
from hapgen.derivations.spec import ModelSpec

BACKENDS = ["sympy->numpy", "generated C", "CasADi Function.load", "CasADi generated C"]


@pytest.mark.parametrize("backend", BACKENDS)
def test_identities_hold_on_every_backend(backends, backend):
    results = identities.check_model("torus", backends[backend].spec,
                                     evaluator=backends[backend], n_points=1000)
    assert len(results) == len(identities.TORUS_IDENTITIES)
    failed = [f"{r.identity}: {r.residual:.2e}" for r in results if not r.passed]
    assert not failed
    assert all(r.points == 1000 and r.residual <= 1e-12 for r in results)


def test_symbolic_proofs():
    results = identities.torus_symbolic()
    assert {r.identity for r in results} >= {"S symmetric", "S idempotent: S S = S",
                                             "S + S J_e = 0 for any J_vr"}
    assert all(r.passed for r in results), identities.format_table(results)


def test_symbolic_proofs_fail_for_a_wrong_filter():
    results = identities.torus_symbolic(lambda jv: sp.eye(6) - jv * jv.T)
    failed = {r.identity for r in results if not r.passed}
    assert "S idempotent: S S = S" in failed and "S + S J_e = 0 for any J_vr" in failed
    assert "S symmetric" not in failed


def test_the_trigonometric_prover_decides_as_numbers_do():
    """symbolic_zero's reduction modulo sin^2 + cos^2 = 1, against evaluation at random
    points: products of random trigonometric polynomials, minus their expansion with one
    coefficient changed or not, are proved zero exactly when they vanish numerically; the
    forms it does not decide (radicals) go to simplify."""
    from hapgen.derivations.identity_core import _trig_polynomial_zero, symbolic_zero
    a, b, x = sp.symbols("a b x", real=True)
    f = sp.Function("f")(a)
    assert symbolic_zero([sp.sin(a) ** 2 + sp.cos(a) ** 2 - 1,
                          sp.sin(2 * a) - 2 * sp.sin(a) * sp.cos(a),
                          (1 - sp.cos(a) ** 2) / sp.sin(a) - sp.sin(a),
                          f.diff(a) * (sp.sin(b) ** 2 + sp.cos(b) ** 2) - f.diff(a)]) == 0
    assert symbolic_zero([sp.sin(a) * sp.cos(b) - sp.sin(b) * sp.cos(a)]) == float("inf")
    assert _trig_polynomial_zero(sp.sqrt(x**2) - x) is None      # not its class
    assert symbolic_zero([sp.sqrt(x**2) - abs(x)]) == 0           # simplify's
    rng = np.random.default_rng(3)
    atoms = [sp.sin(a), sp.cos(a), sp.sin(b), sp.cos(b), x]
    for k in range(12):
        def poly():
            return sum(int(rng.integers(-3, 4)) * sp.Mul(*[atoms[i] for i in
                       rng.integers(0, 5, size=rng.integers(0, 4))]) for _ in range(4))
        p, q = poly(), poly()
        expanded = sp.expand(p * q).subs(sp.cos(a) ** 2, 1 - sp.sin(a) ** 2)
        e = p * q - expanded - (k % 2) * x * sp.sin(b) ** 2
        pts = rng.uniform(-3, 3, (5, 3))
        fn = sp.lambdify((a, b, x), e)
        vanishes = all(abs(fn(*pt)) < 1e-9 for pt in pts)
        assert (symbolic_zero([e]) == 0) == vanishes == (k % 2 == 0), e


# -- broken models --------------------------------------------------------------

def _broken(spec, function, output, change):
    s = ModelSpec.from_dict(spec.to_dict())
    for fname in ([function] if isinstance(function, str) else function):
        o = next(o for o in s.function(fname).outputs if o.name == output)
        o.exprs = change(o.matrix(), s).reshape(1, len(o.exprs)).tolist()[0]
    return s


def _failed(spec_or_ev):
    ev = spec_or_ev if hasattr(spec_or_ev, "call") else SympyEvaluator(spec_or_ev)
    results = identities.check_model("torus", ev.spec, evaluator=ev, n_points=40)
    return {r.identity for r in results if not r.passed}


def _theta(s):
    return [sp.Symbol("theta_0", real=True), sp.Symbol("theta_1", real=True)]


def test_checker_passes_the_real_model(spec):
    assert _failed(spec) == set()


def test_checker_reports_a_filter_without_the_inverse(spec):
    """S = I - J_v J_v^T (forgetting (J_v^T J_v)^-1) is symmetric but not a projector."""
    from hapgen.derivations import torus
    jv = torus.jacobian(_theta(spec))

    def change(m, s):
        return sp.eye(6) - jv * jv.T
    failed = _failed(_broken(spec, "null_space_filter", "S", change))
    assert "S idempotent: S S = S" in failed
    assert "S J_v = 0" in failed
    assert "S symmetric" not in failed


def test_checker_reports_the_printed_closest_point(spec):
    """(3.135) as printed: theta2 = atan2((y_C - y_r) c1, z_r - z_C - L1 c1)."""
    x = [sp.Symbol(f"x_r_{i}", real=True) for i in range(3)]
    L1, y_C, z_C = (sp.Symbol(n, real=True) for n in ("L1", "y_C", "z_C"))

    def change(m, s):
        t1 = m[0]
        return sp.Matrix([t1, sp.atan2((y_C - x[1]) * sp.cos(t1), x[2] - z_C - L1 * sp.cos(t1))])
    failed = _failed(_broken(spec, ["closest_point"], "theta", change))
    assert any(name.startswith("theta(E(theta) + d k2) = theta") for name in failed)


def test_checker_reports_the_printed_error_jacobian_of_5_49(spec):
    """J_c = J_v([J_vr 0] blkdiag(R_v, R_v) - [I_2 0]) breaks S + S J_c = 0."""
    from hapgen.derivations import torus
    x = [sp.Symbol(f"x_r_{i}", real=True) for i in range(3)]
    th = _theta(spec)
    jv_r = torus.jacobian(th).subs(torus.trig_at_closest_point(x, th))

    def change(m, s):
        return m + sp.eye(6) - jv_r * sp.eye(2).row_join(sp.zeros(2, 4))
    failed = _failed(_broken(spec, ["error_jacobian", "impedance_terms"], "J_e", change))
    assert "S + S J_e = 0" in failed
    assert "S + J_e^T S = 0" in failed


def test_checker_reports_a_1e_9_perturbation(spec):
    def change(m, s):
        m = m.copy()
        m[0, 4] = m[0, 4] * (1 + sp.Rational(1, 10**9))
        return m
    failed = _failed(_broken(spec, "null_space_filter", "S", change))
    assert "S symmetric" in failed


def test_checker_reports_a_broken_model_through_the_real_c_pipeline(spec, tmp_path):
    """Render, compile and load a broken spec (S without the inverse) as real C."""
    from hapgen.derivations import torus
    jv = torus.jacobian(_theta(spec))
    broken = _broken(spec, "null_space_filter", "S", lambda m, s: sp.eye(6) - jv * jv.T)
    for name, text in c_backend.render(broken, broken.hash(), "broken.spec.json").items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    lib = tmp_path / "libbroken.so"
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", str(lib), str(tmp_path / "torus.c"),
                    "-lm"], check=True)
    failed = _failed(CEvaluator(broken, lib))
    assert "S idempotent: S S = S" in failed


def test_a_crashing_identity_counts_as_failure():
    def boom(ev, s):
        raise RuntimeError("model blew up")
    ident = identities.NumericIdentity("explodes", "(0.0)", boom)
    r = identities.run_numeric([ident], evaluator=None, samples=[None], where="test")[0]
    assert not r.passed and np.isinf(r.residual)
