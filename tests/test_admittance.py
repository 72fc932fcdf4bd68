"""The admittance display of the dumbbell (4.1, 7.1) on the simulated PUMA: the user's
measured wrench drives the dumbbell (runtime/hybrid), the PUMA follows by computed torque
(4.7).  The 7.1 scenes closed-loop with their figures of merit, the singular inverse at the
wrist, elbow and shoulder, energy against the user's work and across every switch, the
smallest stable mass (both sides of the boundary) and the safety stops."""
import json
import subprocess

import numpy as np
import pytest

from hapgen.codegen import handle
from hapgen.codegen.paths import BUILD

EXE = BUILD / "hapgen_admittance"
# push and stop along x, then y, then z: triangles of 6 N peak, 0.5 s each (1.5 N s)
PULSES = ("0 0 0 0  0.5 0 0 0  0.75 6 0 0  1 0 0 0  1.5 0 0 0  1.75 -6 0 0  2 0 0 0  "
          "2.5 0 6 0  2.75 0 0 0  3 0 0 0  3.5 0 0 0  3.75 0 -6 0  4 0 0 0  "
          "4.5 0 0 6  4.75 0 0 0  5 0 0 0  5.5 0 0 0  5.75 0 0 -6  6 0 0 0")


@pytest.fixture(scope="module")
def admittance(build_dir):
    handle.build(build_dir, targets=["hapgen_admittance"], quiet=True)
    return EXE


def run(exe, tmp_path, **keys):
    log = tmp_path / "log.csv"
    cfg = tmp_path / "adm.cfg"
    keys = {"display": "dumbbell", "log": str(log), "user__mode": "script", **keys}
    cfg.write_text("".join(f"{k.replace('__', '.')} = {v}\n" for k, v in keys.items()))
    p = subprocess.run([str(exe), str(cfg)], capture_output=True, text=True)
    summary = json.loads(p.stdout.strip().splitlines()[-1]) if p.stdout.strip() else None
    return p, summary, np.genfromtxt(log, delimiter=",", names=True)


def test_free_space_translation_tracks_within_5_mm(admittance, tmp_path):
    """7.1, Figures 7.1-7.3: a 10 kg dumbbell, gravity off, pushed along x, back, along y
    and z; the handle follows the dumbbell within 5 mm, and the dumbbell's velocity is the
    user's impulse over its mass (the box is wide enough not to be touched)."""
    p, s, d = run(admittance, tmp_path, duration=6.5, user__script=PULSES, dumbbell__box=1.0)
    assert p.returncode == 0, p.stderr
    assert d["e_posm"].max() < 0.005
    t = d["ts"]
    impulse = np.array([np.trapezoid(d[f"F_{a}N"], t) for a in "xyz"])
    v_end = np.array([d[f"vd_{a}ms"][-1] for a in "xyz"])
    np.testing.assert_allclose(v_end, impulse / 10.0, atol=0.01)
    # energy of the dumbbell = work of the measured force on it (no load on the box)
    power = d["F_xN"] * d["vd_xms"] + d["F_yN"] * d["vd_yms"] + d["F_zN"] * d["vd_zms"]
    work = np.concatenate([[0], np.cumsum(np.diff(t) * 0.5 * (power[1:] + power[:-1]))])
    assert np.abs(d["EJ"] - d["EJ"][0] - work).max() < 0.02 * max(d["EJ"].max(), 1e-3)


def test_the_virtual_box_stops_the_dumbbell(admittance, tmp_path):
    p, s, d = run(admittance, tmp_path, duration=3, dumbbell__box=0.05,
                  user__script="0 0 0 0  0.3 0 0 0  0.6 15 0 0  0.9 0 0 0")
    assert p.returncode == 0, p.stderr
    x0 = d["xdm"][0]
    assert 0.05 < d["xdm"].max() - x0 < 0.05 + 0.03       # into the wall, and back
    assert abs(d["vd_xms"][-1]) < 0.2 * np.abs(d["vd_xms"]).max()
    assert d["e_posm"].max() < 0.005


def test_pushed_onto_the_plane_the_dumbbell_rolls(admittance, tmp_path):
    """7.13-7.15: the axle horizontal, the plane 1 cm below the wheels; a downward push puts
    both wheels on the plane (the mode changes to rolling on both wheels) and the handle
    stays on the dumbbell."""
    p, s, d = run(admittance, tmp_path, duration=3, robot__q0="0 -1.0 0.45 0 0.55 0",
                  dumbbell__surface="rolling", dumbbell__z_s=-0.0058 - 0.06 - 0.01,
                  user__script="0 0 0 0  0.3 0 0 -15  3 0 5 -15", dumbbell__box=1.0)
    assert p.returncode == 0, p.stderr
    modes = set(d["mode1"].astype(int))
    assert 8 in modes                        # DBH_MODE_ROLLING_BOTH
    assert d["e_posm"].max() < 0.005
    rolling = d["mode1"] == 8
    assert np.ptp(d["zdm"][rolling]) < 1e-9   # z held by the plane while it rolls


def test_near_the_wrist_singularity_the_inverse_degrades_gracefully(admittance, tmp_path):
    """q5 = 0.02 rad: J_r is nearly singular; damped least squares keeps q_d and the
    torques bounded, and the handle still follows the (translating) dumbbell."""
    p, s, d = run(admittance, tmp_path, duration=3, robot__q0="0 -1.0 0.45 0 0.02 0",
                  user__script="0 0 0 0  0.5 4 0 0  1 0 0 0  1.5 0 0 0  2 -4 0 0  2.5 0 0 0",
                  dumbbell__box=1.0)
    assert p.returncode == 0, p.stderr
    assert d["sigma_min1"].min() < 0.05
    taus = np.stack([d[f"tau{i}N_m"] for i in range(1, 7)], axis=1)
    assert np.isfinite(taus).all()
    assert d["e_posm"].max() < 0.01


@pytest.mark.parametrize("fault, reason", [("nan_sensor_at", "NaN"),
                                           ("ft_overrange_at", "transducer at its range"),
                                           ("jitter_at", "jitter"), ("stall_at", "watchdog")])
def test_faults_stop_the_admittance_display(admittance, tmp_path, fault, reason):
    """The runtime's safety guards hold for the admittance display too: an injected fault at
    1 s stops the robot within 0.1 s (exit 3) with the reason, and no torque is NaN."""
    p, s, d = run(admittance, tmp_path, duration=2, **{f"fault__{fault}": 1.0})
    assert p.returncode == 3 and reason in s["reason"], s
    assert 1.0 <= s["t_end"] < 1.1
    taus = np.stack([d[f"tau{i}N_m"] for i in range(1, 7)], axis=1)
    assert np.isfinite(taus).all()


def test_rotation_with_torque_feedback_tracks_the_orientation(admittance, tmp_path):
    """7.1, Figures 7.4-7.6: a moment about the base y axis (across the axle) turns the
    dumbbell and back; the handle's orientation follows within 0.01 rad."""
    p, s, d = run(admittance, tmp_path, duration=3,
                  user__script_moment="0 0 0 0  0.5 0 0 0  0.75 0 0.3 0  1 0 0 0  1.5 0 0 0  "
                                      "1.75 0 -0.3 0  2 0 0 0")
    assert p.returncode == 0, p.stderr
    assert np.ptp(d["q5rad"]) > 0.3                         # the wrist really turned
    assert d["e_rotrad"].max() < 0.01 and d["e_posm"].max() < 0.005


def run_scene(name, out):
    from hapgen.runtime import scene
    from hapgen.codegen.paths import ROOT
    code = scene.run(ROOT / "runtime" / "scenes" / f"{name}.toml", out=out)
    summary = json.loads((out / "summary.json").read_text())
    from hapgen.runtime import plots_dumbbell
    return code, summary, plots_dumbbell.read_log(out / "servo.csv")


SCENE_MODES = {"dumbbell_translation": {"free"}, "dumbbell_rotation": {"rigid"},
               "dumbbell_general": {"rigid"}, "dumbbell_rolling": {"free", "rolling_both"},
               "dumbbell_steering": {"free", "rolling_both"},
               "dumbbell_liftoff": {"free", "rolling_both", "rolling_w1", "rolling_w2"}}


@pytest.fixture(scope="module")
def scene_runs(admittance, tmp_path_factory):
    """Every 7.1 scene once through `hapgen run` (plots, summary, log)."""
    return {name: run_scene(name, tmp_path_factory.mktemp(name)) for name in SCENE_MODES}


@pytest.mark.parametrize("name", sorted(SCENE_MODES))
def test_hapgen_run_dumbbell_scenes(scene_runs, name):
    """`hapgen run` on the 7.1 scenes: runs to the end, plots written, tracking within the
    thesis' 5 mm, orientation within 0.01 rad, the expected constraint modes, torques
    within 60 % of their limits (no saturation), the passivity observer never below -0.01 J."""
    code, summary, log = scene_runs[name]
    assert code == 0 and summary["status"] == "ok", summary["reason"]
    assert summary["tracking_max"] < 0.005
    assert summary["orientation_error_max"] < 0.01
    modes = set(summary["modes"])
    assert modes <= SCENE_MODES[name]
    assert SCENE_MODES[name] - {"rolling_w1", "rolling_w2"} <= modes    # one-wheel: maybe
    assert max(t["fraction_of_limit"] for t in summary["tau"]) < 0.6
    assert summary["passivity_min"] > -0.01


def test_rotation_scene_turns_about_each_base_axis(scene_runs):
    """7.4-7.6: torque feedback only; the dumbbell turns about X, Y and Z in turn and stops
    (each pulse is cancelled by the opposite one), with the handle's orientation following."""
    code, summary, log = scene_runs["dumbbell_rotation"]
    for a in "xyz":
        assert np.abs(log[f"rd_{a}"]).max() > 0.1
        assert np.abs(log[f"rr_{a}"] - log[f"rd_{a}"]).max() < 0.01
    w_end = np.array([log[f"wd_{a}"][-1] for a in "xyz"])
    w_peak = max(np.abs(log[f"wd_{a}"]).max() for a in "xyz")
    # the opposite pulses stopped it (what is left is the transducer's torque noise)
    assert np.abs(w_end).max() < 0.1 * w_peak
    assert summary["tracking_max"] < 0.005          # no force: the centre stays put


def test_general_motion_meets_the_angular_box(scene_runs):
    """7.7-7.12: the rotation about Z runs into the angular box (0.25 rad); the wall holds it
    within a few hundredths of a radian, the spikes of 7.10(d)-7.12(d)."""
    code, summary, log = scene_runs["dumbbell_general"]
    assert 0.25 < np.abs(log["rd_z"]).max() < 0.25 + 0.2
    assert min(np.ptp(log[a]) for a in ("xd", "yd", "zd")) > 0.01   # it also translated


def test_steering_turns_the_rolling_direction(scene_runs):
    """7.16-7.19: rolling without slip, a vertical moment turns the dumbbell; the rolling
    direction turns with its heading (the dumbbell cannot move along its axle): the change
    of the velocity's direction equals the change of yaw."""
    code, summary, log = scene_runs["dumbbell_steering"]
    rolling = (log["mode"] == 8) & (np.hypot(log["vd_x"], log["vd_y"]) > 0.02)
    t = log["t"]
    before = rolling & (t > 1.6) & (t < 2.0)
    after = rolling & (t > 4.0)
    assert before.any() and after.any()
    heading = np.unwrap(np.arctan2(log["vd_y"], log["vd_x"]))
    d_heading = heading[after].mean() - heading[before].mean()
    d_yaw = log["rd_z"][after].mean() - log["rd_z"][before].mean()
    assert abs(d_yaw) > 0.3
    assert abs(d_heading - d_yaw) < 0.03
    assert np.ptp(log["zd"][log["mode"] == 8]) < 1e-9     # held on the plane


def test_liftoff_touchdown_accelerates_by_itself(scene_runs):
    """7.20-7.23: lifted off, the wheels keep their spins (free flight: exactly constant);
    braked to rest in the air and put down again under a purely vertical push, the dumbbell
    starts rolling: the spinning wheels' momentum is shared with the body at touch-down."""
    code, summary, log = scene_runs["dumbbell_liftoff"]
    seq = summary["mode_sequence"]
    assert seq[0] == "free" and seq.count("free") >= 2 and seq[-1] == "rolling_both"
    t, mode = log["t"], log["mode"]
    flight = np.where((mode == 0) & (t > 2.0))[0]
    assert len(flight) > 500
    for w in ("spin1", "spin2"):
        assert np.ptp(log[w][flight]) < 1e-9 * max(1.0, np.abs(log[w][flight]).max())
        assert np.abs(log[w][flight]).max() > 1.0
    land = flight[-1] + 1
    v_before = log["vd_y"][flight[-1]]
    assert abs(v_before) < 0.005                        # at rest along y before
    after = (t > t[land] + 0.3) & (t < t[land] + 1.0)
    v_after = log["vd_y"][after].mean()
    rolling_v = log["vd_y"][(t > 1.9) & (t < 2.2)].mean()
    assert abs(v_after) > 0.01 and np.sign(v_after) == np.sign(rolling_v)
    assert np.abs(log["F_y"][after]).max() < 0.5        # not pushed along y


@pytest.mark.parametrize("name", ["dumbbell_rolling", "dumbbell_steering", "dumbbell_liftoff"])
def test_no_switch_injects_energy(scene_runs, name):
    """Closed loop: at every change of constraint mode (impact, release), the dumbbell's
    energy minus the work of the force on it does not rise (impacts take energy, releases
    keep it), beyond the step's own quadrature error."""
    code, summary, log = scene_runs[name]
    from hapgen.runtime import plots_dumbbell
    residual = log["E"] - plots_dumbbell.work_of_user(log)
    step = np.diff(residual)
    switch = np.diff(log["mode"]) != 0
    assert switch.any()
    scale = np.abs(step[~switch]).max()
    assert step[switch].max() <= 3 * scale + 1e-9, (step[switch], scale)


def test_near_the_elbow_singularity_the_inverse_degrades_gracefully(admittance, tmp_path):
    """Arm nearly folded (q3 = 1.35 rad; the elbow singularity is at 1.6178); the dumbbell
    is pushed along the direction joint 3 moves the flange, onto the folded-arm boundary
    of the workspace (sigma_min of J_r ~ 0) and back: damped least squares keeps torques low and the error bounded (it grows only
    while the dumbbell is past the reach), and the handle is back on the dumbbell at the end."""
    v = np.array([-0.954, 0.0, -0.298]) * 2.0
    script = (f"0 0 0 0  0.5 0 0 0  1.0 {v[0]} {v[1]} {v[2]}  1.5 0 0 0  2.0 0 0 0  "
              f"2.5 {-v[0]} {-v[1]} {-v[2]}  3.0 0 0 0")
    p, s, d = run(admittance, tmp_path, duration=4, robot__q0="0 -1.0 1.35 0 0.55 0",
                  user__script=script, dumbbell__box=1.0)
    assert p.returncode == 0, p.stderr
    assert d["sigma_min1"].min() < 0.005
    taus = np.stack([d[f"tau{i}N_m"] for i in range(1, 7)], axis=1)
    assert np.isfinite(taus).all()
    assert (np.abs(taus).max(axis=0) < 0.5 * np.array([97.6, 186.4, 89.4, 24.2, 20.1, 21.3])).all()
    assert d["e_posm"].max() < 0.01 and d["e_posm"][-1] < 0.005


def test_through_the_shoulder_singularity_the_inverse_degrades_gracefully(admittance, tmp_path):
    """The wrist centre passes over the axis of joint 1 (q2 ~ -2.55 rad): J_r singular
    on the way; the handle follows within 5 mm with low torques."""
    v = np.array([-0.978, 0.0, -0.207]) * 2.0
    script = (f"0 0 0 0  0.5 0 0 0  1.0 {v[0]} {v[1]} {v[2]}  1.5 0 0 0  2.0 0 0 0  "
              f"2.5 {-v[0]} {-v[1]} {-v[2]}  3.0 0 0 0")
    p, s, d = run(admittance, tmp_path, duration=4, robot__q0="0 -2.35 0.45 0 0.55 0",
                  user__script=script, dumbbell__box=1.0)
    assert p.returncode == 0, p.stderr
    assert d["sigma_min1"].min() < 0.002
    assert d["q2rad"].min() < -2.56 < -2.35 <= d["q2rad"].max() + 1e-9   # passed through
    taus = np.stack([d[f"tau{i}N_m"] for i in range(1, 7)], axis=1)
    assert (np.abs(taus).max(axis=0) < 0.5 * np.array([97.6, 186.4, 89.4, 24.2, 20.1, 21.3])).all()
    assert d["e_posm"].max() < 0.005


def test_smallest_stable_mass_both_sides_and_the_observer_stops(admittance):
    """The loop with a gripping hand (runtime/studies/stability.py): well above the boundaries
    found by `hapgen stability` (1 kHz: translation 3.6 g; rotation 74 g, 3.8e-5 kg m^2) the
    display is stable, well below it is not; a translational instability generates energy
    and the passivity observer stops it safely (exit 3, named) long before anything is NaN."""
    from hapgen.runtime.studies import stability as st
    for axis, good, bad in (("translation", 0.01, 1e-4), ("rotation", 0.3, 0.002)):
        assert st.run_trial(st.Trial(axis, 1000, "rk4", 1.0)).stable
        assert st.run_trial(st.Trial(axis, 1000, "rk4", good)).stable
        assert not st.run_trial(st.Trial(axis, 1000, "rk4", bad)).stable
    stopped = st.run_trial(st.Trial("translation", 1000, "rk4", 1e-4, passivity_limit=0.5))
    assert stopped.exit_code == 3 and "passivity observer" in stopped.reason
    assert stopped.t_end < 1.0


@pytest.mark.parametrize("keys, field", [
    ({"dumbbell__m_D": 0.004, "dumbbell__m_w1": 0.0005, "dumbbell__m_w2": 0.0005},
     "min_mass_1kHz"),
    ({"dumbbell__m_D": 0.05, "dumbbell__m_w1": 0.001, "dumbbell__m_w2": 0.001},
     "min_inertia_1kHz"),
    ({"controller_rate": 250, "plant_rate": 2500, "dumbbell__m_D": 0.02,
      "dumbbell__m_w1": 0.002, "dumbbell__m_w2": 0.002}, "min_mass_1kHz")])
def test_a_dumbbell_below_the_stable_range_is_refused(admittance, tmp_path, keys, field):
    """Outside the stable range found by `hapgen stability` the display refuses to start,
    naming the limit (exit 2): 5 g, or 52 g of too little inertia, at 1 kHz; 24 g at 250 Hz
    (the limit scales with 1/rate)."""
    log = tmp_path / "log.csv"
    cfg = tmp_path / "adm.cfg"
    keys = {"display": "dumbbell", "log": str(log), "user__mode": "script", **keys}
    cfg.write_text("".join(f"{k.replace('__', '.')} = {v}\n" for k, v in keys.items()))
    p = subprocess.run([str(admittance), str(cfg)], capture_output=True, text=True)
    assert p.returncode == 2 and field in p.stderr, p.stderr


def test_minimum_mass_search_gives_the_same_boundary_locally_and_on_dask(admittance):
    """The minimum-mass search as independent tasks: a small study (two cells, three
    bisection steps) gives the identical boundary on local processes and on a local Dask
    cluster; the boundary lies inside the bracket the search reports."""
    distributed = pytest.importorskip("dask.distributed")
    from hapgen.runtime.studies import stability as st
    kw = dict(rates=(1000,), integrators=("euler", "rk4"), axes=("translation",), steps=3)
    local = st.study(**kw)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        on_dask = st.study(**kw, scheduler=cluster.scheduler_address)
    assert local == on_dask
    for b in local:
        assert b.scale_unstable < b.scale_min
        assert st.run_trial(st.Trial(b.axis, b.rate, b.integrator, b.scale_min)).stable
        assert not st.run_trial(st.Trial(b.axis, b.rate, b.integrator, b.scale_unstable)).stable


# -- issue 13: a runaway or a missed fault is never "ok" -----------------------------------------

@pytest.mark.parametrize("keys, words", [
    ({"admittance__kp": 1e12}, "torque "),
    ({"robot__torque_limit": " ".join(["1e-9"] * 6)}, "torque "),
    ({"fault__jitter_at": 0.0}, "jitter"),
    ({"user__script": "0 0 0 1e9"}, "force/torque transducer at its range"),
], ids=["kp 1e12", "torque limits 1e-9", "late first sample", "1e9 N"])
def test_admittance_runaway_or_fault_is_a_safety_stop(admittance, tmp_path, keys, words):
    """The admittance display stops (exit 3) naming the joint or the monitor: sustained
    saturation or chatter, a late first sample, a force beyond the transducer's range."""
    p, s, d = run(admittance, tmp_path, display="dumbbell", user__mode="script", duration=2,
                  **keys)
    assert p.returncode == 3 and s["status"] == "stopped", (p.returncode, p.stderr[-300:])
    assert words in s["reason"], s["reason"]
    if words.startswith("torque"):
        assert "joint" in s["reason"]
    assert s["t_end"] < 1.0
