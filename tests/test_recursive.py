"""The emitted PUMA dynamics (recursive forms, derivations/dh_recursive.py) against the
Lagrange model, the derivation of record: exactly, in rational arithmetic, and numerically,
every backend at 1000 seeded states against a 50-digit evaluation."""

import numpy as np
import pytest
import sympy as sp

from hapgen.codegen import handle
from hapgen.codegen.bench.measure import Mpmath50, rel_error
from hapgen.derivations import dh_robot, dh_recursive, puma560, recursive_identities as ri

DYNAMICS = ("inverse_dynamics", "forward_dynamics", "inertia", "coriolis_vector", "gravity")
OTHERS = ("coriolis", "inertia_dot", "jacobian_dot_qd")


@pytest.fixture(scope="module")
def forms():
    robot = puma560.robot()
    rec = dh_robot.robot_spec(robot, "puma560", "", "", form="recursive",
                              forward=puma560.FORWARD)
    lag = dh_robot.robot_spec(robot, "puma560", "", "", form="lagrange")
    return rec, lag


def test_recursive_equals_lagrange_exactly(forms):
    rec, lag = forms
    assert ri.compare(rec, lag, points=2) == {f: 0 for f in ri.FUNCTIONS}


def test_the_exact_comparison_sees_a_wrong_term(forms):
    rec, lag = forms
    # perturb one local of the recursion (a term of link 3's moment) by one part in 1e6
    f = rec.function("inverse_dynamics")
    k = len(f.locals) // 2
    name, e = f.locals[k]
    wrong = dh_robot.robot_spec(puma560.robot(), "puma560", "", "", form="recursive")
    wf = wrong.function("inverse_dynamics")
    wf.locals = [(n, x * sp.Rational(1000001, 1000000) if n == name else x)
                 for n, x in wf.locals]
    diff = ri.compare(wrong, lag, points=1, functions=("inverse_dynamics",))
    assert diff["inverse_dynamics"] > 0


def test_planar_arm_recursive_equals_lagrange_symbolically():
    for fn, remainder in ri.planar_symbolic().items():
        assert remainder.is_zero_matrix, fn


def test_structural_zeros_are_not_parameters():
    robot = puma560.robot()
    names = {p.name for p in dh_robot.spec_params(robot)}
    zeros = {s.name for s in dh_recursive.structural_zeros(robot)}
    assert {"a_1", "d_1", "m_1", "I_1_xx", "I_2_xy"} <= zeros
    assert not names & zeros and {"a_2", "m_2", "I_1_yy", "Ja_1", "g0", "v_s"} <= names


def test_no_q1_where_the_physics_has_none():
    """Gravity and joint 1's axis are both vertical: H, C qd, g and the inverse dynamics
    cannot depend on q_1, and g_1 is exactly 0."""
    spec = handle.spec("puma560")
    q1 = sp.Symbol("q_0", real=True)
    for fn in ("inertia", "coriolis_vector", "gravity", "inverse_dynamics", "coriolis",
               "inertia_dot", "forward_dynamics"):
        f = spec.function(fn)
        used = set().union(*(e.free_symbols for _, e in f.locals),
                           *(e.free_symbols for o in f.outputs for e in o.exprs))
        assert q1 not in used, fn
    assert spec.function("gravity").outputs[0].exprs[0] == 0


def _states(n, seed):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2, 2, 6), rng.uniform(-5, 5, 6),
             rng.uniform(-20, 20, 6), rng.uniform(-20, 20, 6)) for _ in range(n)]


def _args(fn, state):
    q, qd, qdd, tau, f = state
    return {"inverse_dynamics": (q, qd, qdd, f), "forward_dynamics": (q, qd, tau, f),
            "inertia": (q,), "gravity": (q,), "coriolis_vector": (q, qd), "coriolis": (q, qd),
            "inertia_dot": (q, qd), "jacobian_dot_qd": (q, qd)}[fn]


@pytest.mark.parametrize("model", ["puma560", "puma560_folded"])
def test_every_backend_against_50_digits(model, build_dir):
    """1000 seeded states (200 for C, Hdot and Jdot_r qd), our C, CasADi Function.load and
    CasADi's C against 50-digit mpmath of the spec, which is the Lagrange model's value
    (the exact test above); <= 1e-13 relative (normwise, max norm)."""
    evs = handle.evaluators(model, build_dir, rebuild=False)[1:]
    ref = Mpmath50(evs[0].spec)
    worst = {}
    for k, state in enumerate(_states(1000, seed=13)):
        for fn in DYNAMICS + (OTHERS if k < 200 else ()):
            expected = ref.call(fn, *_args(fn, state))
            for ev in evs:
                err = rel_error(ev.call(fn, *_args(fn, state)), expected)
                worst[fn, ev.name] = max(worst.get((fn, ev.name), 0.0), err)
    bad = {k: f"{v:.1e}" for k, v in worst.items() if not v <= 1e-13}
    assert not bad, bad


@pytest.mark.parametrize("model", ["puma560", "ur5_folded"])
def test_dynamics_terms_are_h_cqd_and_g(model, build_dir):
    """The one-call dynamics_terms equals the three separate functions: in 50 digits, its
    spec's H, C qd and g round to the doubles of inertia, coriolis_vector and gravity (at 20
    seeded states); on every backend, at 300 states, its outputs are theirs to round-off
    (one association of the same sums may differ; <= 1e-14 relative each)."""
    evs = handle.evaluators(model, build_dir, rebuild=False)[1:]
    ref = Mpmath50(evs[0].spec)
    states = _states(300, seed=17)
    for q, qd, *_ in states[:20]:
        separate = (ref.call("inertia", q)[0], ref.call("coriolis_vector", q, qd)[0],
                    ref.call("gravity", q)[0])
        for got, exp in zip(ref.call("dynamics_terms", q, qd), separate):
            assert rel_error(got, exp) == 0.0          # doubles of the same 50-digit values
    worst = {}
    for q, qd, *_ in states:
        for ev in evs:
            separate = (ev.call("inertia", q)[0], ev.call("coriolis_vector", q, qd)[0],
                        ev.call("gravity", q)[0])
            for name, got, exp in zip(("H", "Cqd", "g"), ev.call("dynamics_terms", q, qd), separate):
                worst[ev.name, name] = max(worst.get((ev.name, name), 0.0), rel_error(got, exp))
    assert len(worst) == 3 * len(evs)
    bad = {k: f"{v:.1e}" for k, v in worst.items() if not v <= 1e-14}
    assert not bad, bad


def test_against_50_digit_lagrange_directly(forms, build_dir):
    """The Lagrange spec itself in 50 digits (slow: ~0.1 s a state) at 20 states."""
    _, lag = forms
    ref = Mpmath50(lag)
    c = handle.evaluators("puma560", build_dir, rebuild=False)[1]
    for state in _states(20, seed=14):
        for fn in DYNAMICS:
            err = rel_error(c.call(fn, *_args(fn, state)), ref.call(fn, *_args(fn, state)))
            assert err <= 1e-13, (fn, err)


def test_forward_dynamics_refuses_an_h_that_is_not_positive_definite(build_dir):
    c = handle.evaluators("puma560", build_dir, rebuild=False)[1]
    zero = {p.name: 0.0 for p in c.spec.params if p.name.startswith("I_")}
    zero.update({p.name: 1e-9 for p in c.spec.params if p.name.startswith(("m_", "Ja_"))})
    zero.update({p.name: -1.0 for p in c.spec.params if p.name == "I_1_yy"})
    with pytest.raises(Exception, match="not positive definite"):
        c.call("forward_dynamics", *_args("forward_dynamics", _states(1, 1)[0]), params=zero)
