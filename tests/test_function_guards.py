"""Every generated function keeps the promise (issue 13, parts 2 and 5): it returns finite
outputs with status OK, or a known non-zero status whose message names the cause, and then
writes nothing -- whatever its inputs and parameters are.

Property-based (hypothesis): for EVERY function of every model in generated/ (the specs in
generated/*/*.spec.json), inputs and parameters are drawn as valid values (random rotations
for rotation inputs, [-1, 1] otherwise, the model's defaults for the parameters) of which
some entries are replaced by NaN, +-inf, +-1e300, +-denormals, 0, +-1e+-160, arbitrary
doubles, or the valid value negated or scaled by 10^k (huge, tiny and negative parameters);
sometimes all parameters are scaled together.  The compiled C is called through the Python
handle's ctypes library (``hapgen.codegen.handle``), with the output arrays pre-filled with a
sentinel, and the invariant is asserted:

* status OK   -> every output element is finite (so each was written);
* status != 0 -> the status is one of the function's own guard codes, the library's
  message for it is the spec's message for that guard (non-empty, not "unknown status"),
  and every output element still holds the sentinel (nothing written);
* ``CEvaluator.call`` (the handle's public call) agrees: finite arrays, or a DomainError
  with that code and message.

Examples are bounded: 50 per function (8800 calls in all, on every machine alike);
HAPGEN_HYPOTHESIS_EXAMPLES raises them.  They are derandomized (the same examples on every
machine, so that a first run is not red by chance); HAPGEN_HYPOTHESIS_RANDOM=1 explores new
ones.  Random exploration
found puma560 coriolis at |qd| ~ 1e104 with a parameter ~ 1e103 returning OK with infinite
entries: its PARAMS_NOT_FINITE guard summed the outputs, and C's entries x and -x cancelled
symbolically; the guard now sums |output| (``test_coriolis_overflow_is_refused`` below keeps
that case).  The second half checks
that the guards are not over-eager: valid inputs of every guarded function of the torus
and the dumbbell return OK, and the outputs agree with the existing independent references
(the torus and dumbbell identity checks, the Newton-Euler dumbbell of
tests/reference_dumbbell.py, the closed-form torus chain).
"""
from __future__ import annotations

import ctypes
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import reference_dumbbell as ref
from hapgen.codegen import handle
from hapgen.codegen.evaluate import CEvaluator, DomainError
from hapgen.codegen.paths import GENERATED
from hapgen.derivations import dumbbell_identities as di
from hapgen.derivations import identities
from hapgen.derivations.dumbbell import MODES
from hapgen.derivations.spec import params_used

_EXAMPLES = int(os.environ.get("HAPGEN_HYPOTHESIS_EXAMPLES", 50))
# no shrinking: the failure message prints the whole call, and shrinking the (x)failing
# PUMA cases would cost minutes
settings.register_profile("hapgen-guards", max_examples=_EXAMPLES, deadline=None,
                          derandomize=not os.environ.get("HAPGEN_HYPOTHESIS_RANDOM"), database=None,
                          phases=[Phase.explicit, Phase.reuse, Phase.generate],
                          suppress_health_check=[HealthCheck.too_slow,
                                                 HealthCheck.function_scoped_fixture])
GUARD_SETTINGS = settings.get_profile("hapgen-guards")

MODELS = sorted(p.parent.name for p in GENERATED.glob("*/*.spec.json"))
SPECS = {m: handle.spec(m) for m in MODELS}
PUMA_REASON = "PUMA parameter guards: in the recursive-dynamics work"
# PUMA functions that break the promise today, marked xfail(strict=False) with PUMA_REASON
# so that the recursive-dynamics work can flip them: {model: {function, ...}} (None: every
# function).  Empty: on the merged recursive PUMA models (PARAMS_NOT_FINITE,
# MASS_NOT_POSITIVE, H_NOT_POSITIVE_DEFINITE) every function holds, 1000 examples each;
# before them NaN/inf in any DH or inertial parameter (puma560) or in g0 (puma560_folded:
# gravity, potential_energy, inverse and forward dynamics) came back with OK.
PUMA_FAILING: dict = {}

SENTINEL = -7.25e77     # no output of any model equals this by accident
SPECIAL = [np.nan, np.inf, -np.inf, 1e300, -1e300, 5e-324, -5e-324, 0.0, 1e-160, -1e-160,
           1e160, 2.2250738585072014e-308]


def _cases():
    for model in MODELS:
        failing = PUMA_FAILING.get(model, set())
        for f in SPECS[model].functions:
            marks = []
            if model in PUMA_FAILING and (failing is None or f.name in failing):
                marks.append(pytest.mark.xfail(strict=False, reason=PUMA_REASON))
            yield pytest.param(model, f.name, marks=marks, id=f"{model}.{f.name}")


@pytest.fixture(scope="module")
def libs(build_dir):
    return {m: CEvaluator(SPECS[m], handle.library(m, "", build_dir)) for m in MODELS}


def _rotation(rng):
    return di.random_rotation(rng).reshape(-1)


def _valid_inputs(f, rng):
    return [(_rotation(rng) if a.kind == "rotation" else rng.uniform(-1.0, 1.0, a.size))
            for a in f.inputs]


@st.composite
def _bad_value(draw, valid: float):
    kind = draw(st.sampled_from(["special", "any", "scaled", "negated"]))
    if kind == "special":
        return draw(st.sampled_from(SPECIAL))
    if kind == "any":
        return draw(st.floats(allow_nan=True, allow_infinity=True))
    if kind == "negated":
        return -valid if valid != 0 else -1.0
    k = draw(st.integers(-320, 320))
    with np.errstate(all="ignore"):
        return float(np.float64(valid if valid != 0 else 1.0) * np.float64(10.0) ** k)


@st.composite
def _case(draw, spec, f):
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    inputs = _valid_inputs(f, rng)
    params = np.array([p.default for p in spec.params], float)
    in_flat = [(i, j) for i, x in enumerate(inputs) for j in range(x.size)]
    # the parameters the function reads (the others cannot reach its outputs)
    read = {p.name for p in params_used(f, spec.params)}
    par_flat = [(None, j) for j, p in enumerate(spec.params) if p.name in read]
    if params.size and draw(st.booleans()) and draw(st.booleans()):   # a quarter: all scaled
        with np.errstate(all="ignore"):
            params = params * np.float64(10.0) ** draw(st.integers(-310, 310)) \
                * draw(st.sampled_from([1.0, -1.0]))
    for _ in range(draw(st.integers(0 if params.size else 1, 4))):
        # half the entries corrupted are parameters (a few among many inputs otherwise)
        flat = par_flat if par_flat and (not in_flat or draw(st.booleans())) else in_flat
        i, j = flat[draw(st.integers(0, len(flat) - 1))]
        target = params if i is None else inputs[i]
        target[j] = draw(_bad_value(float(target[j])))
    return inputs, {p.name: float(v) for p, v in zip(spec.params, params)}


def _raw_call(ev, f, inputs, params):
    """Status and outputs of the compiled function, outputs pre-filled with SENTINEL."""
    ins = [np.ascontiguousarray(x, dtype=float) for x in inputs]
    outs = [np.full(len(o.exprs), SENTINEL) for o in f.outputs]
    dp = ctypes.POINTER(ctypes.c_double)
    status = ev._fns[f.name](ctypes.byref(ev.params_struct(params)),
                             *[a.ctypes.data_as(dp) for a in ins + outs])
    return status, outs


def _message(ev, status):
    return getattr(ev.lib, f"{ev.spec.name}_status_message")(status).decode()


def check_promise(ev, f, inputs, params):
    """Assert the invariant for one call; return the status."""
    status, outs = _raw_call(ev, f, inputs, params)
    where = f"{ev.spec.name}_{f.name}(inputs={inputs}, params={params})"
    known = {g.code: g.message for g in f.guards}
    if status == 0:
        bad = [(o.name, i) for o, x in zip(f.outputs, outs)
               for i in np.flatnonzero(~np.isfinite(x))]
        assert not bad, f"{where}: status OK with non-finite outputs {bad[:6]}"
    else:
        assert status in known, f"{where}: status {status} is none of the function's {known}"
        assert _message(ev, status) == known[status] and known[status], (where, status)
        touched = [o.name for o, x in zip(f.outputs, outs) if not (x == SENTINEL).all()]
        assert not touched, f"{where}: status {status} but wrote {touched}"
    try:
        res = ev.call(f.name, *inputs, params=params)
    except DomainError as e:
        assert (e.code, e.message) == (status, known[status]), (where, e)
    else:
        assert status == 0 and all(np.isfinite(r).all() for r in res), where
    return status


@pytest.mark.parametrize("model, function", list(_cases()))
def test_every_function_returns_finite_outputs_or_a_named_status(libs, model, function):
    ev = libs[model]
    f = ev.spec.function(function)
    statuses = []

    @GUARD_SETTINGS
    @given(_case(ev.spec, f))
    def prop(case):
        inputs, params = case
        statuses.append(check_promise(ev, f, inputs, params))
    prop()
    assert statuses, "no example ran"


def test_the_drawing_reaches_ok_and_refusals(libs):
    """The property above is not vacuous: on the torus and the dumbbell the same drawing
    (fixed seeds here) produces both OK calls and refusals, for every function."""
    for model in ("torus", "dumbbell"):
        ev = libs[model]
        for f in ev.spec.functions:
            seen = set()

            @settings(max_examples=30, derandomize=True, deadline=None, database=None,
                      suppress_health_check=[HealthCheck.too_slow])
            @given(_case(ev.spec, f))
            def prop(case):
                seen.add(check_promise(ev, f, *case) == 0)
            prop()
            assert seen == {True, False}, (model, f.name, seen)


ROBOTS = [m for m in MODELS if "coriolis" in {f.name for f in SPECS[m].functions}]


@pytest.mark.parametrize("model", ROBOTS)
def test_coriolis_overflow_is_refused(libs, model):
    """The case random exploration found (puma560 coriolis, qd_1 = -7e104, r_3_x = -2e103:
    OK with infinite entries), and its neighbours on every robot: huge joint rates with one
    huge parameter overflow products inside C(q, qd), whose entries come in pairs x, -x.
    Every velocity-dependent function keeps the promise at every such point."""
    ev, spec = libs[model], SPECS[model]
    statuses = set()
    for name in ("coriolis", "coriolis_vector", "inertia_dot", "inverse_dynamics"):
        f = spec.function(name)
        read = [p.name for p in params_used(f, spec.params)]
        for speed in (7e104, 1e120, 1e145):
            for scale in (1e100, 1e103, 1e150):
                for pname in read:
                    params = {p.name: float(p.default) for p in spec.params}
                    params[pname] = -scale * (params[pname] or 1.0)
                    inputs = _valid_inputs(f, np.random.default_rng(7))
                    inputs[1][0] = -speed
                    statuses.add(check_promise(ev, f, inputs, params))
    if params_used(spec.function("coriolis"), spec.params):   # folded: numbers, no overflow
        assert 3 in statuses, "no point overflowed: the test does not reach the guard"
    if model == "puma560":
        f = spec.function("coriolis")
        params = {p.name: float(p.default) for p in spec.params}
        params["r_3_x"] = -2.0e103
        inputs = [np.full(6, 0.3), np.full(6, 0.1)]
        inputs[1][0] = -7.0e104
        assert check_promise(ev, f, inputs, params) == 3


# -- the cases the issue names, one by one ---------------------------------------------

TP = {"L1": 0.2, "L2": 0.08, "x_C": 0.0, "y_C": 0.0, "z_C": 0.0, "eps": 1e-9}


def _reads(model, function, names):
    """The (function, parameter) pairs where the function reads the parameter."""
    f = SPECS[model].function(function)
    used = {p.name for p in params_used(f, SPECS[model].params)}
    return [n for n in names if n in used]


@pytest.mark.parametrize("function, name, value", [
    (f, n, v) for f in ("position", "jacobian", "null_space_filter")
    for n, v in (("L1", np.nan), ("L2", np.inf), ("x_C", -np.inf), ("L1", 1e200))
    if _reads("torus", f, [n])])
def test_torus_theta_functions_refuse_non_finite_parameters(libs, function, name, value):
    ev = libs["torus"]
    with pytest.raises(DomainError, match=r"parameters \(L1 \[m\], L2 \[m\]") as e:
        ev.call(function, [0.3, -0.4], params={**TP, name: value})
    assert e.value.code == 6


@pytest.mark.parametrize("function", ["position", "frame", "jacobian", "null_space_filter"])
def test_torus_theta_functions_refuse_a_nan_theta(libs, function):
    with pytest.raises(DomainError, match="theta \\[rad\\] and x_r \\[m\\] must be finite") as e:
        libs["torus"].call(function, [np.nan, 0.1], params=TP)
    assert e.value.code == 5


@pytest.mark.parametrize("function", [f.name for f in SPECS["torus"].functions
                                      if f.name != "frame"])
@pytest.mark.parametrize("l1, l2, match", [(-0.2, 0.08, "0 < L2 < L1"), (0.2, 0.0, "0 < L2 < L1"),
                                           (0.05, 0.08, "a ring torus")])
def test_torus_functions_refuse_a_parameter_set_that_is_not_a_ring_torus(libs, function, l1, l2,
                                                                         match):
    ev = libs["torus"]
    arg = [0.3, -0.4] if ev.spec.function(function).inputs[0].name == "theta" else [0.1, 0.03, 0.25]
    with pytest.raises(DomainError, match=match):
        ev.call(function, arg, params={**TP, "L1": l1, "L2": l2})


@pytest.mark.parametrize("function", ["closest_point", "closest_point_jacobian", "error_jacobian",
                                      "impedance_terms"])
@pytest.mark.parametrize("offset", [1e-160, 1e-200, 5e-324])
def test_torus_axis_guard_accounts_for_underflow_with_eps_zero(libs, function, offset):
    """eps = 0 and R 1e-160 from the axis: rho^2 underflows (1e-320); before, J_vr, J_e and
    the impedance terms came back inf with OK.  Now ON_TORUS_AXIS; and 1e-3 away, finite."""
    ev = libs["torus"]
    with pytest.raises(DomainError, match="torus axis") as e:
        ev.call(function, [offset, 0.03, 0.0], params={**TP, "eps": 0.0})
    assert e.value.code == 1
    out = ev.call(function, [1e-3, 0.03, 0.0], params={**TP, "eps": 0.0})
    assert all(np.isfinite(o).all() for o in out)


def test_torus_centre_circle_guard_accounts_for_underflow_with_eps_zero(libs):
    ev = libs["torus"]
    with pytest.raises(DomainError, match="centre circle"):
        ev.call("error_jacobian", [0.2 + 1e-160, 1e-170, 0.0], params={**TP, "eps": 0.0})


REFLECTION = np.diag([1.0, 1.0, -1.0])


@pytest.mark.parametrize("function", [f.name for f in SPECS["dumbbell"].functions
                                      if any(g.name == "ROT_NOT_ORTHONORMAL" for g in f.guards)])
def test_dumbbell_rotation_guard_refuses_a_reflection(libs, function):
    """diag(1, 1, -1): rot^T rot = I exactly, det = -1.  ROT_IS_A_REFLECTION (3); the same
    function accepts the rotation diag(1, -1, -1) (det +1) next to it."""
    ev = libs["dumbbell"]
    f = ev.spec.function(function)
    rng = np.random.default_rng(3)
    args = [REFLECTION.reshape(-1) if a.kind == "rotation" else rng.uniform(-1, 1, a.size)
            for a in f.inputs]
    with pytest.raises(DomainError, match="reflection") as e:
        ev.call(function, *args)
    assert e.value.code == 3
    rot = np.diag([1.0, -1.0, -1.0]) @ di.ry(0.3)
    args = [rot.reshape(-1) if a.kind == "rotation" else x for a, x in zip(f.inputs, args)]
    assert all(np.isfinite(o).all() for o in ev.call(function, *args))


@pytest.mark.parametrize("function, name, value", [
    (f, n, v) for f in [f"{m}_mass_matrix" for m in MODES] + ["energy", "momentum"]
    for n, v in (("m_D", np.nan), ("R", np.inf), ("L", -np.inf), ("m_w1", 1e200),
                 ("r", -0.02), ("m_w2", 0.0), ("R", 5e-324), ("g", np.nan))
    if _reads("dumbbell", f, [n])])
def test_dumbbell_refuses_parameters_that_are_not_a_dumbbell(libs, function, name, value):
    ev = libs["dumbbell"]
    f = ev.spec.function(function)
    args = [di.ry(0.3).reshape(-1) if a.kind == "rotation" else np.full(a.size, 0.2)
            for a in f.inputs]
    # masses and lengths: the range guard that names the parameter and its range, also for
    # NaN and inf; the others (g): PARAMS_NOT_FINITE (9)
    ranged = name in ("m_D", "m_w1", "m_w2", "r", "R", "L")
    match = f"parameter {name} \\(.*<" if ranged else "a parameter is NaN, infinite or too large"
    with pytest.raises(DomainError, match=match):
        ev.call(function, *args, params={name: value})


# -- not over-eager: valid inputs pass, and agree with the references -------------------

def test_torus_identities_pass_through_the_guards(libs):
    """1000 random ring tori (L1 0.1-1 m, any C) at random theta and x_r: every identity
    check (closed forms, projector properties, the closest point's fixed point, J_vr against
    the tangent map) runs on the guarded C without a refusal, within its tolerance."""
    results = identities.check_model("torus", SPECS["torus"], evaluator=libs["torus"],
                                     n_points=300)
    assert results and all(r.passed for r in results), identities.format_table(results)


def _torus_chain(theta, p):
    """E and R_v of the kinematic chain, typed in from the geometry (numpy)."""
    t1, t2 = theta
    ry = np.array([[np.cos(t1), 0, np.sin(t1)], [0, 1, 0], [-np.sin(t1), 0, np.cos(t1)]])
    rx = np.array([[1, 0, 0], [0, np.cos(t2), -np.sin(t2)], [0, np.sin(t2), np.cos(t2)]])
    c = np.array([p["x_C"], p["y_C"], p["z_C"]])
    return c + ry @ [0, 0, p["L1"]] + ry @ rx @ [0, 0, p["L2"]], ry @ rx


@pytest.mark.parametrize("scale", [1e-6, 1e-3, 1.0, 1e3, 1e6])
def test_torus_guards_accept_every_size_of_a_real_torus(libs, scale):
    """Tori from 1 um to 1000 km: every function returns OK at valid inputs; position and
    frame equal the chain, and the closest point of a point on the surface is that point."""
    ev = libs["torus"]
    rng = np.random.default_rng(int(np.log10(scale)) + 10)
    for _ in range(30):
        l1 = scale * rng.uniform(0.1, 1.0)
        p = {"L1": l1, "L2": l1 * rng.uniform(0.05, 0.9), "x_C": scale * rng.uniform(-1, 1),
             "y_C": scale * rng.uniform(-1, 1), "z_C": scale * rng.uniform(-1, 1), "eps": 0.0}
        theta = rng.uniform(-3.0, 3.0, 2)
        e_ref, r_ref = _torus_chain(theta, p)
        e, = ev.call("position", theta, params=p)
        r, = ev.call("frame", theta, params=p)
        assert np.abs(e - e_ref).max() <= 1e-14 * 4 * scale and np.abs(r - r_ref).max() < 1e-15
        for name in ("jacobian", "null_space_filter"):
            assert all(np.isfinite(o).all() for o in ev.call(name, theta, params=p))
        # outside, along the normal, not beyond the axis: the nearest point is e_ref
        x_r = e_ref + 0.3 * (p["L1"] - p["L2"]) * r_ref[:, 2]
        th, x_vd, _, _, _ = ev.call("impedance_terms", x_r, params=p)
        assert np.abs(x_vd - e_ref).max() <= 1e-13 * 4 * scale
        for name in ("closest_point", "closest_point_jacobian", "error_jacobian"):
            assert all(np.isfinite(o).all() for o in ev.call(name, x_r, params=p))


def test_dumbbell_identities_pass_through_the_guards(libs):
    """The dumbbell's identity checks (power balance, Kane's M = C^T M8 C, constraint
    forces, the impact law, heights by brute force, Euler and quaternion kinematics) on
    the guarded C, all within their tolerances and with no refusal."""
    results = identities.check_model("dumbbell", SPECS["dumbbell"], evaluator=libs["dumbbell"],
                                     n_points=20)
    assert results and all(r.passed for r in results), identities.format_table(results)


SMALL = {"m_D": 1e-4, "m_w1": 1e-5, "m_w2": 3e-5, "r": 1e-3}       # the hard cases' 0.1 g


@pytest.mark.parametrize("params, tol", [
    ({}, 1e-9), (SMALL, 1e-7),
    ({"m_D": 500.0, "m_w1": 100.0, "m_w2": 50.0, "L": 3.0, "R": 0.5, "r": 0.1}, 1e-9)],
    ids=["default", "0.1g", "heavy"])
def test_dumbbell_guards_accept_valid_states_and_match_newton_euler(libs, params, tol):
    """Every one of the 69 functions returns OK at valid states; the rhs, energy, momentum
    and contact heights agree with the independent Newton-Euler model (to ``tol``: the
    numpy reference's own error grows with the condition of its multiplier system, 1e-11
    kg m^2 inertias against 20 N loads for the 0.1 g dumbbell)."""
    ev = libs["dumbbell"]
    prm = {**{p.name: p.default for p in ev.spec.params}, **params}
    rng = np.random.default_rng(5)
    called = set()
    for mode in MODES:
        rot, p = di.manifold_pose(mode, prm, rng)
        v = rng.uniform(-3, 3, len(MODES[mode].speeds))
        force, moment = rng.uniform(-20, 20, 3), rng.uniform(-2, 2, 3)
        u, = ev.call(f"{mode}_speeds", rot, v, params=prm)
        vd, du, *cf = ev.call(f"{mode}_rhs", rot, v, force, moment, params=prm)
        du_ref, cf_ref = ref.accelerations(mode, prm, rot, p, u, force, moment)
        # accel (what the hybrid's integrator stages call) runs rhs's very solve: equal to
        # round-off (bitwise here; a compiler that fuses multiply-adds differently in the
        # two functions may differ in the last bits)
        vd_accel, = ev.call(f"{mode}_accel", rot, v, force, moment, params=prm)
        assert np.abs(vd_accel - vd).max() <= 1e-14 * (np.abs(vd).max() + 1e-300), mode
        assert np.abs(du - du_ref).max() <= tol * (np.abs(du_ref).max() + 1), mode
        if cf:
            assert np.abs(cf[0].reshape(2, 3) - cf_ref).max() <= tol * (np.abs(cf_ref).max() + 1)
        for name, args in ((f"{mode}_mass_matrix", (rot,)),
                           (f"{mode}_forcing", (rot, v, force, moment)),
                           (f"{mode}_project", (rot, u)), (f"{mode}_constraints", (rot, p, u))):
            if name in {f.name for f in ev.spec.functions}:
                assert all(np.isfinite(o).all() for o in ev.call(name, *args, params=prm)), name
                called.add(name)
        called |= {f"{mode}_speeds", f"{mode}_rhs", f"{mode}_accel"}
    rot, p, u = di.random_rotation(rng), rng.uniform(-1, 1, 3), rng.uniform(-3, 3, 8)
    t, vpot = ev.call("energy", rot, p, u, params=prm)
    assert abs(t[0] - ref.kinetic_energy(prm, rot, u)) <= 1e-12 * (abs(t[0]) + 1e-300) + 1e-300
    assert abs(vpot[0] - ref.potential_energy(prm, rot, p)) <= 1e-12 * (abs(vpot[0]) + 1)
    mom, = ev.call("momentum", rot, u, params=prm)
    assert np.abs(mom - ref.momentum(prm, rot, u)).max() <= 1e-12 * (np.abs(mom).max() + 1e-300)
    h, = ev.call("contact_heights", rot, p, params=prm)
    assert np.abs(h - ref.contact_heights(prm, rot, p)).max() <= 1e-13
    assert all(np.isfinite(o).all() for o in ev.call("wheel_centres", rot, p, params=prm))
    euler = np.array([0.3, -0.7, 1.1])
    quat = np.array([0.9, 0.1, 0.2, 0.3])
    for name, args in (("rotation_euler", (euler,)), ("euler_rates", (euler, u[:3])),
                       ("euler_from_rotation", (rot,)), ("rotation_quaternion", (quat,)),
                       ("quaternion_rates", (quat, u[:3]))):
        assert all(np.isfinite(o).all() for o in ev.call(name, *args, params=prm)), name
    called |= {"energy", "momentum", "contact_heights", "wheel_centres", "rotation_euler",
               "euler_rates", "euler_from_rotation", "rotation_quaternion", "quaternion_rates"}
    assert called == {f.name for f in ev.spec.functions}
