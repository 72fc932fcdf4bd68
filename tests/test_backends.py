"""Our C, CasADi (loaded and as CasADi's C) and the sympy expressions agree, and the C
agrees with a 50-digit mpmath evaluation of the derivation."""
import numpy as np
import pytest

from hapgen.codegen.evaluate import ReferenceEvaluator
from conftest import rel_err

THETA_FUNCTIONS = ["position", "frame", "jacobian", "null_space_filter"]
POINT_FUNCTIONS = ["closest_point", "closest_point_jacobian", "error_jacobian", "impedance_terms"]


def _inputs(function, s):
    return s.theta if function in THETA_FUNCTIONS else s.x_r


@pytest.mark.parametrize("function", THETA_FUNCTIONS + POINT_FUNCTIONS)
@pytest.mark.parametrize("backend", ["generated C", "CasADi Function.load", "CasADi generated C"])
def test_backend_agrees_with_sympy(backends, samples, function, backend):
    ref, ev = backends["sympy->numpy"], backends[backend]
    assert len(samples) >= 1000
    worst = 0.0
    for s in samples:
        expected = ref.call(function, _inputs(function, s), params=s.params)
        got = ev.call(function, _inputs(function, s), params=s.params)
        for g, e in zip(got, expected):
            assert g.shape == e.shape
            worst = max(worst, rel_err(g, e))
    assert worst <= 1e-12, f"{backend} {function}: worst relative error {worst:.2e}"


@pytest.mark.parametrize("function", THETA_FUNCTIONS + POINT_FUNCTIONS)
def test_c_agrees_with_50_digit_reference(spec, c_torus, samples, function):
    ref = ReferenceEvaluator(spec, digits=50)
    worst = 0.0
    for s in samples[:25]:
        expected = ref.call(function, _inputs(function, s), params=s.params)
        got = c_torus.call(function, _inputs(function, s), params=s.params)
        worst = max(worst, max(rel_err(g, e) for g, e in zip(got, expected)))
    assert worst <= 1e-12, f"{function}: worst relative error against mpmath {worst:.2e}"


def test_bad_input_names_the_field(c_torus):
    with pytest.raises(ValueError, match="input 'x_r' must have 3 elements"):
        c_torus.call("closest_point", [1.0, 2.0])
    with pytest.raises(KeyError, match="unknown parameter"):
        c_torus.call("position", [0.0, 0.0], params={"L3": 1.0})
    with pytest.raises(KeyError, match="has no function"):
        c_torus.call("inverse_kinematics", [0.0, 0.0])


def test_library_refuses_a_different_spec(spec, build_dir):
    from hapgen.codegen import handle
    from hapgen.codegen.evaluate import CEvaluator
    from hapgen.derivations.spec import ModelSpec

    other = ModelSpec.from_dict(spec.to_dict())
    other.params[0] = type(other.params[0])("L1", "m", "changed", 0.5)
    with pytest.raises(RuntimeError, match="rebuild"):
        CEvaluator(other, handle.library("torus", "", build_dir))
