"""The servo loop (runtime/servo) run closed-loop against the simulated PUMA and user:
stability of the torus and shift displays (7.2, 7.3), the Lyapunov function of (5.19)
on a run the proof covers, and the safety monitors of 6.4 on injected faults."""
import json
import re
import subprocess

import numpy as np
import pytest

from hapgen.codegen import handle
from hapgen.codegen.paths import BUILD, ROOT

EXE = BUILD / "hapgen_servo"
LIMITS = np.array([97.6, 186.4, 89.4, 24.2, 20.1, 21.3])      # N m, the default limits
WAYPOINTS = ("0 0 0  -0.25 0 1.5  -0.25 0.3 3  -0.25 0 4.5  -0.25 -0.3 6  -0.25 0 7.5  "
             "0.25 0 9  0.25 0.3 10.5  0.25 0 12  0.25 -0.3 13.5")


@pytest.fixture(scope="module")
def servo(build_dir):
    if not EXE.exists():
        handle.build(build_dir, targets=["hapgen_servo"], quiet=True)
    return EXE


def run(servo, tmp_path, **keys):
    log = tmp_path / "log.csv"
    cfg = tmp_path / "servo.cfg"
    keys.setdefault("log", str(log))
    cfg.write_text("".join(f"{k.replace('__', '.')} = {v}\n" for k, v in keys.items()))
    p = subprocess.run([str(servo), str(cfg)], capture_output=True, text=True)
    summary = json.loads(p.stdout.strip().splitlines()[-1]) if p.stdout.strip() else None
    data = np.genfromtxt(log, delimiter=",", names=True) if log.exists() else None
    return p, summary, data


def test_torus_display_is_stable_and_keeps_the_handle_on_the_torus(servo, tmp_path):
    """7.2: the hand drags the handle round the torus, pressing outwards with 10 N; the
    normal error stays in the thesis' range (0.0018-0.007 m) and the torques in their limits."""
    p, s, d = run(servo, tmp_path, duration=10, user__normal_push=10)
    assert p.returncode == 0 and s["status"] == "ok", p.stderr
    late = d["ts"] > 0.5
    e = np.abs(d["e_normalm"][late])
    assert e.max() < 0.007
    assert np.ptp(d["theta1rad"]) > 0.5 and np.ptp(d["theta2rad"]) > 0.4   # it really moved
    taus = np.stack([d[f"tau{i}N_m"] for i in range(1, 7)], axis=1)
    assert (np.abs(taus) <= LIMITS + 1e-9).all()


def test_shift_display_keeps_the_handle_in_the_pattern(servo, tmp_path):
    """7.3: the hand goes through the four gears of the H; the handle leaves the pattern by
    less than a few hundredths of a radian, and stays on the torus."""
    p, s, d = run(servo, tmp_path, duration=14, display="shift", user__hand_k=800,
                  shift__detent=4, user__path="waypoints", user__waypoints=WAYPOINTS)
    assert p.returncode == 0, p.stderr
    t1, t2 = d["theta1rad"], d["theta2rad"]
    assert pattern_penetration(d).max() < 0.03
    assert np.abs(d["e_normalm"][d["ts"] > 0.5]).max() < 0.007
    for t, (g1, g2) in {3.0: (-0.25, 0.3), 6.0: (-0.25, -0.3), 10.5: (0.25, 0.3),
                        13.5: (0.25, -0.3)}.items():
        i = np.argmin(np.abs(d["ts"] - t))
        assert abs(t1[i] - g1) < 0.05 and abs(t2[i] - g2) < 0.1, (t, t1[i], t2[i])


def pattern_penetration(d, gate=0.25, ch=0.06, tr=0.35):
    """Distance (rad) of each logged (theta1, theta2) outside the sharp-cornered H."""
    t1, t2 = d["theta1rad"], d["theta2rad"]
    out_v = np.maximum(np.abs(np.abs(t1) - gate) - ch, 0) + np.maximum(np.abs(t2) - tr, 0)
    out_n = np.maximum(np.abs(t1) - gate, 0) + np.maximum(np.abs(t2) - ch, 0)
    return np.minimum(out_v, out_n)


def test_fast_cut_across_the_inner_corners_for_several_exponents(servo, tmp_path):
    """The corner hard case of 4.3: the hand cuts fast from 1st gear across the neutral
    channel's inner corners into 3rd (0.3 rad in 0.3 s).  The Lamé walls are one
    continuous field, so no sample can land on the wrong side of a corner unnoticed: for
    every exponent the handle stays within 0.02 rad of the pattern and on the torus, and
    rounder corners (small n) keep it further inside."""
    pen = {}
    for n in (4, 12, 40, 100):
        p, s, d = run(servo, tmp_path, duration=3, display="shift", user__hand_k=1500,
                      shift__detent=0, shift__n=n, user__path="waypoints",
                      torus__theta_start="-0.25 0.2",
                      user__waypoints="-0.25 0.2 0  -0.25 0.02 0.6  0.05 0.02 0.9  "
                                      "0.25 0.25 1.2  0.25 0.25 3")
        assert p.returncode == 0, p.stderr
        pen[n] = pattern_penetration(d).max()
        assert np.abs(d["e_normalm"][d["ts"] > 0.3]).max() < 0.01, n
        assert d["theta1rad"][-1] > 0.2                   # it got through into 3rd
    assert all(v < 0.02 for v in pen.values()), pen
    assert pen[4] <= pen[40], pen


def test_lyapunov_function_does_not_increase_without_the_user(servo, tmp_path):
    """(5.19)-(5.42): with the user's hand off, no orientation PD and exact friction and
    gravity compensation, V = 1/2 qd^T H qd + 1/2 kp e^2 does not increase, from a start 5 mm
    off the torus, and the error dies out."""
    p, s, d = run(servo, tmp_path, duration=3, user__mode="none", torus__offset=0.005,
                  gains__kp_orient=0, gains__kd_orient=0, ft__noise_force=0,
                  ft__noise_torque=0, robot__encoder_resolution=1e-12, velocity__cutoff=2000)
    assert p.returncode == 0, p.stderr
    v = d["VJ"]
    assert v[0] > 0.05                                     # 1/2 5000 (0.005)^2 = 0.0625 J
    rises = np.diff(v)
    assert rises.max() < 1e-4 * v[0], rises.max()         # sampled-data effects only
    assert v[-1] < 0.01 * v[0]
    assert abs(d["e_normalm"][-1]) < 5e-4


@pytest.mark.parametrize("fault, words", [
    ("fault__nan_sensor_at", "NaN"),
    ("fault__stall_at", "watchdog"),
    ("fault__ft_overrange_at", "range"),
    ("fault__jitter_at", "jitter"),
])
def test_safety_monitors_stop_the_robot(servo, tmp_path, fault, words):
    p, s, d = run(servo, tmp_path, duration=3, **{fault: 1.0})
    assert p.returncode == 3 and s["status"] == "stopped"
    assert words in s["reason"], s["reason"]
    assert 1.0 <= s["t_end"] < 1.1                         # stopped within 0.1 s of the fault
    taus = np.stack([d[f"tau{i}N_m"] for i in range(1, 7)], axis=1)
    assert np.isfinite(taus).all()
    if fault != "fault__stall_at":                         # the controller itself commanded 0
        assert not taus[-1].any()


def test_torques_never_exceed_their_limits(servo, tmp_path):
    """A hand pressing 120 N into the wall: the display saturates, it never exceeds."""
    p, s, d = run(servo, tmp_path, duration=2, user__normal_push=120, gains__kp=50000)
    taus = np.stack([d[f"tau{i}N_m"] for i in range(1, 7)], axis=1)
    assert (np.abs(taus) <= LIMITS + 1e-9).all()
    assert np.isfinite(taus).all()


def test_bad_configuration_names_the_key(servo, tmp_path):
    p, s, d = run(servo, tmp_path, gains__kpp=1)
    assert p.returncode == 2 and "unknown config key: gains.kpp" in p.stderr
    p, s, d = run(servo, tmp_path, robot__q0="0 0 0")
    assert p.returncode == 2 and "robot.q0 needs 6 numbers" in p.stderr


# -- issue 13: a runaway, a late first sample or a plant that cannot go on is never "ok" ------

def torques(d):
    return np.stack([d[f"tau{i}N_m"] for i in range(1, 7)], axis=1)


@pytest.mark.parametrize("keys", [
    {"gains__kp": 1e12},
    {"robot__torque_limit": " ".join(["1e-9"] * 6)},
    {"display": "shift", "shift__k_wall": 1e12, "user__hand_k": 1500, "shift__detent": 0,
     "user__path": "waypoints", "torus__theta_start": "-0.25 0.2",
     "user__waypoints": "-0.25 0.2 0  -0.25 0.5 0.5  -0.25 0.5 2"},
], ids=["kp 1e12", "torque limits 1e-9", "k_wall 1e12"])
def test_sustained_saturation_or_chatter_is_a_safety_stop(servo, tmp_path, keys):
    """Each joint at its limit for most of the run, or the torque flipping between its
    limits: a safety stop (exit 3) whose reason names the joint and the time or count, the
    last command zero."""
    p, s, d = run(servo, tmp_path, duration=2, **keys)
    assert p.returncode == 3 and s["status"] == "stopped", s
    assert re.search(r"torque (saturation|chatter): joint [1-6] ", s["reason"]), s["reason"]
    assert re.search(r"for [0-9.]+ s of the last|[0-9]+ times in the last", s["reason"])
    assert s["t_end"] < 1.0
    assert not torques(d)[-1].any()


def test_saturation_thresholds_are_the_safety_keys(servo, tmp_path):
    """torque_limit 1e-9 saturates every joint from the first tick: the stop comes when the
    saturated time first exceeds saturation_fraction x saturation_window (within a tick),
    so doubling the window doubles the time to the stop; fraction 1 never trips."""
    tiny = " ".join(["1e-9"] * 6)
    slow = {"robot__torque_limit": tiny, "robot__joint_lower": "-9 -9 -9 -9 -9 -9",
            "robot__joint_upper": "9 9 9 9 9 9", "duration": 1, "safety__chatter_rate": 1e6}
    for window, fraction in ((0.2, 0.5), (0.4, 0.5), (0.2, 0.25)):
        p, s, d = run(servo, tmp_path, safety__saturation_window=window,
                      safety__saturation_fraction=fraction, **slow)
        assert p.returncode == 3 and "torque saturation" in s["reason"], s
        assert abs(s["t_end"] - window * fraction) <= 0.0021, (window, fraction, s["t_end"])
    p, s, d = run(servo, tmp_path, safety__saturation_fraction=1.0,
                  safety__chatter_rate=1e6, duration=0.5, robot__torque_limit=tiny,
                  robot__joint_lower="-9 -9 -9 -9 -9 -9", robot__joint_upper="9 9 9 9 9 9")
    assert "torque" not in s["reason"]


def test_chatter_threshold_is_the_safety_key(servo, tmp_path):
    """kp = 1e12 with the saturation stop off (fraction 1): the torques flip between their
    limits; the chatter stop counts more than chatter_rate x chatter_window reversals."""
    for rate, window in ((10, 0.5), (40, 0.5), (10, 2.0)):
        p, s, d = run(servo, tmp_path, duration=3, gains__kp=1e12,
                      safety__saturation_fraction=1.0, safety__chatter_rate=rate,
                      safety__chatter_window=window)
        assert p.returncode == 3, s
        m = re.search(r"torque chatter: joint [1-6] reversed between its limits .* ([0-9]+) "
                      r"times in the last", s["reason"])
        assert m and int(m.group(1)) == int(rate * window) + 1, s["reason"]


def test_bad_safety_keys_are_refused(servo, tmp_path):
    for key, value in (("safety__saturation_fraction", 1.5), ("safety__chatter_window", 0),
                       ("safety__saturation_window", "nan")):
        p, s, d = run(servo, tmp_path, **{key: value})
        assert p.returncode == 2 and key.replace("__", ".") in p.stderr, p.stderr


def test_late_first_sample_is_jitter(servo, tmp_path):
    """fault.jitter_at = 0: the very first sample comes 2 ms late; the first period is
    checked against the schedule like every other."""
    p, s, d = run(servo, tmp_path, duration=1, fault__jitter_at=0.0)
    assert p.returncode == 3 and "jitter" in s["reason"], s
    assert s["t_end"] < 0.01


@pytest.mark.parametrize("keys, words", [
    ({"duration": 1e9}, "duration"),
    ({"duration": 1e300}, "duration"),
    ({"duration": 1e-9}, "duration"),
    ({"plant_rate": 10**18}, "plant_rate"),
    ({"plant_rate": 2500}, "integer multiple"),
    ({"log_every": 10**11}, "log_every"),
    ({"log_every": 0.5}, "log_every"),
    ({"controller_rate": 10**7, "plant_rate": 10**7, "duration": 0.9}, "rows"),
    ({"controller_rate": 10**7, "plant_rate": 10**7, "log_every": 1000}, "plant steps"),
])
def test_executable_checks_the_run_size(servo, tmp_path, keys, words):
    """The executables run without the Python front end too: sizes that would exhaust
    memory, overflow a tick count or take hours are refused at start (exit 2)."""
    p, s, d = run(servo, tmp_path, **keys)
    assert p.returncode == 2 and words in p.stderr, p.stderr
    assert s is None


def test_huge_scripted_force_stops_on_the_transducer(servo, tmp_path):
    """1e9 N on the handle: the transducer is at its range, the monitor names it."""
    p, s, d = run(servo, tmp_path, duration=1, user__mode="script",
                  user__script="0 0 0 1e9")
    assert p.returncode == 3 and "force/torque transducer at its range" in s["reason"], s


def test_plant_that_cannot_go_on_stops_naming_the_cause(servo, tmp_path):
    """A transducer with an absurd range lets 1e15 N through to the plant, whose model
    refuses it: a stop (exit 3) naming the function, its status message and the force."""
    p, s, d = run(servo, tmp_path, duration=1, user__mode="script", user__script="0 0 0 1e15",
                  ft__limit=" ".join(["1e16"] * 6))
    assert p.returncode == 3 and s["status"] == "stopped", (p.returncode, p.stderr)
    assert "puma560_forward_dynamics" in s["reason"] and "1e+15 N" in s["reason"], s
    assert "NaN or infinite" in s["reason"]                 # the status message's text
