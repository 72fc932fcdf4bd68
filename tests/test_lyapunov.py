"""Chapter 5 in full (derivations/lyapunov.py): the symbolic V-dot of the complete law, the
conditions under which it is <= 0, the states where it is > 0, and both shown in the servo
loop (runtime/servo) with the project's gains (the thesis prints none):
k_p = 5000 N/m, k_d = 100 N s/m, k_po = 50 N m/rad, k_do = 2 N m s/rad."""
import json
import subprocess

import numpy as np
import pytest

from hapgen.codegen import handle
from hapgen.codegen.paths import BUILD
from hapgen.derivations import lyapunov as L
from hapgen.derivations import torus

EXE = BUILD / "hapgen_servo"
Q0 = np.array([0.0, -1.0, 0.45, 0.0, 1.1, 0.0])          # rad, the servo's default start


@pytest.mark.parametrize("claim, proved", L.proofs(), ids=[c[:50] for c, _ in L.proofs()])
def test_symbolic_proof(claim, proved):
    assert proved, claim


def test_state_parametrisation_agrees_with_the_closest_point_jacobian():
    """De_dot from x_r = E(theta) + d k2 (lyapunov.py) equals J_e Dx_r with the J_e and J_vr
    of derivations/torus.py (the independent closest-point map) at an off-torus state."""
    import sympy as sp
    k = L._KIN_NUM()
    th, dist = (0.3, 0.4), 0.006
    vel, om = np.array([0.02, -0.01, 0.03]), np.array([0.1, 0.2, -0.3])
    x_r = k("x_r", *th, dist, *vel, *om).ravel()
    sub = {torus.L1: L.L1_NUM, torus.L2: L.L2_NUM, torus.x_C: 0, torus.y_C: 0, torus.z_C: 0}
    xs = torus.X_R.symbols
    jvr = np.asarray(sp.lambdify([xs], torus.closest_point_jacobian(xs).xreplace(sub))(x_r), float)
    theta = np.asarray(sp.lambdify([xs], torus.closest_point(xs).xreplace(sub))(x_r), float).ravel()
    assert np.allclose(theta, th, atol=1e-12)
    rv = k("Rv", *th, dist, *vel, *om)
    jv = k("Jv", *th, dist, *vel, *om)
    je = jv @ np.hstack([jvr @ rv, np.zeros((2, 3))]) - np.eye(6)
    de = k("De_dot", *th, dist, *vel, *om).ravel()
    assert np.abs(je @ np.r_[vel, om] - de).max() < 1e-12


def test_counterexamples_have_positive_vdot_and_the_lasalle_step_fails_without_kdo():
    c = L.counterexamples()
    assert c["orientation_pd"] > 0.1                     # W: the orientation PD
    assert c["thesis_damping_eig"] > 0 and c["thesis_damping"] > 0.01   # (5.57)-(5.58)
    assert abs(c["moving_vdot_zero"]) <= 1e-15           # V-dot = 0 ...
    assert c["moving_de_x"] <= 1e-15                     # ... and De_x-dot = 0 ...
    assert c["moving_twist_norm"] > 0.1                  # ... while the handle moves (5.63)


def test_orientation_rate_identity():
    """phi-dot = a.(w_d - w_r) for R_e = R_r^T R_d (the rate used for 1/2 k_po phi^2), by
    finite differences on random rotations (all vectors in the frame of R_r)."""
    from scipy.spatial.transform import Rotation as R
    rng = np.random.default_rng(5)
    for _ in range(20):
        rr, rd = R.random(random_state=rng), R.random(random_state=rng)
        wr, wd = rng.normal(size=3), rng.normal(size=3)      # base-frame angular velocities
        h = 1e-6
        def angle(t):
            r1 = R.from_rotvec(wr * t) * rr
            r2 = R.from_rotvec(wd * t) * rd
            return (r1.inv() * r2).magnitude()
        rv = (rr.inv() * rd).as_rotvec()
        a = rr.apply(rv / np.linalg.norm(rv))                 # the axis in the base frame
        assert abs((angle(h) - angle(-h)) / (2 * h) - a @ (wd - wr)) < 1e-6


# -- in the servo loop --------------------------------------------------------------------

@pytest.fixture(scope="module")
def servo(build_dir):
    if not EXE.exists():
        handle.build(build_dir, targets=["hapgen_servo"], quiet=True)
    return EXE


RELEASE = 0.6                                           # s: the hand lets go here


def push_and_release(servo, tmp_path, kp_orient, moment=5.0, duration=RELEASE + 0.6):
    """The hand pushes 5 N along theta1 (base x at theta = 0) and holds the handle back with
    a moment (5 N m) about the torus axis (base y) for 0.6 s, then lets go; ideal sensors. Returns
    t, V of (5.19) plus 1/2 k_po phi^2 on the true state, and the derivation's V-dot there."""
    from scipy.spatial.transform import Rotation
    log, cfg = tmp_path / "log.csv", tmp_path / "servo.cfg"
    keys = dict(duration=duration, log=log, user__mode="script",
                user__script=f"0 5 0 0  {RELEASE} 5 0 0  {RELEASE + 0.01} 0 0 0",
                user__script_moment=f"0 0 {-moment} 0  {RELEASE} 0 {-moment} 0  {RELEASE + 0.01} 0 0 0",
                gains__kp_orient=kp_orient, ft__noise_force=0, ft__noise_torque=0,
                robot__encoder_resolution=1e-12, velocity__cutoff=2000)
    cfg.write_text("".join(f"{k.replace('__', '.')} = {v}\n" for k, v in keys.items()))
    p = subprocess.run([str(servo), str(cfg)], capture_output=True, text=True)
    assert p.returncode == 0 and json.loads(p.stdout.splitlines()[-1])["status"] == "ok", p.stderr
    d = np.genfromtxt(log, delimiter=",", names=True)
    pu, to = handle.load("puma560", rebuild=False), handle.load("torus", rebuild=False)

    def pose(q):
        T = np.asarray(pu.call("fkine", q)[0]).reshape(4, 4)
        return T[:3, 3], T[:3, :3]
    x0, r0 = pose(Q0)                                   # the torus as the servo places it
    tp = {"L1": 0.2, "L2": 0.08}
    c = x0 - np.ravel(to.call("position", [0.0, 0.0], params=tp)[0])
    tp.update(x_C=c[0], y_C=c[1], z_C=c[2])

    def virtual(x):
        th = np.ravel(to.call("closest_point", x, params=tp)[0])
        return th, np.asarray(to.call("frame", th, params=tp)[0]).reshape(3, 3)
    r_off = virtual(x0)[1].T @ r0
    V, pred = [], []
    qs = np.stack([d[f"q{i}rad"] for i in range(1, 7)], 1)
    qds = np.stack([d[f"qd{i}rads"] for i in range(1, 7)], 1)
    for q, qd, v_log in zip(qs, qds, d["VJ"]):
        x, r = pose(q)
        th, rv = virtual(x)
        tw = np.asarray(pu.call("jacobian", q)[0]).reshape(6, 6) @ qd        # flange frame
        rotvec = Rotation.from_matrix(r.T @ rv @ r_off).as_rotvec()
        ph = np.linalg.norm(rotvec)
        V.append(v_log + 0.5 * kp_orient * ph**2)
        dist = (x - np.ravel(to.call("position", th, params=tp)[0])) @ rv[:, 2]
        axis = rv.T @ r @ (rotvec / ph) if ph > 0 else np.zeros(3)
        pred.append(L.vdot_numeric(th, dist, rv.T @ r @ tw[:3], rv.T @ r @ tw[3:], ph, axis,
                                   L.KD * np.eye(6), kp_orient, L.KDO))
    return d["ts"], np.array(V), np.array(pred), d


def _largest_rise(v):
    return max(v[j] - v[: j + 1].min() for j in range(len(v)))


def test_orientation_pd_makes_V_rise_in_the_loop(servo, tmp_path):
    """With the orientation PD, V rises after the hand lets go (no input: V-dot > 0 of the
    closed loop itself), and the derivation's V-dot at the logged states is the loop's dV/dt."""
    t, V, pred, _ = push_and_release(servo, tmp_path, L.KPO)
    free = (t > RELEASE + 0.012) & (t < RELEASE + 0.5)
    assert _largest_rise(V[free]) > 0.1 * V[free][0]       # J; 0.043 of 0.25 J on the machine tried
    assert pred[free].max() > 0.05                         # W
    meas = np.gradient(V, t)
    assert np.sqrt(np.mean((pred[free] - meas[free]) ** 2)) < 0.05     # W (sampled data ~0.01)


def test_without_orientation_stiffness_V_never_rises_after_release(servo, tmp_path):
    """k_po = 0, k_do = 2, K_d = k_d I: the conditions of the proof; V only falls, and the
    derivation's V-dot is <= 0 at every logged state."""
    t, V, pred, _ = push_and_release(servo, tmp_path, 0.0, moment=1.0)   # 5 N m would spin the
    # unstiffened wrist into its joint limit (a safety stop)
    free = (t > RELEASE + 0.012) & (t < RELEASE + 0.5)
    assert _largest_rise(V[free]) <= 1e-4 * V[free][0]
    assert pred[free].max() <= 0
    meas = np.gradient(V, t)
    assert np.sqrt(np.mean((pred[free] - meas[free]) ** 2)) < 0.05


def test_lasalle_convergence_with_rotational_damping(servo, tmp_path):
    """k_po = 0, k_do > 0, K_d = k_d I: V-dot = 0 forces qd = 0, so (LaSalle) the handle
    comes to rest on the torus: 2.4 s after the release V has fallen by 1000x, the normal
    error is below 50 um and the joints are nearly at rest (any orientation)."""
    t, V, pred, d = push_and_release(servo, tmp_path, 0.0, moment=1.0, duration=3.0)
    v_release = V[np.argmin(np.abs(t - RELEASE - 0.012))]
    assert V[-1] < 1e-3 * v_release
    assert abs(d["e_normalm"][-1]) < 5e-5                                 # m
    qd = np.stack([d[f"qd{i}rads"] for i in range(1, 7)], 1)
    assert np.abs(qd[-1]).max() < 0.02                                    # rad/s


def test_joint_space_pd_vdot_with_a_moving_target():
    """(5.64)-(5.70): V-dot = -qd^T K_D qd + qd^T K_D qd_d + qd_d^T K_p e - qd^T J^T F
    (sympy); the thesis' (5.70) is its qd_d = 0 case, and the (5.69) example is positive."""
    diff, _ = L.joint_space_pd()
    assert diff == 0
    assert L._joint_pd_example() > 0
