"""Every singular or ill-conditioned place of the models, in one suite (issue 7, part 3).

Each test states a hard case, the behaviour expected there - a *bounded error* (with its
bound), a *clear error* (naming the problem) or a *safe stop* (exit code and reason) - and
why, and checks it against an independent reference: mpmath at 50 digits on the *exact*
binary inputs, closed forms typed in from the geometry, the numpy recursive Newton-Euler
of tests/reference_robot.py, finite differences, numpy's SVD, or a conservation law.
Never against the code under test itself.

| case | expected behaviour (bound) | measured |
|---|---|---|
| PUMA det J_r | = a2 (d4 c3 + a3 s3)(a2 c2 + a3 c23 - d4 s23) s5, closed form (1e-12) | 1.5e-16 |
| PUMA wrist q5 = 0; elbow folded 1.6178 / stretched -1.5238 rad; shoulder q2 = -2.5585 at q3 = 0.45 | J_r = numpy reference (1e-13) and finite differences (1e-9); SVD sigma_min < 1e-14, one direction lost, sigma_min linear in the distance | 2.2e-16; sigma_min <= 1.2e-16, sigma_5 >= 0.037 |
| elbow found by minimising sigma_min (q2 = -1) | the closed form 1.6178 rad (1e-7): the folded arm, also 4e-4 from the shoulder singularity | |
| PUMA dynamics at those poses | inverse / forward dynamics = numpy RNEA (1e-10 / 1e-9); H: lambda_min > 0.1, cond < 100 | 1.9e-15 / 1.5e-15; 0.171, 32 |
| admittance display started exactly at a singularity | bounded or safe stop, torques within limits; target out of reach (a free dumbbell would go 12 cm in): held on the boundary, <= 3 mm inside, e_pos <= 5 mm, torques < 50 % | 2.0 mm inside, e_pos 2.4 mm, torques <= 22 % |
| ... pushed along the lost direction into reach | graceful: e_pos < 1 cm, torques < 50 % | e_pos <= 2.8 mm, torques <= 29 % (was 3.5-11 cm, then a lunge with 4-6 torques saturated) |
| friction at qd = 0, +-1e-12, +-1e-6 | f(0) = 0; tanh law (1e-14 rel); odd; Lipschitz | 1.5e-16 |
| robot at rest, gravity + friction compensated | bounded: qd < 1e-2 rad/s, e < 1 mm, V / 100 | 2.5e-3 rad/s, 0.5 mm, V / 166 |
| ... default 1e-5 rad encoder | no chatter (< 1 N m per sample) | XFAIL: 11 N m jumps (exact encoder: 0.02) |
| cos(beta) = 0 | euler_rates COS_BETA_ZERO (6), euler_from_rotation EULER_NOT_UNIQUE (8), "cos(beta) = 0", also within eps; 1e-4..2e-9 away: closed form (1e-15 rel); quaternion fine (1e-16) | 1.8e-16 |
| axle vertical | every contact mode: AXLE_VERTICAL (5), "axle is vertical", also within eps; 1e-6, 1e-8 away: 50 digits (1e-13 rel) | 3.1e-15 |
| torus axis / centre circle | refused within eps (1 "torus axis", 2 "centre circle"); 2e-9..1e-6 away: angles (1.2e-16/delta), distance (1e-17 m), J_vr (1.2e-16/delta + 1e-13 rel) | axis 0; circle 1.8e-18/delta, J 2.3e-18/delta |
| servo handle started on the centre circle | exit 2; naming the centre circle and torus.offset | exit 2, the torus' own message and the keys to change |
| 0.1 g masses | rhs = 50 digits (1e-13 rel); display refuses (exit 2, admittance.min_mass_1kHz); guard off: passivity stop within 10 samples; hybrid free flight energy (1e-6) | 2.6e-15; stop at 1 ms |
| stiff shift wall k_wall 1e5, 1e6, 1e7 | bounded (< 0.05 rad past the wall) or safe stop (exit 3), never NaN, torques within limits | 1e5: transducer stop; 1e6, 1e7: run, saturated |
| stiff virtual box k_box 1e6, 1e7 | passivity-observer stop (exit 3) or bounded (< 1 cm into the wall) | exit 3 at 1.7 s / 0.7 s |
| Lame n = 2 .. 100 | push-back = mpmath (2e-16), on the wall (n 1e-15) | 5.6e-17; 1.9e-14 at n = 100 |
| Lame n = 1e3, 1e4; n = 0, -2, 0.5, nan, inf; P at the centre | on the wall (n 1e-15) / ValueError naming n or the centre | fixed: powers of ratios <= 1, validation |
| servo shift.n = 1000 / 0, -2, nan | bounded / exit 2 naming shift.n | runs / exit 2 |
| grazing 2e-9 m (outside gap_tol), 5e-10 m (inside) | no event, energy constant (1e-14 rel) | |
| slow approach 1e-6 m/s | one impact, loss in [0, m v^2 / 2] | 5.0002e-12 J of 5e-12 |
| resting contact under gravity; 8 bangs | no event at rest; no step gains more than the user's work (1e-9 J) | 2.2e-15 J |
| NaN / Inf / 1e200 in pose, speeds, attitude (dumbbell), load and state (hybrid), sensor (servo, admittance) | INPUT_NOT_FINITE (1) "NaN or infinite"; HybridError, state kept; exit 3 within one sample | |
| ... dumbbell force / moment, parameter g; torus; PUMA | a not-finite status (dumbbell 1, its parameters PARAMS_NOT_FINITE 9; torus 5, parameters 6; PUMA 1; PUMA v_s <= 0: 2) | fixed: guards over every input and (torus, dumbbell) every parameter a function reads; every function, every bad value: tests/test_function_guards.py |

Tests marked xfail(strict=True) state behaviour the code does not have yet (bugs found
by this suite and not fixed yet); they turn into failures as soon as the code is fixed, to
be unmarked.  Fixed after the suite found them: the guards of the generated models
(non-finite force, moment, parameters; torus; PUMA), the Lame push-back for huge n and its
validation, shift.n validation, the servo's start-pose message, the reference evaluator's
inexact decimal conversion of the inputs.
"""
import functools
import json
import subprocess
import warnings

import mpmath as mp
import numpy as np
import pytest
import sympy as sp

import reference_robot as ref
from hapgen.runtime import dumbbell_hybrid as dh
from hapgen.codegen import handle
from hapgen.codegen.evaluate import DomainError, ReferenceEvaluator
from hapgen.derivations import dumbbell_identities as di
from hapgen.derivations import lame, puma560_params
from hapgen.derivations.dumbbell import MODES
from hapgen.derivations.spec import input_symbols, param_symbols

LIMITS = np.array([97.6, 186.4, 89.4, 24.2, 20.1, 21.3])        # N m, servo.cpp defaults
JOINT_LOWER = np.array([-2.79, -3.93, -0.79, -1.92, -1.75, -4.64])
JOINT_UPPER = np.array([2.79, 0.79, 3.93, 2.97, 1.75, 4.64])
SAFE_STOPS = ("force/torque transducer at its range", "outside its limits",
              "passivity observer", "watchdog", "torque saturation: joint",
              "torque chatter: joint")
CONTACT_MODES = [m for m in MODES if MODES[m].contacts]


# -- shared machinery ------------------------------------------------------------------------

def mp50(fn):
    """Evaluate ``fn`` with mpmath at 50 digits (locally: mpmath's precision is global)."""
    @functools.wraps(fn)
    def wrapped(*args, **kw):
        with mp.workdps(50):
            return fn(*args, **kw)
    return wrapped


class ExactReference(ReferenceEvaluator):
    """ReferenceEvaluator with the inputs converted *exactly* (sp.Float of the binary
    double).  The stock one goes through repr(), a decimal up to half an ulp away from the
    double; near a singularity (condition ~ 1/delta) that alone moves the 50-digit answer by
    ~1e-16/delta, which would be charged to the code under test."""

    def call(self, function, *inputs, params=None):
        f = self.spec.function(function)
        values = dict(zip(input_symbols(f), np.concatenate(self._inputs(f, inputs))))
        values.update(zip(param_symbols(self.spec.params), self.param_vector(params)))
        subs = {s: sp.Float(float(v), self.digits + 10) for s, v in values.items()}

        def ev(e):
            return sp.sympify(e).evalf(self.digits, subs=subs)
        for name, e in f.locals:
            subs[name] = ev(e)
        self._raise_guard(f, [ev(g.expr) for g in f.guards])
        return [np.array([float(ev(e)) for e in o.exprs]).reshape(o.shape) for o in f.outputs]


@pytest.fixture(scope="module")
def puma(build_dir):
    return handle.load("puma560", build_dir, rebuild=False)


@pytest.fixture(scope="module")
def db(build_dir):
    return handle.load("dumbbell", build_dir, rebuild=False)


@pytest.fixture(scope="module")
def torus(build_dir):
    return handle.load("torus", build_dir, rebuild=False)


@pytest.fixture(scope="module")
def servo_exe(build_dir):
    exe = build_dir / "hapgen_servo"
    assert exe.exists(), f"{exe} was not built"
    return exe


@pytest.fixture(scope="module")
def admittance_exe(build_dir):
    exe = build_dir / "hapgen_admittance"
    assert exe.exists(), f"{exe} was not built"
    return exe


def run_exe(exe, tmp_path, tag, keys):
    """Run hapgen_servo / hapgen_admittance on a config of dotted keys; return the process,
    the JSON summary (or None) and the CSV log (or None)."""
    log = tmp_path / f"{tag}.csv"
    cfg = tmp_path / f"{tag}.cfg"
    keys = {"log": str(log), **keys}
    cfg.write_text("".join(f"{k} = {v}\n" for k, v in keys.items()))
    p = subprocess.run([str(exe), str(cfg)], capture_output=True, text=True, timeout=300)
    summary = json.loads(p.stdout.strip().splitlines()[-1]) if p.stdout.strip() else None
    data = None
    if log.exists() and log.stat().st_size:
        data = np.atleast_1d(np.genfromtxt(log, delimiter=",", names=True))
    return p, summary, data


def torques(d):
    return np.stack([d[f"tau{i}N_m"] for i in range(1, 7)], axis=1)


def all_finite(d):
    return bool(np.isfinite(np.column_stack([d[n] for n in d.dtype.names])).all())


def assert_bounded_or_safe_stop(p, s, d):
    """The universal expectation at a hard case of the closed loop: it runs to the end
    (exit 0) or a safety monitor stops it (exit 3) for a named physical reason - never
    because something went NaN - and every logged number is finite, every torque within its
    limit, the last torque after a stop zero."""
    assert p.returncode in (0, 3), (p.returncode, p.stderr[-500:])
    assert d is not None and len(d) > 0
    assert all_finite(d), "NaN or Inf in the log"
    tau = torques(d)
    assert (np.abs(tau) <= LIMITS + 1e-9).all()
    if p.returncode == 3:
        assert s["status"] == "stopped"
        assert any(r in s["reason"] for r in SAFE_STOPS), s["reason"]
        assert "NaN" not in s["reason"]
        assert not tau[-1].any()
    else:
        assert s["status"] == "ok"


# -- PUMA 560: kinematic singularities --------------------------------------------------------

_P = puma560_params.load()
A2, A3 = _P["dh_standard"]["a"][1], _P["dh_standard"]["a"][2]
D3, D4 = _P["dh_standard"]["d"][2], _P["dh_standard"]["d"][3]
FRICTION = _P["friction_thesis"]


def puma_reference() -> ref.Robot:
    p = _P
    dhs, links = p["dh_standard"], p["links"]
    inertia = np.array([puma560_params.inertia_matrix(i, p) for i in range(6)])
    return ref.Robot(convention="standard", a=np.array(dhs["a"]), d=np.array(dhs["d"]),
                     alpha=np.array(dhs["alpha"]), offset=np.zeros(6),
                     mass=np.array(links["mass"]), com=np.array(links["r"]), inertia=inertia,
                     armature=np.array(links["Jm"]) * np.array(links["G"]) ** 2,
                     gravity=np.array([0.0, 0.0, -p["gravity"]["g"]]))


ROBOT = puma_reference()


def shoulder_factor(q2, q3):
    """Distance of the wrist centre from the joint-1 axis in the arm plane (the shoulder
    offset d3 aside): a2 c2 + a3 c23 - d4 s23, from the DH table."""
    return A2 * np.cos(q2) + A3 * np.cos(q2 + q3) - D4 * np.sin(q2 + q3)


def det_closed_form(q):
    """det J_r = a2 (d4 c3 + a3 s3)(a2 c2 + a3 c23 - d4 s23) s5: elbow, shoulder, wrist."""
    return A2 * (D4 * np.cos(q[2]) + A3 * np.sin(q[2])) * shoulder_factor(q[1], q[2]) * np.sin(q[4])


def _bisect(f, lo, hi, n=200):
    flo = f(lo)
    for _ in range(n):
        mid = 0.5 * (lo + hi)
        if np.sign(f(mid)) == np.sign(flo):
            lo, flo = mid, f(mid)
        else:
            hi = mid
    return 0.5 * (lo + hi)


Q3_FOLDED = np.pi / 2 + np.arctan2(A3, D4)          # 1.6178 rad, within the joint-3 limits
Q3_STRETCHED = -np.pi / 2 + np.arctan2(A3, D4)      # -1.5238 rad, beyond the -0.79 limit
Q2_SHOULDER = _bisect(lambda x: shoulder_factor(x, 0.45), -3.0, -2.0)     # -2.5585 rad

# name: (pose, the joint whose change leaves the singularity)
SINGULAR = {
    "wrist q5=0": (np.array([0.3, -0.8, 0.6, 0.4, 0.0, 0.2]), 4),
    "elbow folded": (np.array([0.2, -1.0, Q3_FOLDED, 0.3, 0.5, -0.2]), 2),
    "elbow stretched": (np.array([0.2, -0.6, Q3_STRETCHED, 0.3, 0.5, -0.2]), 2),
    "shoulder": (np.array([0.2, Q2_SHOULDER, 0.45, 0.3, 0.5, -0.2]), 1),
}


def _pose_twist(t0, t1):
    """Flange-frame [dp; dtheta] from pose t0 to t1 (first order in the difference)."""
    dp = t0[:3, :3].T @ (t1[:3, 3] - t0[:3, 3])
    w = t0[:3, :3].T @ t1[:3, :3]
    return np.concatenate([dp, 0.5 * np.array([w[2, 1] - w[1, 2], w[0, 2] - w[2, 0],
                                               w[1, 0] - w[0, 1]])])


def test_puma_jacobian_determinant_is_the_closed_form(puma):
    """Case: the PUMA's singular set.  Expected: det J_r equals the textbook factorisation
    a2 (d4 c3 + a3 s3)(a2 c2 + a3 c23 - d4 s23) s5 (elbow, shoulder and wrist factors, derived
    by hand from the DH table) to 1e-12 at 300 random poses, so the three singularities below
    are all there are.  Why: sigma_min -> 0 tests need to know where the zeros are, from
    something other than the generated code."""
    rng = np.random.default_rng(71)
    worst = 0.0
    for _ in range(300):
        q = rng.uniform(-np.pi, np.pi, 6)
        worst = max(worst, abs(np.linalg.det(puma.call("jacobian", q)[0]) - det_closed_form(q)))
    assert worst <= 1e-12, worst


@pytest.mark.parametrize("name", list(SINGULAR))
def test_puma_jacobian_at_singularities(puma, name):
    """Case: exactly at the wrist (q5 = 0), elbow (folded, within the joint limits, and
    stretched, beyond them) and shoulder (wrist centre over the joint-1 axis) singularities.
    Expected (bounded error): the generated J_r equals the numpy reference Jacobian to 1e-13
    and five-point differences of the reference forward kinematics to 1e-9; numpy's SVD
    finds sigma_min < 1e-14 with exactly one direction lost (sigma_5 > 1e-3); sigma_min grows
    linearly with the distance from the singular set (sigma_min / delta constant to 1 % for
    delta = 1e-6 .. 1e-8, and > 5e-4: only 8.5e-4 at the folded elbow, which is 4e-4 from
    the shoulder singularity too), so it is a usable detector; moving along the null vector
    changes the pose only to second order.  Why: the display's damped least squares switches on from
    sigma_min, and the Jacobian must stay exact where its inverse does not exist."""
    q, joint = SINGULAR[name]
    j = puma.call("jacobian", q)[0]
    assert np.abs(j - ref.jacobian_tool(ROBOT, q)).max() <= 1e-13
    h = 1e-3
    fk = [ref.fkine(ROBOT, q + k * h * np.eye(6)[i]) for i in range(6) for k in (-2, -1, 1, 2)]
    t0 = ref.fkine(ROBOT, q)
    for i in range(6):
        m2, m1, p1, p2 = fk[4 * i: 4 * i + 4]
        dt = (m2 - 8 * m1 + 8 * p1 - p2) / (12 * h)
        v = t0[:3, :3].T @ dt[:3, 3]
        ws = t0[:3, :3].T @ dt[:3, :3]
        col = np.concatenate([v, [ws[2, 1], ws[0, 2], ws[1, 0]]])
        assert np.abs(col - j[:, i]).max() <= 1e-9, (i, np.abs(col - j[:, i]).max())
    _, s, vt = np.linalg.svd(j)
    assert s[-1] < 1e-14 and s[-2] > 1e-3, s
    ratios = []
    for delta in (1e-6, 1e-7, 1e-8):
        qq = q.copy()
        qq[joint] += delta
        ratios.append(np.linalg.svd(puma.call("jacobian", qq)[0], compute_uv=False)[-1] / delta)
    assert min(ratios) > 5e-4 and np.ptp(ratios) < 0.01 * max(ratios), ratios
    step = 1e-4
    moved = np.linalg.norm(_pose_twist(t0, ref.fkine(ROBOT, q + step * vt[-1])))
    regular = np.linalg.norm(_pose_twist(t0, ref.fkine(ROBOT, q + step * vt[0])))
    assert moved < 50 * step**2 and regular > 0.1 * step, (moved, regular)


def test_minimising_sigma_min_finds_the_folded_elbow(puma):
    """Case: the elbow singularity found numerically, by minimising sigma_min of the
    generated J_r over q3 at q2 = -1 (golden section).  Expected: the minimiser is the closed
    form pi/2 + atan2(a3, d4) = 1.6178 rad to 1e-7 rad, with sigma_min < 1e-12 there.  Why it
    is the *folded* arm (the stretched one, -1.5238 rad, is beyond the joint-3 limit of
    -0.79 rad): folded, the wrist centre comes back to within 0.5 mm of the joint-1 axis
    because a2 = 0.4318 m ~ sqrt(a3^2 + d4^2) = 0.4323 m, so on the PUMA 560 the reachable
    elbow singularity is always (almost) a shoulder singularity too."""
    def smin(x):
        return np.linalg.svd(puma.call("jacobian", [0, -1.0, x, 0, 0.5, 0])[0],
                             compute_uv=False)[-1]
    a, b = 1.2, 2.0
    g = (np.sqrt(5) - 1) / 2
    while b - a > 1e-12:
        c, d = b - g * (b - a), a + g * (b - a)
        if smin(c) < smin(d):
            b = d
        else:
            a = c
    x = 0.5 * (a + b)
    assert abs(x - Q3_FOLDED) < 1e-7, (x, Q3_FOLDED)
    assert smin(Q3_FOLDED) < 1e-12
    assert JOINT_LOWER[2] <= Q3_FOLDED <= JOINT_UPPER[2] and not (
        JOINT_LOWER[2] <= Q3_STRETCHED <= JOINT_UPPER[2])
    assert abs(shoulder_factor(-1.0, Q3_FOLDED)) < 5e-4      # and nearly a shoulder singularity


@mp50
def friction_reference(qd, v_s=1e-3):
    """The APPENDIX law with the Coulomb step smoothed by tanh(qd / v_s) (README), typed in
    from the parameter file, in mpmath."""
    out = []
    for i, x in enumerate(qd):
        x = mp.mpf(float(x))
        t = mp.tanh(x / v_s)
        if x >= 0:
            out.append(FRICTION["viscous_pos"][i] * x + FRICTION["coulomb_pos"][i] * t)
        else:
            out.append(FRICTION["viscous_neg"][i] * x - FRICTION["coulomb_neg"][i] * t)
    return np.array([float(v) for v in out])


@pytest.mark.parametrize("name", list(SINGULAR))
def test_puma_dynamics_are_regular_at_kinematic_singularities(puma, name):
    """Case: inverse and forward dynamics at the kinematic singularities.  Expected (bounded
    error): inverse dynamics = numpy RNEA + friction to 1e-10 relative, forward dynamics =
    the reference mass matrix solve to 1e-9 relative, with the user's wrench F_r, at 20
    random speeds; H's smallest eigenvalue > 0.1 kg m^2 and condition < 100.  Why: J_r enters
    the dynamics only as J_r^T F_r (no inverse), so nothing in (3.5) is singular there."""
    q, _ = SINGULAR[name]
    h = puma.call("inertia", q)[0]
    lam = np.linalg.eigvalsh(h)
    assert lam[0] > 0.1 and lam[-1] / lam[0] < 100, lam
    rng = np.random.default_rng(72)
    for _ in range(20):
        qd, qdd, F = rng.uniform(-2, 2, 6), rng.uniform(-5, 5, 6), rng.uniform(-20, 20, 6)
        fric = friction_reference(qd)
        tau = puma.call("inverse_dynamics", q, qd, qdd, F)[0]
        expected = ref.rnea(ROBOT, q, qd, qdd, f_ext=-F) + fric
        assert np.abs(tau - expected).max() <= 1e-10 * np.abs(expected).max()
        tau_in = rng.uniform(-30, 30, 6)
        qdd_c = puma.call("forward_dynamics", q, qd, tau_in, F)[0]
        bias = ref.rnea(ROBOT, q, qd, np.zeros(6), f_ext=-F) + fric
        qdd_ref = np.linalg.solve(ref.mass_matrix(ROBOT, q), tau_in - bias)
        assert np.abs(qdd_c - qdd_ref).max() <= 1e-9 * np.abs(qdd_ref).max()


# the admittance display started exactly at a singularity, pushed along the lost direction
# (a force along base y, or a moment about the wrist's lost axis) and back
_FOLDED_Q0 = f"0 -1.0 {float(Q3_FOLDED)!r} 0 0.5 0"
_SHOULDER_Q0 = f"0 {float(Q2_SHOULDER)!r} 0.45 0 0.5 0"
ADM_SINGULAR = {
    # name: (q0, force (N), moment (N m), the push leaves the reachable workspace)
    "wrist, lost rotation": ("0 -1.0 0.45 0 0 0", (0, 0, 0), (0.0287, 0, -0.0176), False),
    "folded elbow, outward": (_FOLDED_Q0, (0, -4, 0), (0, 0, 0), False),
    "folded elbow, towards the axis": (_FOLDED_Q0, (0, 4, 0), (0, 0, 0), True),
    "shoulder, outward": (_SHOULDER_Q0, (0, -4, 0), (0, 0, 0), False),
    "shoulder, towards the axis": (_SHOULDER_Q0, (0, 4, 0), (0, 0, 0), True),
}


def _pulse(v):
    return (f"0 0 0 0  0.3 {v[0]} {v[1]} {v[2]}  0.6 0 0 0  1.0 0 0 0  "
            f"1.3 {-v[0]} {-v[1]} {-v[2]}  1.6 0 0 0")


@pytest.fixture(scope="module")
def admittance_at_singularities(admittance_exe, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("adm_singular")
    out = {}
    for i, (name, (q0, f, m, _)) in enumerate(ADM_SINGULAR.items()):
        out[name] = run_exe(admittance_exe, tmp, f"s{i}", {
            "display": "dumbbell", "user.mode": "script", "duration": 2, "robot.q0": q0,
            "user.script": _pulse(f), "user.script_moment": _pulse(m), "dumbbell.box": 1.0})
    return out


def workspace_excess(d):
    """How far the dumbbell's centre is inside the cylinder of radius d3 about the joint-1
    axis, where the flange (= the wrist centre, d6 = 0) cannot go: max(0, d3 - r)."""
    return np.maximum(0.0, D3 - np.hypot(d["xdm"], d["ydm"]))


def free_dumbbell_inward(d, mass=10.0, dt=1e-3):
    """How far a free dumbbell (m_D + m_w1 + m_w2 = 10 kg, the defaults) would have moved
    towards the joint-1 axis under the logged user force, from the start: the double integral
    of the force's component along the inward radius of the start position, over the mass."""
    r0 = np.array([d["xdm"][0], d["ydm"][0]])
    inward = -r0 / np.linalg.norm(r0)
    force = d["Fu_xN"] * inward[0] + d["Fu_yN"] * inward[1]
    return np.cumsum(np.cumsum(force) / mass * dt) * dt


@pytest.mark.parametrize("name", list(ADM_SINGULAR))
def test_admittance_display_started_at_a_singularity_stays_bounded(admittance_at_singularities,
                                                                   name):
    """Case: the admittance display (DLS inverse, computed torque) started exactly on the
    wrist, folded-elbow or shoulder singularity and pushed along the lost direction.
    Expected: bounded or a safe stop - finite log, torques within their limits, sigma_min
    logged ~0 at the start (< 1e-10: detected); where the push would take the dumbbell into
    the cylinder of radius d3 round the joint-1 axis that the flange cannot enter (a free
    dumbbell under the logged user force would go more than 5 cm in), the display's proxy
    holds the dumbbell on the boundary: at most 3 mm inside (its lead on the arm along the
    lost direction is bounded by 2 mm), e_pos <= its distance inside + 5 mm, torques below
    50 % of their limits; otherwise the handle is back on the dumbbell (< 5 mm) at the end.
    Why: a singular J_r must not turn into unbounded joint rates or NaN torques, and the
    user should feel the workspace boundary as the wall it is."""
    p, s, d = admittance_at_singularities[name]
    unreachable = ADM_SINGULAR[name][3]
    assert_bounded_or_safe_stop(p, s, d)
    assert d["sigma_min1"][:5].min() < 1e-10
    if unreachable:
        assert free_dumbbell_inward(d).max() > 0.05        # the push really aims out of reach
        assert workspace_excess(d).max() <= 0.003           # ... and the proxy holds it back
        assert (d["e_posm"] <= workspace_excess(d) + 0.005).all()
        assert (np.abs(torques(d)).max(axis=0) < 0.5 * LIMITS).all()
    elif p.returncode == 0:
        assert d["e_posm"][-1] < 0.005 and d["e_rotrad"][-1] < 0.01


@pytest.mark.parametrize("name", [n for n, c in ADM_SINGULAR.items() if not c[3]])
def test_admittance_display_leaves_a_singularity_gracefully(admittance_at_singularities, puma,
                                                           name):
    """Case: as above, pushed along the lost direction into reachable space.  Expected:
    graceful degradation as near (not at) the singularities (tests/test_admittance.py): the
    error stays within 1 cm and the torques below 50 % of their limits.  What the display
    does (runtime/servo/admittance.cpp): the dumbbell's lead on q_d along the lost direction
    is bounded (a proxy: the user feels a stiff constraint), joint motion along the null
    vector is speed- and acceleration-limited, and at a fold that opens (the shoulder) q_d
    escapes along the null vector to the side the user pushes towards, as fast as the
    dumbbell presses on the proxy.  At the shoulder the display must also really leave
    (assert_display_gives_way: sigma_min > dls_eps, >= 2 cm out): a display that held the
    user on the fold forever would pass the bounds alone.  Before, the error built up to
    3.5-11 cm at q_d's standstill and the arm lunged after it with four to six torques
    saturated; then it held the dumbbell 2-4 mm out (sigma_min <= 0.0055).  Why: the user
    holds the handle; a saturated lunge of the arm is what a haptic display must never do,
    and a wall where the arm can go is not the dumbbell."""
    p, s, d = admittance_at_singularities[name]
    e_max = d["e_posm"].max()
    fraction = (np.abs(torques(d)).max(axis=0) / LIMITS).round(2)
    assert p.returncode == 0 and e_max < 0.01 and (fraction < 0.5).all(), (
        p.returncode, e_max, fraction)
    if name in FOLDS_THAT_OPEN:
        assert_display_gives_way(puma, d)


# The reachable folds whose null vector opens (kappa != 0): pushed outward, the display must
# give way.  The folded elbow's does not (see the xfail below).
FOLDS_THAT_OPEN = ("shoulder, outward",)
DLS_EPS = 0.05                      # admittance.dls_eps, the default the fixture runs with


def arm_sigma_min(puma, d):
    """Smallest singular value of J_r at the logged joint angles of the arm, by numpy's SVD of
    the generated Jacobian (the display finds it by inverse iteration, at q_d)."""
    q = np.stack([d[f"q{i}rad"] for i in range(1, 7)], axis=1)
    return np.array([np.linalg.svd(np.reshape(puma.call("jacobian", qi)[0], (6, 6)),
                                   compute_uv=False)[-1] for qi in q])


def assert_display_gives_way(puma, d):
    """The arm leaves the singular set: sigma_min of J_r above dls_eps, where the damping is
    zero and the DLS renders the free dumbbell again; and the user feels it give way: the
    dumbbell, and the handle with it, go at least 2 cm out from the joint-1 axis - ten times
    the proxy's 2 mm lead, so not the proxy's compliance - but no further than a free 10 kg
    dumbbell under the logged user force (+ that lead): the escape follows the user, it
    never drives the dumbbell."""
    sigma = arm_sigma_min(puma, d)
    out_d = np.hypot(d["xdm"], d["ydm"]) - np.hypot(d["xdm"][0], d["ydm"][0])
    out_r = np.hypot(d["xm"], d["ym"]) - np.hypot(d["xm"][0], d["ym"][0])
    free_out = -free_dumbbell_inward(d)
    assert sigma.max() > DLS_EPS, sigma.max()
    assert out_d.max() >= 0.02 and out_r.max() >= 0.02, (out_d.max(), out_r.max())
    assert out_d.max() <= free_out.max() + 0.002, (out_d.max(), free_out.max())


@pytest.mark.xfail(strict=True, reason=(
    "the folded elbow's null vector (q2 against q5) turns the folded arm about the joint-2 "
    "axis the wrist centre lies on, a self-motion along which nothing opens (kappa ~ 1e-6): "
    "the fold opens outward only 0.57 rad further along it (q2 = -1.57), and from there "
    "sigma needs ~0.7 rad more along q1 with q3 (kappa 0.068 m/rad^2); the escape takes no "
    "such two-stage path (and at its limits it would need about a second of push, against "
    "this push's 0.6 s), so the display holds the dumbbell 2 mm out"))
def test_admittance_display_gives_way_at_the_folded_elbow(admittance_at_singularities, puma):
    """Case, expected, why: as for the shoulder in the test above."""
    assert_display_gives_way(puma, admittance_at_singularities["folded elbow, outward"][2])


# -- PUMA friction at zero velocity ------------------------------------------------------------

def test_friction_at_and_around_zero_velocity(puma):
    """Case: the Coulomb step of the APPENDIX law at qd = 0.  Expected (bounded, defined):
    f(0) = 0 exactly (as the APPENDIX); at qd = +-1e-12 and +-1e-6 rad/s the smoothed law
    B qd + Tc tanh(qd / v_s) (v_s = 1e-3) to 1e-14 relative against mpmath; odd in sign;
    Lipschitz: |f(d) - f(-d)| <= 2 (B + Tc / v_s) d; finite at a subnormal speed and at
    1e6 rad/s.  Why: the plant's right-hand side must be Lipschitz for RK4, and a sign()
    would make f(0) undefined."""
    assert np.all(puma.call("friction", np.zeros(6))[0] == 0.0)
    lip = (np.maximum(FRICTION["viscous_pos"], FRICTION["viscous_neg"])
           + np.maximum(FRICTION["coulomb_pos"], np.abs(FRICTION["coulomb_neg"])) / 1e-3)
    for delta in (1e-12, 1e-6):
        up = puma.call("friction", np.full(6, delta))[0]
        down = puma.call("friction", np.full(6, -delta))[0]
        for got, qd in ((up, np.full(6, delta)), (down, np.full(6, -delta))):
            want = friction_reference(qd)
            assert np.abs(got - want).max() <= 1e-14 * np.abs(want).max()
        assert (up > 0).all() and (down < 0).all()
        assert (np.abs(up - down) <= 2 * lip * delta * (1 + 1e-12)).all()
    tiny = puma.call("friction", np.full(6, 5e-324))[0]
    assert np.isfinite(tiny).all() and (tiny >= 0).all()
    assert np.isfinite(puma.call("friction", np.full(6, 1e6))[0]).all()


@pytest.fixture(scope="module")
def at_rest_runs(servo_exe, tmp_path_factory):
    """The robot coming to rest on the torus, hand off, gravity and friction compensated:
    with the default encoder (1e-5 rad) and an exact one, under the default compensation
    ("stick"), and with the default encoder under the two other laws."""
    tmp = tmp_path_factory.mktemp("rest")
    keys = {"duration": 3, "user.mode": "none", "torus.offset": 0.005}
    return {"default": run_exe(servo_exe, tmp, "default", keys),
            "exact": run_exe(servo_exe, tmp, "exact", {**keys, "robot.encoder_resolution": 1e-12}),
            "resolution": run_exe(servo_exe, tmp, "resolution",
                                  {**keys, "robot.friction_comp_mode": "resolution"}),
            "speed": run_exe(servo_exe, tmp, "speed", {**keys, "robot.friction_comp_mode": "speed"})}


@pytest.mark.parametrize("encoder", ["default", "exact", "resolution", "speed"])
def test_robot_at_rest_under_compensation_is_bounded(at_rest_runs, encoder):
    """Case: the simulated PUMA at rest (started 5 mm off the torus, no hand): the plant's
    friction and the controller's compensation both sit on the tanh step at qd ~ 0.
    Expected (bounded): runs to the end, over the last second |qd| < 1e-2 rad/s and the
    handle within 1 mm of the torus; (5.19) V falls by 100x; torques finite and in limits.
    Why: the friction step must neither blow up the plant nor hold the robot off the torus."""
    p, s, d = at_rest_runs[encoder]
    assert p.returncode == 0, p.stderr[-300:]
    assert_bounded_or_safe_stop(p, s, d)
    late = d["ts"] > 2.0
    qd = np.stack([d[f"qd{i}rads"] for i in range(1, 7)], axis=1)[late]
    assert np.abs(qd).max() < 1e-2
    assert np.abs(d["e_normalm"][late]).max() < 1e-3
    assert d["VJ"][-1] < 0.01 * d["VJ"][0]
    if encoder in ("exact", "resolution"):     # exact encoder: the torques settle too; and
        # with the default encoder when the compensation knows its resolution: no buzz
        assert np.abs(np.diff(torques(d)[late], axis=0)).max() < 1.0


def test_robot_at_rest_does_not_chatter_with_the_default_encoder(at_rest_runs):
    """Case: as above with the default 1e-5 rad encoder and the default compensation
    ("stick").  Expected: no torque chatter at rest - less than 1 N m change from one sample
    to the next over the last second, what the exact encoder gives - while the raw law
    ("speed") on the same encoder does jump by more than the Coulomb level's half on joint
    2 (the defect this law removes).  Why: a speed differentiated from an encoder of
    resolution r at rate f moves in steps of r f = 1e-2 rad/s = 10 v_s, so below r f it
    cannot tell motion from a count toggling at rest, and a Coulomb term switched by it
    buzzes in the user's hand.  "stick" switches on the speed only where it is resolved
    (|qd_est| >= r f) and inside that band - Karnopp's stick band - compensates the Coulomb
    level in the direction of the net drive (display torque plus J^T of the measured hand
    wrench, low-passed), which does not toggle with the counts; unlike "resolution" it
    leaves no band of speeds with the plant's Coulomb friction uncompensated, the
    stick-slip that threw the shift display's handle into a wall (tests/test_servo.py)."""
    late = at_rest_runs["default"][2]["ts"] > 2.0
    jump = {k: np.abs(np.diff(torques(at_rest_runs[k][2])[late], axis=0)).max(axis=0)
            for k in ("default", "exact", "speed")}
    assert jump["default"].max() < 1.0, jump
    assert jump["exact"].max() < 1.0, jump
    assert jump["speed"][1] > 0.5 * FRICTION["coulomb_pos"][1], jump     # the old default


# -- dumbbell: cos(beta) = 0 and the vertical axle ----------------------------------------------

@mp50
def euler_rates_closed_form(e, w):
    """(3.44) for R = Rz(alpha) Ry(beta) Rx(gamma) and body rates w, in mpmath."""
    a, b, g = (mp.mpf(float(x)) for x in e)
    wx, wy, wz = (mp.mpf(float(x)) for x in w)
    k = wy * mp.sin(g) + wz * mp.cos(g)
    return np.array([float(k / mp.cos(b)), float(wy * mp.cos(g) - wz * mp.sin(g)),
                     float(wx + k * mp.tan(b))])


def test_euler_closed_form_is_the_kinematics():
    """The closed form used as the reference below is right: R(e)^T dR(e(t))/dt = [w]x, by
    central differences of reference_dumbbell.euler_zyx, at regular beta (to 1e-8)."""
    import reference_dumbbell as rd
    rng = np.random.default_rng(73)
    for _ in range(20):
        e = rng.uniform(-1.2, 1.2, 3)
        w = rng.uniform(-2, 2, 3)
        ed = euler_rates_closed_form(e, w)
        h = 1e-6
        dr = (rd.euler_zyx(*(e + h * ed)) - rd.euler_zyx(*(e - h * ed))) / (2 * h)
        ws = rd.euler_zyx(*e).T @ dr
        assert np.abs(np.array([ws[2, 1], ws[0, 2], ws[1, 0]]) - w).max() < 1e-8


def test_cos_beta_zero_is_refused_and_its_neighbourhood_is_exact(db):
    """Case: beta = 90 deg, where ZYX Euler angles lose alpha - gamma.  Expected (clear error):
    euler_rates returns COS_BETA_ZERO (6), euler_from_rotation EULER_NOT_UNIQUE (8), saying
    "cos(beta) = 0", also within eps (cos beta = 5e-10); (bounded error) at
    delta = pi/2 - beta = 1e-4, 1e-7, 2e-9 the rates (which grow like 1/delta, to 1.7e8 rad/s)
    are within 1e-15 relative of the closed form in mpmath.  Why: near the singularity a
    refusal is needed only where there is no answer; elsewhere the answer must be exact."""
    w = np.array([0.1, 0.2, 0.3])
    for beta in (np.pi / 2, np.pi / 2 - 5e-10, -np.pi / 2):
        with pytest.raises(DomainError, match=r"cos\(beta\) = 0") as e:
            db.call("euler_rates", [0.1, beta, 0.2], w)
        assert e.value.code == 6
    with pytest.raises(DomainError, match=r"cos\(beta\) = 0.*alpha and gamma are not unique") as e:
        db.call("euler_from_rotation", di.ry(np.pi / 2))
    assert e.value.code == 8          # EULER_NOT_UNIQUE: its own code, its own message
    for delta in (1e-4, 1e-7, 2e-9):
        e = np.array([0.1, np.pi / 2 - delta, 0.2])
        got = db.call("euler_rates", e, w)[0]
        want = euler_rates_closed_form(e, w)
        assert np.abs(got - want).max() <= 1e-15 * np.abs(want).max(), (delta, got, want)


def test_quaternion_path_has_no_singularity_at_beta_90(db):
    """Case: the same attitude (beta = 90 deg) in a quaternion.  Expected: no refusal;
    quaternion_rates = 1/2 q (x) (0, w) (typed in, Hamilton product) to 1e-16 and
    rotation_quaternion = Ry(90 deg) to 1e-15.  Why: this is why the hybrid module
    integrates quaternions."""
    q = np.array([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0])
    w = np.array([0.1, 0.2, 0.3])
    q0, qv = q[0], q[1:]
    want = 0.5 * np.concatenate([[-qv @ w], q0 * w + np.cross(qv, w)])
    assert np.abs(db.call("quaternion_rates", q, w)[0] - want).max() < 1e-16
    assert np.abs(db.call("rotation_quaternion", q)[0] - di.ry(np.pi / 2)).max() < 1e-15


def test_vertical_axle_is_refused_in_every_contact_mode(db):
    """Case: the axle vertical (Ry(90 deg): the body x axis, the axle, along -z), where the
    lowest point of a wheel is the whole rim.  Expected (clear error): every contact mode's
    mass matrix, speeds, rhs and constraints return AXLE_VERTICAL (5), "axle is vertical",
    also within eps (tilt 5e-10); the free, rigid and locked modes, which have no contact
    point, accept the pose and give finite accelerations.  Why: the contact point, and so
    the constraint, is undefined there."""
    for tilt in (0.0, 5e-10):
        rot = di.ry(np.pi / 2 - tilt)
        for mode in CONTACT_MODES:
            n = len(MODES[mode].speeds)
            calls = {"mass_matrix": (rot,), "speeds": (rot, np.zeros(n)),
                     "rhs": (rot, np.zeros(n), np.zeros(3), np.zeros(3)),
                     "constraints": (rot, np.zeros(3), np.zeros(8))}
            for fn, args in calls.items():
                with pytest.raises(DomainError, match="axle is vertical") as e:
                    db.call(f"{mode}_{fn}", *args)
                assert e.value.code == 5, (mode, fn)
    for mode in ("free", "rigid", "locked"):
        n = len(MODES[mode].speeds)
        out = db.call(f"{mode}_rhs", di.ry(np.pi / 2), np.full(n, 0.3), [1.0, 2.0, 3.0],
                      [0.1, 0.0, 0.2])
        assert all(np.isfinite(o).all() for o in out)


@pytest.mark.parametrize("mode", ["sliding_w1", "rolling_w2"])
def test_axle_near_vertical_is_exact(db, mode):
    """Case: the axle 1e-6 and 1e-8 rad from vertical (|cos beta| ~ tilt: the contact point
    runs round the rim, the accelerations reach 9e5).  Expected (bounded error): the rhs
    (accelerations, speed rates, contact forces) within 1e-13 relative of the 50-digit
    evaluation on the exact inputs.  Why: the guard refuses only within eps; just outside it
    the generated code must not lose the digits the conditioning leaves."""
    mpe = ExactReference(db.spec)
    v = np.array([0.3, -0.2, 0.1, 0.5, -0.4, 0.2, 1.0])[: len(MODES[mode].speeds)]
    for tilt in (1e-6, 1e-8):
        rot = di.ry(np.pi / 2 - tilt)
        args = (rot, v, [1.0, -2.0, 3.0], [0.01, 0.02, -0.01])
        got = db.call(f"{mode}_rhs", *args, params={"g": 9.81})
        want = mpe.call(f"{mode}_rhs", *args, params={"g": 9.81})
        for a, b in zip(got, want):
            assert np.abs(a - b).max() <= 1e-13 * max(np.abs(b).max(), 1e-300), (tilt, a, b)


# -- torus: axis and centre circle ---------------------------------------------------------------

TP = {"L1": 0.20, "L2": 0.08, "x_C": 0.1, "y_C": -0.2, "z_C": 0.3}
TC = np.array([TP["x_C"], TP["y_C"], TP["z_C"]])


def near_axis(delta):
    return TC + [0.6 * delta, 0.05, 0.8 * delta]


def near_circle(delta):
    return TC + [TP["L1"] * np.sin(0.7), delta, TP["L1"] * np.cos(0.7)]


@mp50
def nearest_closed_form(x):
    """The nearest point of the torus by geometry, in mpmath on the exact inputs: theta1 from
    the direction in the xz plane, theta2 from the point in the tube's half plane, and the
    distance |sqrt((rho - L1)^2 + dy^2) - L2|."""
    dx, dy, dz = (mp.mpf(float(a)) - mp.mpf(b) for a, b in zip(x, TC))
    rho = mp.sqrt(dx**2 + dz**2)
    return (np.array([float(mp.atan2(dx, dz)), float(mp.atan2(-dy, rho - TP["L1"]))]),
            abs(mp.sqrt((rho - TP["L1"]) ** 2 + dy**2) - TP["L2"]))


@mp50
def torus_distance(theta, x):
    t1, t2 = (mp.mpf(float(a)) for a in theta)
    ring = TP["L1"] + TP["L2"] * mp.cos(t2)
    e = (TP["x_C"] + mp.sin(t1) * ring, TP["y_C"] - TP["L2"] * mp.sin(t2),
         TP["z_C"] + mp.cos(t1) * ring)
    return mp.sqrt(sum((mp.mpf(float(a)) - b) ** 2 for a, b in zip(x, e)))


@pytest.mark.parametrize("function", ["closest_point", "closest_point_jacobian",
                                      "error_jacobian", "impedance_terms"])
def test_torus_axis_and_centre_circle_are_refused(torus, function):
    """Case: x_r on the torus axis or the tube's centre circle (exactly, and eps/2 away).
    Expected (clear error): TORUS_ON_TORUS_AXIS (1) "torus axis" / TORUS_ON_CENTRE_CIRCLE (2)
    "centre circle".  Why: there every theta1 (theta2) is a nearest point."""
    for delta in (0.0, 5e-10):
        with pytest.raises(DomainError, match="torus axis") as e:
            torus.call(function, near_axis(delta), params=TP)
        assert e.value.code == 1
        with pytest.raises(DomainError, match="centre circle") as e:
            torus.call(function, near_circle(delta), params=TP)
        assert e.value.code == 2


@pytest.mark.parametrize("where", ["axis", "centre circle"])
def test_torus_just_outside_eps_is_accurate(torus, where):
    """Case: x_r 2 eps (2e-9 m), 1e-8 and 1e-6 m from the axis or the centre circle.
    Expected (bounded error; not refused): the nearest point is right - its distance from
    x_r equals the exact distance to 1e-17 m; the angles are within 1.2e-16 / delta rad of
    the closed form (the unavoidable rounding of rho - L1 in a double, divided by delta:
    measured 1.8e-18 / delta on the circle, 0 on the axis) and J_vr (~1/delta) within
    1.2e-16 / delta + 1e-13 relative of the 50-digit evaluation on the exact input.  (At
    exactly eps the guard's answer depends on rounding: either is right.)  Why: the guard
    must refuse only where the answer is not unique, and the display uses J_vr near the
    axis."""
    mpe = ExactReference(torus.spec)
    for delta in (2e-9, 1e-8, 1e-6):
        x = near_axis(delta) if where == "axis" else near_circle(delta)
        theta = torus.call("closest_point", x, params=TP)[0]
        want, dist = nearest_closed_form(x)
        assert np.abs(theta - want).max() <= 1.2e-16 / delta, (delta, theta - want)
        assert abs(torus_distance(theta, x) - dist) <= 1e-17
        j = torus.call("closest_point_jacobian", x, params=TP)[0]
        jr = mpe.call("closest_point_jacobian", x, params=TP)[0]
        assert np.abs(j - jr).max() <= (1.2e-16 / delta + 1e-13) * np.abs(jr).max()


def test_servo_started_on_the_centre_circle_is_refused(servo_exe, tmp_path):
    """Case: the handle placed on the torus' centre circle (torus.offset = -L2).  Expected:
    refused as a configuration error (exit 2), no run.  Why: there is no nearest point."""
    p, s, d = run_exe(servo_exe, tmp_path, "circle", {"duration": 0.2, "torus.offset": -0.08})
    assert p.returncode == 2 and s is None


def test_servo_started_on_the_centre_circle_names_the_problem(servo_exe, tmp_path):
    """Expected (clear error): stderr names the centre circle and the key torus.offset."""
    p, s, d = run_exe(servo_exe, tmp_path, "circle", {"duration": 0.2, "torus.offset": -0.08})
    assert "centre circle" in p.stderr and "torus.offset" in p.stderr, p.stderr


# -- small masses ------------------------------------------------------------------------------

SMALL = {"m_D": 1e-4, "m_w1": 1e-5, "m_w2": 3e-5, "r": 1e-3}        # 0.1 g, I ~ 1e-11 kg m^2


@pytest.mark.parametrize("mode", ["free", "sliding_w1", "rolling_both"])
def test_small_masses_rhs_is_exact(db, mode):
    """Case: a 0.1 g dumbbell (inertias ~1e-11 kg m^2, accelerations ~1e5).  Expected
    (bounded error): the rhs within 1e-13 relative of 50 digits on the exact inputs, at two
    poses on the mode's contact manifold.  Why: 7.1 saw instability with small masses; the
    model itself must not be where it comes from."""
    mpe = ExactReference(db.spec)
    rng = np.random.default_rng(74)
    for _ in range(2):
        prm = {**di.random_params(rng), **SMALL}
        rot, _ = di.manifold_pose(mode, prm, rng)
        args = (rot, rng.uniform(-3, 3, len(MODES[mode].speeds)), rng.uniform(-1e-3, 1e-3, 3),
                rng.uniform(-1e-6, 1e-6, 3))
        got = db.call(f"{mode}_rhs", *args, params=prm)
        want = mpe.call(f"{mode}_rhs", *args, params=prm)
        for a, b in zip(got, want):
            assert np.abs(a - b).max() <= 1e-13 * max(np.abs(b).max(), 1e-300)


def test_small_masses_are_refused_or_stopped_by_the_display(admittance_exe, tmp_path):
    """Case: the 0.1 g dumbbell on the admittance display at 1 kHz.  Expected: refused before
    the run (exit 2) naming admittance.min_mass_1kHz; with that guard (and the inertia one)
    turned off, a safe stop by the passivity observer (exit 3) within the first 10 samples,
    with zero torques at the stop.  Why: below ~3.6 g the sampled loop is unstable (hapgen
    stability); it must not start, and if forced to, must stop before the arm moves."""
    keys = {"display": "dumbbell", "user.mode": "script", "duration": 1,
            **{f"dumbbell.{k}": v for k, v in SMALL.items()},
            "user.script": "0 0 0 0  0.3 0.01 0 0  0.6 0 0 0"}
    p, s, d = run_exe(admittance_exe, tmp_path, "small", keys)
    assert p.returncode == 2 and "admittance.min_mass_1kHz" in p.stderr, p.stderr
    p, s, d = run_exe(admittance_exe, tmp_path, "small_forced",
                      {**keys, "admittance.min_mass_1kHz": 0, "admittance.min_inertia_1kHz": 0})
    assert p.returncode == 3 and "passivity observer" in s["reason"], s
    assert s["t_end"] <= 0.01
    assert all_finite(d) and not torques(d)[-1].any()


# -- stiff walls -------------------------------------------------------------------------------

@pytest.mark.parametrize("k_wall", [1e5, 1e6, 1e7])
def test_stiff_shift_wall_is_bounded_or_stops_safely(servo_exe, tmp_path, k_wall):
    """Case: the shift display's Lame wall 5x to 500x stiffer than the default 2e4 N/m at
    1 kHz, the hand pulling the handle 0.15 rad past the end of the gate.  Expected: bounded
    (exit 0: the handle no more than 0.05 rad past the wall, within 2 cm of the torus) or a
    safe stop (exit 3: transducer range, joint limit); never NaN, torques within limits
    (saturation is the clamp working).  Measured: 1e5 stops on the transducer range at 1.6 s,
    1e6 and 1e7 run with saturated torques.  Why: an explicit wall at k h^2 / m >> 1 is
    unstable; the loop must clamp or stop, not diverge."""
    p, s, d = run_exe(servo_exe, tmp_path, "wall", {
        "duration": 2, "display": "shift", "user.hand_k": 1500, "shift.detent": 0,
        "shift.k_wall": k_wall, "user.path": "waypoints", "torus.theta_start": "-0.25 0.2",
        "user.waypoints": "-0.25 0.2 0  -0.25 0.5 0.5  -0.25 0.5 2"})
    assert_bounded_or_safe_stop(p, s, d)
    assert d["wall1"].any()                                    # it did hit the wall
    if p.returncode == 0:
        assert d["theta2rad"].max() < 0.35 + 0.05
        assert np.abs(d["e_normalm"][d["ts"] > 0.3]).max() < 0.02


@pytest.mark.parametrize("k_box", [1e6, 1e7])
def test_stiff_virtual_box_stops_safely(admittance_exe, tmp_path, k_box):
    """Case: the admittance display's virtual box (7.1) at k_box = 1e6, 1e7 N/m (default
    2e3), the 10 kg dumbbell thrown into it at 0.45 m/s.  Expected: a safe stop by the
    passivity observer (exit 3) - the explicit spring generates energy - or a bounded run;
    never NaN, torques within limits, the dumbbell no more than 1 cm into the wall.  Why: the
    observer is the monitor for exactly this (the user cannot feel the difference between a
    too-light and a too-stiff virtual object)."""
    p, s, d = run_exe(admittance_exe, tmp_path, "box", {
        "display": "dumbbell", "user.mode": "script", "duration": 3, "dumbbell.box": 0.05,
        "dumbbell.k_box": k_box, "user.script": "0 0 0 0  0.3 0 0 0  0.6 15 0 0  0.9 0 0 0"})
    assert_bounded_or_safe_stop(p, s, d)
    assert (d["xdm"] - d["xdm"][0]).max() < 0.05 + 0.01
    if p.returncode == 3:
        assert "passivity observer" in s["reason"]


# -- Lame exponents ----------------------------------------------------------------------------

LA, LB = 0.35, 0.31          # the shift pattern's outer curve (travel, gate + channel)


def lame_points(n_points, seed):
    rng = np.random.default_rng(seed)
    ang = rng.uniform(-np.pi, np.pi, n_points)
    scale = rng.uniform(0.3, 3.0, n_points)
    return np.stack([LA * np.cos(ang), LB * np.sin(ang)], axis=1) * scale[:, None]


@mp50
def lame_reference(p, n):
    d = [mp.mpf(float(v)) for v in p]
    s = (abs(d[0] / LA) ** n + abs(d[1] / LB) ** n) ** (-mp.mpf(1) / n)
    return np.array([float(d[0] * s), float(d[1] * s)])


@mp50
def lame_residual(p, n):
    """|rho(P_d) - 1| of the returned double point, in mpmath."""
    return float(abs(abs(mp.mpf(float(p[0])) / LA) ** n + abs(mp.mpf(float(p[1])) / LB) ** n - 1))


@pytest.mark.parametrize("n", [2, 3, 4, 7.5, 12, 40, 100])
def test_lame_push_back_lies_on_the_wall(n):
    """Case: the push-back of derivations/lame.py for exponents from the ellipse (2) to
    nearly square corners (100), points from 0.3x to 3x the curve (inside and outside).
    Expected (bounded error): within 2e-16 m (1 ulp) of the mpmath point on the ray; on the wall,
    |rho(P_d) - 1| <= n 1e-15 (rho amplifies the last-bit rounding of P_d by n: measured
    2.2e-14 at n = 100).  Why: servo.cpp uses the same formula for the walls."""
    worst = worst_on = 0.0
    for p in lame_points(200, 75):
        got = lame.push_back(p, (0.0, 0.0), LA, LB, n)
        worst = max(worst, np.abs(got - lame_reference(p, n)).max())
        worst_on = max(worst_on, lame_residual(got, n))
    assert worst <= 2e-16 and worst_on <= n * 1e-15, (worst, worst_on)


@pytest.mark.parametrize("n", [1e3, 1e4])
def test_lame_push_back_for_huge_exponents(n):
    """Case: n = 1e3, 1e4 (a square in all but name).  Expected: finite and on the wall to
    1e-12 for points 0.3x to 3x the curve.  Why: the exponent is a config key (shift.n)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for p in lame_points(50, 76):
            got = lame.push_back(p, (0.0, 0.0), LA, LB, n)
            # one ulp of P_d moves rho by ~n 1e-16: the bound of the test above, n 1e-15
            assert np.isfinite(got).all() and lame_residual(got, n) < n * 1e-15, (p, got)


@pytest.mark.parametrize("n, p", [(0, (0.5, 0.1)), (-2, (0.5, 0.1)), (0.5, (0.5, 0.1)),
                                  (np.nan, (0.5, 0.1)), (np.inf, (0.5, 0.1)), (12, (0.0, 0.0))])
def test_lame_invalid_exponent_or_point_is_refused(n, p):
    """Case: an exponent that is not a smooth convex Lame curve (n <= 1, nan, inf), or P at
    the curve's centre (no ray).  Expected (clear error): ValueError naming n or the
    centre.  Why: (4.26)-(4.28) need a continuous slope (n > 1) and a ray."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            got = lame.push_back(p, (0.0, 0.0), LA, LB, n)
        except Exception as e:           # noqa: BLE001 - any other exception is the bug
            assert isinstance(e, ValueError) and ("n" in str(e) or "centre" in str(e)), repr(e)
        else:
            raise AssertionError(f"accepted n = {n}, P = {p}: returned {got}")


def test_servo_large_lame_exponent_is_bounded(servo_exe, tmp_path):
    """Case: the shift display with shift.n = 1000 (nearly square corners), the hand pulling
    past the end of the gate.  Expected: bounded - runs, the wall holds the handle within
    0.05 rad of the pattern, never NaN.  Why: large n is where the powers are extreme."""
    p, s, d = run_exe(servo_exe, tmp_path, "n1000", {
        "duration": 1, "display": "shift", "shift.n": 1000, "user.hand_k": 1500,
        "shift.detent": 0, "user.path": "waypoints", "torus.theta_start": "-0.25 0.2",
        "user.waypoints": "-0.25 0.2 0  -0.25 0.5 0.5  -0.25 0.5 1"})
    assert p.returncode == 0
    assert_bounded_or_safe_stop(p, s, d)
    assert d["wall1"].any() and d["theta2rad"].max() < 0.35 + 0.05


@pytest.mark.parametrize("n", ["0", "-2", "nan"])
def test_servo_invalid_lame_exponent_is_refused(servo_exe, tmp_path, n):
    """Expected (clear error): exit 2 naming shift.n, before the run."""
    p, s, d = run_exe(servo_exe, tmp_path, "badn", {
        "duration": 0.3, "display": "shift", "shift.n": n})
    assert p.returncode == 2 and "shift.n" in p.stderr, (p.returncode, p.stderr[-200:])


# -- grazing and repeated contacts (runtime/hybrid) ----------------------------------------------

H = 1e-3


@pytest.fixture(scope="module")
def hybrid(build_dir):
    """One Hybrid per configuration (each reads the spec: ~1 s)."""
    cache = {}

    def get(g=0.0, surface="rolling", **params):
        key = (g, surface, tuple(sorted(params.items())))
        if key not in cache:
            cache[key] = dh.Hybrid(params={"g": g, **params}, surface=surface,
                                   build_dir=build_dir, rebuild=False)
        return cache[key]
    return get


def on_plane(sim, lift=0.0, u=(0, 0, 0, 0, 0, 0, 0, 0)):
    p = sim.params
    return sim.state(pos=[0.0, 0.0, p["z_s"] + p["R"] + lift], rot=np.eye(3), u=list(u))


def total_mass(sim):
    return sum(sim.params[k] for k in ("m_D", "m_w1", "m_w2"))


def rolling_speeds(sim, v):
    """Level dumbbell (axle along x) moving along y at v with the wheels turning to roll:
    u5 = v = -R u7 = -R u8."""
    w = -v / sim.params["R"]
    return (0, 0, 0, 0, v, 0, w, w)


def test_grazing_above_and_below_gap_tol(hybrid):
    """Case: both wheels skimming the plane, rolling along at 0.3 m/s (the wheels turning as
    if on it), no normal speed, no gravity: 2e-9 m
    above (just outside gap_tol = 1e-9) and 5e-10 m above (inside).  Expected: outside, no
    event at all in 300 steps, free flight, energy constant to 1e-14; inside, settle makes it
    the rolling contact and then no event either, energy constant.  Why: a grazing wheel must
    not chatter between contact and flight."""
    sim = hybrid()
    for lift, mode in ((2e-9, "free"), (5e-10, "rolling_both")):
        s = on_plane(sim, lift=lift, u=rolling_speeds(sim, 0.3))
        sim.settle(s)
        run = sim.run(s, H, 300)
        assert run.impacts == 0 and run.releases == 0, lift
        assert set(run.mode[1:]) == {mode}
        assert np.abs(run.energy - run.energy[0]).max() <= 1e-14 * run.energy[0]


def test_slow_approach_is_one_plastic_impact(hybrid):
    """Case: a level dumbbell 1e-7 m above the plane approaching at 1e-6 m/s (touch after
    0.1 s), rolling along at 0.3 m/s (wheels turning to match), no gravity.  Expected:
    exactly one impact and no release in 300 steps, then rolling on both wheels; the
    impact's loss is >= 0 and at most the normal kinetic energy m v_n^2 / 2 (plus 1e-15 J);
    the energy never rises.
    Why: a grazing impact is where bisection to gap_tol and the impact law meet at ~0."""
    sim = hybrid()
    u = list(rolling_speeds(sim, 0.3))
    u[5] = -1e-6
    s = on_plane(sim, lift=1e-7, u=u)
    assert sim.settle(s).mode_name == "free"
    run = sim.run(s, H, 300)
    assert run.impacts == 1 and run.releases == 0
    assert run.mode[-1] == "rolling_both"
    assert 0.0 <= run.impact_loss <= 0.5 * total_mass(sim) * 1e-12 + 1e-15
    assert np.diff(run.energy).max() <= 1e-15


def test_resting_contact_does_not_chatter(hybrid):
    """Case: at rest on the rolling plane under gravity, wheels spinning, no load, 1000
    steps: the normal forces sit at m g / 2 and the gaps at round-off.  Expected: no impact,
    no release, T + V constant to 1e-13 relative.  Why: resting contact is the commonest
    'repeated contact'; round-off must not turn it into bouncing."""
    sim = hybrid(g=9.81)
    s = on_plane(sim, u=(0, 0, 0, 0, 0, 0, 0, 0))
    sim.settle(s)
    run = sim.run(s, H, 1000)
    assert run.impacts == 0 and run.releases == 0
    assert set(run.mode[1:]) == {"rolling_both"}
    assert np.abs(run.energy - run.energy[0]).max() <= 1e-13 * abs(run.energy[0])


def test_repeated_bangs_never_add_energy(hybrid):
    """Case: the user bangs the dumbbell on the plane 8 times (lift +20 N, press -80 N,
    50 ms each), wheels spinning, no gravity.  Expected: >= 7 impacts and releases; in no
    step does the energy rise by more than the user's work on it (F . dx of the axle centre,
    the force held over the step) plus 1e-9 J; every impact loss >= 0.  Why: the impact law
    is a projection (never adds energy) and a release keeps the speeds - a hybrid
    integrator that gains energy at switches is the classic failure."""
    sim = hybrid()
    s = on_plane(sim, u=(0, 0, 0, 0, 0, 0, 3.0, -2.0))
    sim.settle(s)
    impacts = releases = 0
    worst = -np.inf
    e_prev = sum(sim.energy(s))
    for _ in range(800):
        f = (0.0, 0.0, 20.0 if int(round(s.t / H)) // 50 % 2 == 0 else -80.0)
        x0 = s.array("pos")
        info = sim.step(s, f, (0.0, 0.0, 0.0), H)
        impacts += info.impacts
        releases += info.releases
        assert info.impact_loss >= -1e-12
        e = sum(sim.energy(s))
        worst = max(worst, e - e_prev - np.dot(f, s.array("pos") - x0))
        e_prev = e
    assert impacts >= 7 and releases >= 7, (impacts, releases)
    assert worst <= 1e-9, worst


def test_small_masses_integrate_in_the_hybrid_module(hybrid):
    """Case: the 0.1 g dumbbell tumbling with spinning wheels in free flight at the display's
    1 ms step.  Expected (bounded): 200 steps finite, energy conserved to 1e-6 relative.
    Why: the instability of 7.1 is the sampled loop's, not the model's."""
    sim = hybrid(surface="none", **SMALL)
    s = sim.state(pos=[0, 0, 1], rot=di.random_rotation(np.random.default_rng(77)),
                  u=[1, 2, 3, 0.1, 0.2, 0.3, 50, -40])
    run = sim.run(s, H, 200)
    assert np.isfinite(run.u).all()
    assert np.abs(run.energy - run.energy[0]).max() < 1e-6 * run.energy[0]


# -- NaN and Inf inputs ------------------------------------------------------------------------

BAD = (np.nan, np.inf, -np.inf, 1e200)
_GOOD = {"rot": di.ry(0.3) @ di.rx(0.2), "quat": np.array([0.9, 0.1, 0.2, 0.3]) / np.linalg.norm(
    [0.9, 0.1, 0.2, 0.3])}


def _dumbbell_bad_calls(spec, inputs):
    for f in spec.functions:
        for i, a in enumerate(f.inputs):
            if a.name not in inputs:
                continue
            for bad in BAD:
                args = [np.array(_GOOD.get(b.name, np.full(b.size, 0.1)), float).reshape(-1)
                        for b in f.inputs]
                args[i] = args[i].copy()
                args[i][0] = bad
                yield f.name, a.name, bad, args


def test_dumbbell_refuses_non_finite_pose_and_speeds(db):
    """Case: NaN, +Inf, -Inf or 1e200 in a pose, speed, attitude or rate input of any of the
    69 dumbbell functions.  Expected (clear error): INPUT_NOT_FINITE (1), "NaN or infinite",
    outputs untouched.  Why: the guard is what turns garbage into a status, not into NaN
    accelerations."""
    n = 0
    for fname, arg, bad, args in _dumbbell_bad_calls(
            db.spec, {"rot", "v", "u", "pos", "euler", "omega", "quat"}):
        with pytest.raises(DomainError, match="NaN or infinite") as e:
            db.call(fname, *args)
        assert e.value.code == 1, (fname, arg, bad)
        n += 1
    assert n > 400


def test_dumbbell_refuses_non_finite_force_and_moment(db):
    """Expected (clear error): INPUT_NOT_FINITE (1) for a NaN/Inf force or moment too."""
    for fname, arg, bad, args in _dumbbell_bad_calls(db.spec, {"force", "moment"}):
        if bad == 1e200:
            continue
        try:
            out = db.call(fname, *args)
        except DomainError as e:
            assert e.code == 1, (fname, arg, bad)
        else:
            raise AssertionError(f"{fname}({arg} = {bad}) returned OK: {out}")


def test_dumbbell_refuses_a_non_finite_gravity(db):
    """Expected (clear error): a status naming g for g = NaN."""
    try:
        out = db.call("free_rhs", np.eye(3), np.full(8, 0.1), np.zeros(3), np.zeros(3),
                      params={"g": np.nan})
    except DomainError as e:
        assert "g" in e.message
    else:
        raise AssertionError(f"g = NaN accepted: {out}")


@pytest.mark.parametrize("function", ["closest_point", "closest_point_jacobian",
                                      "error_jacobian", "impedance_terms"])
def test_torus_refuses_nan_inputs(torus, function):
    """Case: NaN in x_r or in the parameters eps, x_C.  Expected: refused (a DomainError, no
    output), on every closest-point function.  Why: a NaN must not become an angle."""
    for x, prm in (([np.nan, 0.0, 0.3], TP), ([0.1, 0.0, np.nan], TP),
                   ([0.1, 0.03, 0.25], {**TP, "eps": np.nan}),
                   ([0.1, 0.03, 0.25], {**TP, "x_C": np.nan})):
        with pytest.raises(DomainError):
            torus.call(function, x, params=prm)


@pytest.mark.parametrize("x", [[np.nan, 0.0, 0.3], [np.inf, 0.0, 0.3], [0.1, -np.inf, 0.3]])
def test_torus_names_non_finite_inputs(torus, x):
    """Expected (clear error): a status whose message says the input is NaN / not finite."""
    try:
        out = torus.call("impedance_terms", x, params=TP)
    except DomainError as e:
        assert "NaN" in e.message or "finite" in e.message, e.message
    else:
        raise AssertionError(f"accepted {x}: finite outputs {[np.isfinite(o).all() for o in out]}")


@pytest.mark.parametrize("case", ["nan q", "inf qd", "v_s < 0"])
def test_puma_refuses_inputs_outside_its_domain(puma, case):
    """Expected (clear error): a non-zero status for a non-finite input or v_s <= 0.
    (The servo loop is safe regardless: its monitors stop on a NaN sensor reading or torque,
    see test_servo_and_admittance_stop_on_a_nan_sensor.)"""
    calls = {"nan q": ("inverse_dynamics", ([np.nan, 0, 0, 0, 0, 0], np.zeros(6), np.zeros(6),
                                            np.zeros(6)), None),
             "inf qd": ("friction", (np.full(6, np.inf),), None),
             "v_s < 0": ("friction", (np.full(6, 0.1),), {"v_s": -1e-3})}
    fname, args, prm = calls[case]
    try:
        out = puma.call(fname, *args, params=prm)
    except DomainError:
        return
    raise AssertionError(f"{case}: status OK, output {out}")


def test_hybrid_refuses_non_finite_load_and_state(hybrid):
    """Case: a NaN force, an Inf moment, an Inf speed in the state, a zero step.  Expected
    (safe stop): HybridError naming it ("not finite", "not > 0"), the state left exactly as
    it was.  Why: the display's last line of defence before the robot."""
    sim = hybrid(g=9.81)
    s = on_plane(sim)
    sim.settle(s)
    before = (s.array("pos"), s.array("quat"), s.array("u"), s.t)
    for force, moment, h, words in (((np.nan, 0, 0), (0, 0, 0), H, "not finite"),
                                    ((0, 0, 0), (0, np.inf, 0), H, "not finite"),
                                    ((0, 0, 0), (0, 0, 0), 0.0, "not > 0")):
        with pytest.raises(dh.HybridError, match=words):
            sim.step(s, force, moment, h)
        after = (s.array("pos"), s.array("quat"), s.array("u"), s.t)
        for a, b in zip(before, after):
            np.testing.assert_array_equal(a, b)
    s.u[4] = np.inf
    with pytest.raises(dh.HybridError, match="state is not finite"):
        sim.step(s, (0, 0, 0), (0, 0, 0), H)


@pytest.mark.parametrize("exe", ["servo", "admittance"])
def test_servo_and_admittance_stop_on_a_nan_sensor(servo_exe, admittance_exe, tmp_path, exe):
    """Case: the joint encoder reads NaN from t = 0.2 s.  Expected (safe stop): exit 3,
    reason "sensor reading is NaN or Inf", stopped within one sample (t_end < 0.21 s), the
    last torque zero, everything logged finite.  Why: 6.4's input monitor."""
    keys = {"duration": 0.5, "fault.nan_sensor_at": 0.2}
    if exe == "admittance":
        keys.update({"display": "dumbbell", "user.mode": "script"})
    p, s, d = run_exe(servo_exe if exe == "servo" else admittance_exe, tmp_path, exe, keys)
    assert p.returncode == 3 and "sensor reading is NaN or Inf" in s["reason"], s
    assert 0.2 <= s["t_end"] < 0.21
    assert all_finite(d) and not torques(d)[-1].any()
