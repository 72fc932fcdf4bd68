"""The admittance display of the dumbbell (4.1, 7.1) on the simulated PUMA: the user's
measured force drives the dumbbell (runtime/hybrid), the PUMA follows by computed torque
(4.7).  First slice of issue 6: free-space translation, contact with the plane, the
singular-inverse fallback and the safety stop; the 7.1 scenes and the minimum-mass study
are not here yet."""
import json
import subprocess

import numpy as np
import pytest

from codegen.paths import BUILD

EXE = BUILD / "hapgen_admittance"
# push and stop along x, then y, then z: triangles of 6 N peak, 0.5 s each (1.5 N s)
PULSES = ("0 0 0 0  0.5 0 0 0  0.75 6 0 0  1 0 0 0  1.5 0 0 0  1.75 -6 0 0  2 0 0 0  "
          "2.5 0 6 0  2.75 0 0 0  3 0 0 0  3.5 0 0 0  3.75 0 -6 0  4 0 0 0  "
          "4.5 0 0 6  4.75 0 0 0  5 0 0 0  5.5 0 0 0  5.75 0 0 -6  6 0 0 0")


@pytest.fixture(scope="module")
def admittance(build_dir):
    subprocess.run(["cmake", "--build", str(build_dir), "--target", "hapgen_admittance"],
                   check=True, capture_output=True)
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


def test_nan_sensor_stops_the_admittance_display(admittance, tmp_path):
    p, s, d = run(admittance, tmp_path, duration=2, fault__nan_sensor_at=1.0)
    assert p.returncode == 3 and "NaN" in s["reason"]


def test_rotation_with_torque_feedback_tracks_the_orientation(admittance, tmp_path):
    """7.1, Figures 7.4-7.6: a moment about the base y axis (across the axle) turns the
    dumbbell and back; the handle's orientation follows within 0.01 rad."""
    p, s, d = run(admittance, tmp_path, duration=3,
                  user__script_moment="0 0 0 0  0.5 0 0 0  0.75 0 0.3 0  1 0 0 0  1.5 0 0 0  "
                                      "1.75 0 -0.3 0  2 0 0 0")
    assert p.returncode == 0, p.stderr
    assert np.ptp(d["q5rad"]) > 0.3                         # the wrist really turned
    assert d["e_rotrad"].max() < 0.01 and d["e_posm"].max() < 0.005


@pytest.mark.parametrize("name, modes", [("dumbbell_translation", {"free"}),
                                         ("dumbbell_rolling", {"free", "rolling_both"})])
def test_hapgen_run_dumbbell_scenes(admittance, tmp_path, name, modes):
    """`hapgen run` on the 7.1 scenes: plots and summary written, tracking within the
    thesis' 5 mm, the expected constraint modes visited."""
    from codegen import scene
    from codegen.paths import ROOT

    code = scene.run(ROOT / "runtime" / "scenes" / f"{name}.toml", out=tmp_path)
    assert code == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["tracking_max"] < 0.005
    assert set(summary["modes"]) == modes
    for png in ("cartesian_motion.png", "tracking.png"):
        assert (tmp_path / png).stat().st_size > 10_000
