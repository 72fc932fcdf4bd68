"""The dumbbell's generated code (Kane's method, every constraint mode) against an
independent Newton-Euler reference with Lagrange multipliers (tests/reference_dumbbell.py),
on every backend, plus the hard cases: small masses, high wheel spin, the axle near
vertical, cos(beta) = 0, bad parameters and inputs."""
import numpy as np
import pytest

import reference_dumbbell as ref
from hapgen.codegen import handle
from hapgen.codegen.evaluate import DomainError, ReferenceEvaluator
from hapgen.derivations import dumbbell_identities as di
from hapgen.derivations.dumbbell import MODES

POINTS = 60


@pytest.fixture(scope="module")
def dumbbell_backends(build_dir):
    return {ev.name: ev for ev in handle.evaluators("dumbbell", build_dir, rebuild=False)}


@pytest.fixture(scope="module")
def c_db(dumbbell_backends):
    return dumbbell_backends["generated C"]


def _states(mode, n, seed, params_fn=di.random_params):
    rng = np.random.default_rng(seed)
    m = MODES[mode]
    for _ in range(n):
        prm = params_fn(rng)
        rot, p = di.manifold_pose(mode, prm, rng)
        yield (prm, rot, p, rng.uniform(-3, 3, len(m.speeds)), rng.uniform(-20, 20, 3),
               rng.uniform(-2, 2, 3))


def _compare(ev, mode, prm, rot, p, v, force, moment):
    u = ev.call(f"{mode}_speeds", rot, v, params=prm)[0]
    out = ev.call(f"{mode}_rhs", rot, v, force, moment, params=prm)
    du_ref, cf_ref = ref.accelerations(mode, prm, rot, p, u, force, moment)
    err_du = np.abs(out[1] - du_ref).max() / (np.abs(du_ref).max() + 1.0)
    cf = out[2].reshape(2, 3) if len(out) > 2 else np.zeros((2, 3))
    err_cf = np.abs(cf - cf_ref).max() / (np.abs(cf_ref).max() + 1.0)
    return err_du, err_cf


@pytest.mark.parametrize("mode", list(MODES))
def test_accelerations_and_contact_forces_match_newton_euler(c_db, mode):
    """Kane's equations in the mode's own speeds = Newton-Euler of the three bodies with
    every joint and contact as a multiplier (18 accelerations, min-norm multipliers)."""
    worst = max(max(_compare(c_db, mode, *s)) for s in _states(mode, POINTS, 11))
    assert worst < 1e-10, f"{mode}: {worst:.3g}"


@pytest.mark.parametrize("backend", ["sympy->numpy", "CasADi Function.load", "CasADi generated C"])
def test_every_backend_matches_newton_euler(dumbbell_backends, backend):
    ev = dumbbell_backends[backend]
    for mode in MODES:
        worst = max(max(_compare(ev, mode, *s)) for s in _states(mode, 8, 12))
        assert worst < 1e-10, f"{backend} {mode}: {worst:.3g}"


def test_rolling_both_lateral_force_is_split_equally(c_db):
    """Only the sum of the lateral forces is determined; the model reports the
    minimum-norm (equal) split, and the reference agrees."""
    for prm, rot, p, v, force, moment in _states("rolling_both", 20, 13):
        cf = c_db.call("rolling_both_rhs", rot, v, force, moment, params=prm)[2].reshape(2, 3)
        e_lat = np.array([rot[0, 0], rot[1, 0], 0.0]) / np.hypot(rot[0, 0], rot[1, 0])
        assert abs(cf[0] @ e_lat - cf[1] @ e_lat) < 1e-9 * (np.abs(cf).max() + 1)


def test_sliding_contact_has_no_tangential_force(c_db):
    for mode in ("sliding_w1", "sliding_w2", "sliding_both"):
        for prm, rot, p, v, force, moment in _states(mode, 20, 14):
            cf = c_db.call(f"{mode}_rhs", rot, v, force, moment, params=prm)[2].reshape(2, 3)
            assert np.abs(cf[:, :2]).max() < 1e-12 * (np.abs(cf).max() + 1)


def test_rolling_under_gravity_normal_forces_carry_the_weight(c_db):
    """At rest on the plane with no load, each wheel carries its share of m g."""
    prm = {"m_D": 6.0, "m_w1": 1.0, "m_w2": 3.0, "g": 9.81}
    rot = np.eye(3)
    cf = c_db.call("rolling_both_rhs", rot, np.zeros(3), np.zeros(3), np.zeros(3),
                   params=prm)[2].reshape(2, 3)
    m = 10.0
    assert cf[:, 2].sum() == pytest.approx(m * 9.81, rel=1e-13)
    # moments about the axle centre: the heavier wheel side carries more
    L = 0.30
    arm = (prm["m_w1"] - prm["m_w2"]) * L / 2 * 9.81
    assert (cf[0, 2] - cf[1, 2]) * L / 2 == pytest.approx(arm, rel=1e-12)


# -- hard cases ---------------------------------------------------------------------------

def _small(rng):
    prm = di.random_params(rng)
    prm.update(m_D=1e-4, m_w1=1e-5, m_w2=3e-5, r=1e-3)
    return prm


@pytest.fixture(scope="module")
def mp_db():
    return ReferenceEvaluator(handle.spec("dumbbell"))


def _accuracy(c_db, mp_db, mode, states):
    """Worst relative error of the generated C against 50 digits, and against Newton-Euler."""
    worst_mp, worst_ne = 0.0, 0.0
    for prm, rot, p, v, force, moment in states:
        c = c_db.call(f"{mode}_rhs", rot, v, force, moment, params=prm)[1]
        h = np.array(mp_db.call(f"{mode}_rhs", rot, v, force, moment, params=prm)[1], float)
        worst_mp = max(worst_mp, np.abs(c - h).max() / np.abs(h).max())
        worst_ne = max(worst_ne, _compare(c_db, mode, prm, rot, p, v, force, moment)[0])
    return worst_mp, worst_ne


@pytest.mark.parametrize("mode", list(MODES))
def test_small_masses_and_inertias_stay_accurate(c_db, mp_db, mode):
    """7.1 reports instability with small masses (0.1 g, inertias ~1e-11 kg m^2 here): the
    generated C stays exact against a 50-digit evaluation of the same model, and agrees
    with the Newton-Euler reference to that reference's own (KKT-conditioned) accuracy."""
    worst_mp, worst_ne = _accuracy(c_db, mp_db, mode, _states(mode, 6, 15, _small))
    assert worst_mp < 1e-13, f"{mode}: {worst_mp:.3g} against 50 digits"
    assert worst_ne < 1e-7, f"{mode}: {worst_ne:.3g} against Newton-Euler"


@pytest.mark.parametrize("mode", ["free", "sliding_w1", "rolling_w2", "rolling_both"])
def test_high_wheel_spin(c_db, mp_db, mode):
    """Wheels at 3000 rad/s (~29000 rpm): gyroscopic terms dominate."""
    m = MODES[mode]
    spins = [i for i, name in enumerate(m.speeds) if name in ("u7", "u8")]
    states = []
    for k, (prm, rot, p, v, force, moment) in enumerate(_states(mode, 6, 16)):
        v[spins] = 3000.0 * np.array([1, -1])[: len(spins)] * (-1) ** k
        states.append((prm, rot, p, v, force, moment))
    worst_mp, worst_ne = _accuracy(c_db, mp_db, mode, states)
    assert worst_mp < 1e-13, f"{mode}: {worst_mp:.3g} against 50 digits"
    assert worst_ne < 1e-8, f"{mode}: {worst_ne:.3g} against Newton-Euler"


def test_axle_near_vertical_is_accurate_then_refused(c_db):
    """A contact needs a unique lowest rim point; it has one until the axle is vertical
    (within eps), where the contact modes return AXLE_VERTICAL instead of dividing by 0."""
    prm = dict(di.random_params(np.random.default_rng(17)), g=9.81)
    for tilt in (1e-2, 1e-4, 1e-6):
        b = np.pi / 2 - tilt                       # beta: axle nearly along -z
        rot = di.ry(b)
        s = np.hypot(rot[2, 1], rot[2, 2])
        p = np.array([0.1, 0.2, prm["z_s"] + prm["R"] * s - prm["L"] / 2 * rot[2, 0]])
        v = np.array([0.3, -0.2, 0.1, 0.5, -0.4, 0.2, 1.0])
        err = max(_compare(c_db, "sliding_w1", prm, rot, p, v, np.zeros(3), np.zeros(3)))
        assert err < 1e-6 / tilt * 1e-4 + 1e-9, (tilt, err)
    with pytest.raises(DomainError, match="axle is vertical"):
        c_db.call("sliding_w1_rhs", di.ry(np.pi / 2), np.zeros(7), np.zeros(3), np.zeros(3),
                  params=prm)


def test_euler_rates_refuse_cos_beta_zero(c_db):
    with pytest.raises(DomainError, match="cos\\(beta\\) = 0"):
        c_db.call("euler_rates", [0.1, np.pi / 2, 0.2], [0.1, 0.2, 0.3])
    # the quaternion has no such point
    q = np.array([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0])      # beta = 90 deg
    assert np.isfinite(c_db.call("quaternion_rates", q, [0.1, 0.2, 0.3])[0]).all()


@pytest.mark.parametrize("name", ["m_D", "m_w1", "m_w2", "r", "R", "L"])
def test_non_positive_parameters_are_refused_by_name(c_db, name):
    with pytest.raises(DomainError, match=f"parameter {name} "):
        c_db.call("free_rhs", np.eye(3), np.zeros(8), np.zeros(3), np.zeros(3),
                  params={name: 0.0})


def test_nan_and_non_rotation_inputs_are_refused(c_db):
    with pytest.raises(DomainError, match="NaN"):
        c_db.call("free_rhs", np.eye(3), [np.nan] + [0.0] * 7, np.zeros(3), np.zeros(3))
    with pytest.raises(DomainError, match="not a rotation"):
        c_db.call("free_rhs", 1.01 * np.eye(3), np.zeros(8), np.zeros(3), np.zeros(3))


def attitude_errors(c_db, miss, h=1e-3, n=3000):
    """Worst attitude error over 3 s of a constant body rate w = (0, 1, miss) rad/s from
    R0 = I, which tips the axle over the vertical within ~miss rad of beta = 90 deg at
    t = pi/2 s, integrated by RK4 (step h) in ZYX Euler angles (3.44) and in a quaternion,
    against the exact R0 exp(t [w]x).  Returns (euler error, time the Euler form stopped
    with COS_BETA_ZERO or None, quaternion error)."""
    w = np.array([0.0, 1.0, miss])
    q = np.array([1.0, 0.0, 0.0, 0.0])
    e = np.zeros(3)

    def rk4(f, x):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    euler_error, euler_stopped, quat_error = 0.0, None, 0.0
    for i in range(1, n + 1):
        exact = di.expm_so3(i * h * w)
        q = rk4(lambda x: c_db.call("quaternion_rates", x, w)[0], q)
        quat_error = max(quat_error, np.abs(c_db.call("rotation_quaternion", q)[0] - exact).max())
        if euler_stopped is None:
            try:
                e = rk4(lambda x: c_db.call("euler_rates", x, w)[0], e)
                euler_error = max(euler_error,
                                  np.abs(c_db.call("rotation_euler", e)[0] - exact).max())
            except DomainError:
                euler_stopped = i * h
    return euler_error, euler_stopped, quat_error


def test_euler_trajectory_through_beta_90_fails_where_the_quaternion_does_not(c_db):
    """Near beta = 90 deg alpha and gamma flip by pi in a time ~miss/|w|.  A much slower
    flip is resolved, a much faster one is stepped over (the other Euler branch describes
    the same rotation), but one that takes about a step is followed half-way and the
    attitude is lost; the quaternion does not notice any of it."""
    results = {miss: attitude_errors(c_db, miss) for miss in (1e-2, 1e-4, 1e-6)}
    for miss, (_, _, quat_error) in results.items():
        assert quat_error < 1e-12, (miss, quat_error)
    euler_error, stopped, quat_error = results[1e-4]
    assert stopped is not None or euler_error > 1e-4, euler_error
    assert results[1e-2][0] < 1e-6
