"""Scenes (hapgen.runtime.scene) and the figures of a servo run (hapgen.runtime.plots): validation
errors that name the field, the flat config of the servo contract, plots and figures of
merit from a synthetic log, the runner against a stand-in executable, and `hapgen run`
end to end on build/hapgen_servo."""
import copy
import json
import re
import math
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from hapgen.runtime import plots, scene
from hapgen.codegen.paths import ROOT

SCENES = ["torus", "shift_wide", "shift_narrow"]

# The keys of the servo contract (the DEFAULTS table of runtime/servo/servo.cpp), written out here
# independently of hapgen.runtime.scene.DEFAULTS.
CONTRACT_KEYS = """duration controller_rate plant_rate log log_every seed display torus.L1
torus.L2 torus.theta_start gains.kp gains.kd gains.kp_orient gains.kd_orient robot.q0
robot.torque_limit robot.joint_lower robot.joint_upper robot.encoder_resolution
ft.noise_force ft.noise_torque ft.limit ft.cutoff velocity.cutoff user.mode user.hand_k
user.hand_d user.normal_push user.path user.circle_center user.circle_radius
user.circle_period user.waypoints user.script shift.n shift.gate shift.channel
shift.travel shift.k_wall shift.d_wall shift.detent shift.detent_at shift.push
shift.push_threshold safety.jitter_limit safety.watchdog fault.nan_sensor_at
fault.stall_at fault.ft_overrange_at fault.jitter_at torus.offset user.script_moment
dumbbell.m_D dumbbell.m_w1 dumbbell.m_w2 dumbbell.r dumbbell.R dumbbell.L dumbbell.g
dumbbell.surface dumbbell.z_s dumbbell.box dumbbell.k_box dumbbell.d_box admittance.kp
admittance.kv admittance.kc admittance.dls_eps admittance.dls_lambda dumbbell.integrator
safety.passivity_limit user.grip_path user.hand_k_rot user.hand_d_rot dumbbell.angle_box
dumbbell.k_angle_box dumbbell.d_angle_box dumbbell.wheels admittance.min_mass_1kHz
admittance.min_inertia_1kHz robot.friction_comp_velocity safety.saturation_window
safety.saturation_fraction safety.chatter_window safety.chatter_rate
robot.friction_comp_mode realtime.sample_timeout realtime.max_lost
realtime.peer_timeout realtime.phase backend.puma560 backend.torus backend.dumbbell
backend.casadi_dir log_digits
plant_trace""".split()

CSV_HEADER = ("t[s]," + ",".join(f"q{i}[rad]" for i in range(1, 7)) + ","
              + ",".join(f"qd{i}[rad/s]" for i in range(1, 7)) + ","
              + ",".join(f"tau{i}[N m]" for i in range(1, 7)) + ","
              "x[m],y[m],z[m],xvd[m],yvd[m],zvd[m],theta1[rad],theta2[rad],e_normal[m],"
              "F_theta1[N],F_theta2[N],F_normal[N],Fu_x[N],Fu_y[N],Fu_z[N],"
              "ft_x[N],ft_y[N],ft_z[N],V[J],wall[1]")


def doc(name="torus"):
    return tomllib.loads((ROOT / "runtime" / "scenes" / f"{name}.toml").read_text())


# -- validation --------------------------------------------------------------------

def _set(table, key, value):
    def edit(d):
        d.setdefault(table, {})[key] = value
    return edit


def _drop(table, key):
    def edit(d):
        d[table].pop(key)
    return edit


BAD_TORUS = [
    (_set("gains", "kp", "fast"), '[gains].kp must be a number > 0 (N/m), got "fast"'),
    (_set("gains", "kp", -5.0), "[gains].kp must be a number > 0 (N/m), got -5.0"),
    (_set("gains", "kd", True), "[gains].kd must be a number >= 0 (N s/m), got true"),
    (_set("robot", "q0", [0.0, 0.1, 0.2]), "[robot].q0 must be a list of 6 numbers (rad), "
                                            "got [0.0, 0.1, 0.2]"),
    (_set("robot", "q0", [0, 0, 0, 0, 0, "x"]), "[robot].q0 must be a list of 6 numbers (rad)"),
    (_set("robot", "q0", [0.0, 1.5, 0.45, 0.0, 1.1, 0.0]),
     "[robot].q0[1] = 1.5 rad is outside the joint range [-3.93, 0.79] rad"),
    (_set("robot", "torque_limit", [1, 1, 1, 1, 1, 0]),
     "[robot].torque_limit must be a list of 6 numbers > 0 (N m)"),
    (_set("gainz", "kp", 1.0), "unknown table [gainz]; a scene has the tables [scene], "
                               "[display], [gains], [robot], [sensor], [user], [dumbbell], "
                               "[admittance], [safety], [fault], [accuracy], [outputs]"),
    (_set("gains", "kpp", 1.0), "unknown key [gains].kpp; [gains] has the keys kp, kd, "
                                "kp_orient, kd_orient"),
    (_set("scene", "plant_rate", 2500), "[scene].controller_rate (1000 Hz) must divide "
                                        "[scene].plant_rate (2500 Hz)"),
    (_set("scene", "controller_rate", 1000.0), "[scene].controller_rate must be an integer > "
                                               "0 and <= 1e+07 (Hz), got 1000.0"),
    (_set("scene", "duration", 0), "[scene].duration must be a number > 0 (s), got 0"),
    (_set("scene", "duration", float("nan")), "[scene].duration must be a number > 0 (s)"),
    (_set("scene", "log_every", 0), "[scene].log_every must be an integer >= 1"),
    (_set("scene", "models", ["puma560", "torus", "kuka"]),
     '[scene].models must be a list of model names from "dumbbell", "torus", "puma560"'),
    (_set("scene", "models", ["torus"]), 'including "puma560" and "torus"'),
    (_set("scene", "name", "my scene"), "[scene].name must be a non-empty name"),
    (_set("display", "kind", "sphere"), '[display].kind must be one of "torus", "shift", '
                                        '"dumbbell", got "sphere"'),
    (_set("display", "L2", 0.3), "[display].L2 (tube radius, 0.3 m) must be smaller than "
                                 "[display].L1"),
    (_set("display", "pattern", "wide"), '[display].pattern is only used with kind = "shift"'),
    (_set("display", "theta_start", 0.0), "[display].theta_start must be a list of 2 numbers "
                                          "(rad), got 0.0"),
    (_set("sensor", "cutoff", "30 Hz"), '[sensor].cutoff must be a number > 0 (Hz), got '
                                        '"30 Hz"'),
    (_set("user", "mode", "robot"), '[user].mode must be one of "none", "script", "hand"'),
    (_set("user", "waypoints", [[0.0, 0.0]]),
     "[user].waypoints must be a non-empty list of [theta1, theta2, t] rows (rad, rad, s)"),
    (_set("user", "waypoints", [[0.0, 0.0, 0.0], [0.1, 0.0, 2.0], [0.2, 0.0, 1.0]]),
     "[user].waypoints must be a non-empty list of [theta1, theta2, t] rows (rad, rad, s), "
     "times increasing; got the times [0.0, 2.0, 1.0] s"),
    (_set("user", "script", [[0.0, 1.0, 2.0]]),
     "[user].script must be a non-empty list of [t, Fx, Fy, Fz] rows (s, N, N, N)"),
    (_set("user", "mode", "script"), '[user].mode = "script" needs [user].script'),
    (_set("user", "path", "waypoints"), '[user].path = "waypoints" needs [user].waypoints'),
    (_set("fault", "stall_at", "never"), '[fault].stall_at must be a number (s; < 0: off), '
                                         'got "never"'),
    (_set("outputs", "plots", "yes"), '[outputs].plots must be true or false, got "yes"'),
    (_drop("scene", "name"), None),     # a scene without a name takes its file's stem
]


@pytest.mark.parametrize("edit,message", BAD_TORUS,
                         ids=[m or "no-name" for _, m in BAD_TORUS])
def test_bad_torus_scene_names_the_field(edit, message):
    d = doc("torus")
    edit(d)
    if message is None:
        assert scene.scene_from_dict(d, "scene torus.toml", ROOT / "x" / "torus.toml").name \
            == "torus"
        return
    with pytest.raises(scene.SceneError) as err:
        scene.scene_from_dict(d, "scene torus.toml")
    assert str(err.value).startswith("scene torus.toml: ")
    assert message in str(err.value)


def _explicit(**geometry):
    """The pattern replaced by explicit gate, channel, travel."""
    def edit(d):
        d["display"].pop("pattern")
        d["display"].update(geometry)
    return edit


BAD_SHIFT = [
    (_set("display", "gate", 0.2), '[display].pattern = "wide" and [display].gate both given'),
    (_set("display", "pattern", "medium"), '[display].pattern must be one of "wide", '
                                           '"narrow", got "medium"'),
    (_set("display", "n", 1), "[display].n must be a number >= 2 (Lamé exponent), got 1"),
    (_explicit(gate=0.05, channel=0.06),
     "[display].channel (0.06 rad) must be smaller than [display].gate (0.05 rad)"),
    (_explicit(gate=0.25, channel=0.06, travel=0.05),
     "[display].channel (0.06 rad) must be smaller than [display].travel (0.05 rad)"),
]


@pytest.mark.parametrize("edit,message", BAD_SHIFT, ids=[m for _, m in BAD_SHIFT])
def test_bad_shift_scene_names_the_field(edit, message):
    d = doc("shift_wide")
    edit(d)
    with pytest.raises(scene.SceneError, match="^scene shift_wide.toml: ") as err:
        scene.scene_from_dict(d, "scene shift_wide.toml")
    assert message in str(err.value)


def test_top_level_value_and_missing_scene_table_are_named():
    with pytest.raises(scene.SceneError, match=r"top-level key duration = 10: every key "
                       r"belongs in one of the tables .*\(did you mean \[scene\]\.duration\?\)"):
        scene.scene_from_dict({"duration": 10, **doc()}, "scene x.toml")
    d = doc()
    del d["scene"]
    with pytest.raises(scene.SceneError, match=r"missing table \[scene\]"):
        scene.scene_from_dict(d, "scene x.toml")


def test_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "broken.toml"
    bad.write_text("[scene]\nname = \"broken\"\nduration = \n")
    with pytest.raises(scene.SceneError, match="^scene broken.toml: not valid TOML"):
        scene.load_scene(bad)
    typo = tmp_path / "typo.toml"
    typo.write_text("[scene]\nname = \"typo\"\n[gains]\nkp = \"fast\"\n")
    with pytest.raises(scene.SceneError) as err:
        scene.load_scene(typo)
    assert str(err.value) == ('scene typo.toml: [gains].kp must be a number > 0 (N/m), '
                              'got "fast"')
    with pytest.raises(scene.SceneError, match="no such file"):
        scene.load_scene(tmp_path / "absent.toml")


# -- the committed scenes and the flat config ------------------------------------------

@pytest.mark.parametrize("name", SCENES)
def test_committed_scenes_validate(name):
    s = scene.load_scene(ROOT / "runtime" / "scenes" / f"{name}.toml")
    assert s.name == name
    assert set(s.models) == {"puma560", "torus"}
    assert s.plots and s.out_dir == ROOT / "out" / name
    assert s.config["display"] == ("torus" if name == "torus" else "shift")
    lower, upper = s.config["robot.joint_lower"], s.config["robot.joint_upper"]
    # the start pose keeps a margin from every joint limit
    assert all(lo + 0.1 < q < hi - 0.1 for lo, q, hi in zip(lower, s.config["robot.q0"], upper))


def test_default_scene_is_the_torus():
    assert scene.DEFAULT_SCENE == ROOT / "runtime" / "scenes" / "torus.toml"


def test_shift_scenes_go_through_the_gears_in_order():
    for name, gate in (("shift_wide", 0.25), ("shift_narrow", 0.15)):
        cfg = scene.load_scene(ROOT / "runtime" / "scenes" / f"{name}.toml").config
        assert cfg["shift.gate"] == gate
        wp = np.reshape(cfg["user.waypoints"], (-1, 3))
        assert 12 <= wp[-1, 2] <= 16 and cfg["duration"] == wp[-1, 2]
        gears = []
        for t1, t2, _ in wp:
            g = ("N" if abs(t2) < 0.1 else
                 {(-1, 1): "1", (-1, -1): "2", (1, 1): "3", (1, -1): "4"}[
                     (int(np.sign(t1)), int(np.sign(t2)))])
            if not gears or gears[-1] != g:
                gears.append(g)
        assert gears == ["N", "1", "N", "2", "N", "3", "4"]
        # each gear target lies in the pattern
        inside = plots.shift_outside(wp[:, 0], wp[:, 1], cfg["shift.gate"],
                                     cfg["shift.channel"], cfg["shift.travel"])
        assert np.all(inside[[i for i in range(len(wp)) if abs(wp[i, 1]) > 0.2]] == 0)


def test_flattening_gives_every_contract_key():
    s = scene.load_scene(ROOT / "runtime" / "scenes" / "torus.toml")
    assert list(s.config) == CONTRACT_KEYS
    cfg = s.config
    assert cfg["gains.kp"] == 5000.0 and cfg["torus.L1"] == 0.2 and cfg["torus.L2"] == 0.08
    assert cfg["display"] == "torus" and cfg["user.path"] == "circle"
    assert cfg["velocity.cutoff"] == 200.0 and cfg["ft.cutoff"] == 30.0
    assert cfg["user.circle_radius"] == [0.3, 0.5] and len(cfg["robot.q0"]) == 6
    assert cfg["log"] == "servo.csv"

    narrow = scene.load_scene(ROOT / "runtime" / "scenes" / "shift_narrow.toml").config
    assert (narrow["shift.gate"], narrow["shift.channel"]) == (0.15, 0.03)
    wide = scene.load_scene(ROOT / "runtime" / "scenes" / "shift_wide.toml").config
    assert (wide["shift.gate"], wide["shift.channel"]) == (0.25, 0.06)
    assert wide["user.waypoints"][:6] == [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    assert len(wide["user.waypoints"]) % 3 == 0

    d = doc()
    d["user"].update(mode="script", script=[[0, 0, 0, 0], [1.5, 0, 10, 0]])
    d["display"].update(kind="shift", gate=0.3, channel=0.05, travel=0.4)
    cfg = scene.scene_from_dict(d, "scene t").config
    assert cfg["user.script"] == [0.0, 0.0, 0.0, 0.0, 1.5, 0.0, 10.0, 0.0]
    assert (cfg["shift.gate"], cfg["shift.channel"], cfg["shift.travel"]) == (0.3, 0.05, 0.4)


def test_config_file_is_key_value_lines(tmp_path):
    s = scene.load_scene(ROOT / "runtime" / "scenes" / "shift_wide.toml")
    path = scene.write_config(s, tmp_path)
    parsed = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            key, value = (part.strip() for part in line.split("=", 1))
            parsed[key] = value
    assert list(parsed) == CONTRACT_KEYS
    for key, value in s.config.items():
        if isinstance(value, list):
            assert [float(v) for v in parsed[key].split()] == value
        elif isinstance(value, str):
            assert parsed[key] == value
        else:
            assert float(parsed[key]) == value
    assert parsed["display"] == "shift" and parsed["robot.encoder_resolution"] == "1e-05"


def test_missing_models_only_are_regenerated(monkeypatch):
    from hapgen.codegen import generate
    assert scene.missing_models(["puma560", "torus"]) == []
    assert scene.missing_models(["torus", "no_such_model"]) == ["no_such_model"]
    calls = []
    monkeypatch.setattr(generate, "regenerate", lambda names: calls.append(names))
    monkeypatch.setattr(scene, "missing_models", lambda names: ["torus"])
    assert scene.ensure_models(["puma560", "torus"]) == ["torus"]
    assert calls == [["torus"]]


# -- plots and figures of merit from a synthetic log ---------------------------------

GATE, CHANNEL, TRAVEL = 0.25, 0.06, 0.35
CENTRE = np.array([0.45, -0.15, -0.3])
L1, L2 = 0.2, 0.08


def synthetic_log(path, display):
    """2 s at 1 kHz with known extremes; returns the columns written."""
    t = np.arange(2000) * 1e-3
    n = t.size
    rng = np.random.default_rng(3)
    cols = {"t": t}
    for i in range(1, 7):
        cols[f"q{i}"] = 0.1 * i * np.sin(t)
        cols[f"qd{i}"] = 0.1 * i * np.cos(t)
        cols[f"tau{i}"] = 2.0 * i * np.sin(2 * np.pi * t + i)
    cols["tau3"][1500] = -77.0                  # a peak of tau3, negative
    theta1 = 0.2 * np.sin(np.pi * t)
    theta2 = 0.3 * np.sin(2 * np.pi * t)
    if display == "shift":
        # inside the H except three rows outside it, by 0.01, 0.005 and 0.004 rad
        theta1, theta2 = np.where(np.abs(theta2) > CHANNEL, -GATE, theta1), theta2
        theta1[100], theta2[100] = -GATE - CHANNEL - 0.01, 0.2          # beyond a side wall
        theta1[200], theta2[200] = -GATE - CHANNEL - 0.003, TRAVEL + 0.004   # a corner
        theta1[300], theta2[300] = 0.0, CHANNEL + 0.004                  # into a block
    e = 0.004 + 0.002 * np.sin(3 * t) + 1e-4 * rng.standard_normal(n)
    e[t < 0.5] = 0.05                           # a start transient the statistics skip
    e[1200] = -0.0065                           # largest |e| after 0.5 s, inward
    r = L1 + L2 * np.cos(theta2)
    xvd = CENTRE + np.stack([r * np.sin(theta1), -L2 * np.sin(theta2), r * np.cos(theta1)], 1)
    normal = np.stack([np.cos(theta2) * np.sin(theta1), -np.sin(theta2),
                       np.cos(theta2) * np.cos(theta1)], 1)
    x = xvd + e[:, None] * normal
    for k, name in enumerate("xyz"):
        cols[name], cols[name + "vd"] = x[:, k], xvd[:, k]
    cols.update(theta1=theta1, theta2=theta2, e_normal=e,
                F_theta1=3 * np.sin(5 * t), F_theta2=-4.5 * np.cos(7 * t),
                F_normal=-5000 * e, Fu_x=np.ones(n), Fu_y=np.zeros(n), Fu_z=-np.ones(n),
                ft_x=np.zeros(n), ft_y=np.ones(n), ft_z=np.ones(n),
                V=0.5 * 5000 * e ** 2, wall=(np.arange(n) % 4 == 0).astype(float))
    cols["F_theta1"][700] = -12.5
    names = [h.split("[")[0] for h in CSV_HEADER.split(",")]
    data = np.column_stack([cols[c] for c in names])
    np.savetxt(path, data, delimiter=",", header=CSV_HEADER, comments="", fmt="%.10g")
    return cols


def synthetic_config(display):
    cfg = dict(scene.DEFAULTS)
    cfg.update({"display": display, "shift.gate": GATE, "shift.channel": CHANNEL,
                "shift.travel": TRAVEL, "torus.L1": L1, "torus.L2": L2})
    return cfg


RESULT = {"status": "stopped", "reason": "joint 2 outside its limits", "t_end": 1.999,
          "controller_ns_median": 1234.0, "controller_ns_p99": 2345.0,
          "plant_ns_median": 23456.0, "wall_s": 0.5, "realtime_factor": 3.998, "steps": 2000}


def distance_to_union(p, boxes):
    """Independent reference: distance from p to the nearest of the boxes (lo, hi)."""
    return min(np.linalg.norm(p - np.clip(p, lo, hi)) for lo, hi in boxes)


@pytest.mark.parametrize("display", ["torus", "shift"])
def test_summary_and_plots_from_a_synthetic_log(tmp_path, display):
    cols = synthetic_log(tmp_path / "servo.csv", display)
    log = plots.read_log(tmp_path / "servo.csv")
    assert set(log) == set(plots.COLUMNS) and log["t"].size == 2000
    cfg = synthetic_config(display)
    s = plots.summarize(log, cfg, RESULT, "synthetic")

    after = np.abs(cols["e_normal"][cols["t"] >= 0.5])
    assert s["e_normal"]["max"] == pytest.approx(0.0065, rel=1e-8)
    assert s["e_normal"]["min"] == pytest.approx(after.min(), rel=1e-8)
    assert s["e_normal"]["rms"] == pytest.approx(math.sqrt(np.mean(after ** 2)), rel=1e-8)
    assert s["F_theta1_max"] == pytest.approx(12.5)
    assert s["F_theta2_max"] == pytest.approx(np.abs(cols["F_theta2"]).max(), rel=1e-8)
    assert s["F_normal_max"] == pytest.approx(5000 * 0.05, rel=1e-8)   # in the transient
    assert s["tau"][2] == {"joint": 3, "max": pytest.approx(77.0), "limit": 89.4,
                           "fraction_of_limit": pytest.approx(77.0 / 89.4)}
    assert s["tau"][5]["max"] == pytest.approx(np.abs(cols["tau6"]).max(), rel=1e-8)
    assert s["wall_fraction"] == pytest.approx(0.25)
    assert s["status"] == "stopped" and s["reason"] == "joint 2 outside its limits"
    assert s["controller_ns_p99"] == 2345.0 and s["realtime_factor"] == 3.998
    if display == "shift":
        boxes = [((-GATE - CHANNEL, -TRAVEL), (-GATE + CHANNEL, TRAVEL)),
                 ((GATE - CHANNEL, -TRAVEL), (GATE + CHANNEL, TRAVEL)),
                 ((-GATE, -CHANNEL), (GATE, CHANNEL))]
        reference = max(distance_to_union(np.array(p), boxes)
                        for p in zip(cols["theta1"], cols["theta2"]))
        assert reference == pytest.approx(0.01, rel=1e-6)
        assert s["penetration_max"] == pytest.approx(reference, rel=1e-6)
        dist = plots.shift_outside(cols["theta1"][[200, 300]], cols["theta2"][[200, 300]],
                                   GATE, CHANNEL, TRAVEL)
        assert dist == pytest.approx([0.005, 0.004], rel=1e-6)
    else:
        assert s["penetration_max"] is None

    assert plots.torus_centre(log, L1, L2) == pytest.approx(CENTRE, abs=1e-8)
    text = plots.write_summary(s, tmp_path)
    assert json.loads((tmp_path / "summary.json").read_text())["e_normal"]["max"] \
        == pytest.approx(0.0065)
    assert (tmp_path / "summary.md").read_text() == text
    assert "stopped (joint 2 outside its limits)" in text
    assert "0.0065" in text and "| 3 | 77 N m | 89.4 N m | 86.1% |" in text
    assert ("n/a (no walls)" in text) == (display == "torus")

    written = plots.write_plots(log, cfg, tmp_path, title="synthetic", result=RESULT)
    assert [p.name for p in written] == list(plots.PLOT_FILES)
    for p in written:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000


def test_log_with_nan_rows_and_missing_columns(tmp_path):
    path = tmp_path / "servo.csv"
    synthetic_log(path, "torus")
    lines = path.read_text().splitlines()
    row = lines[-1].split(",")
    row[1] = "-nan"
    row[27] = "nan"                        # e_normal of the last row (after a NaN fault)
    path.write_text("\n".join(lines[:-1] + [",".join(row)]) + "\n")
    log = plots.read_log(path)
    assert math.isnan(log["e_normal"][-1])
    s = plots.summarize(log, synthetic_config("torus"), None)
    assert s["e_normal"]["max"] == pytest.approx(0.0065) and s["status"] is None
    (tmp_path / "short.csv").write_text("t[s],q1[rad]\n0,0\n")
    with pytest.raises(ValueError, match="lacks the columns q2, q3"):
        plots.read_log(tmp_path / "short.csv")


# -- the runner, against a stand-in executable ---------------------------------------

FAKE_SERVO = f"""#!{sys.executable}
import json, sys
cfg = {{}}
for line in open(sys.argv[1]).read().splitlines():
    if "=" in line and not line.startswith("#"):
        key, value = line.split("=", 1)
        cfg[key.strip()] = value.strip()
for i in range(101):
    print(f"progress {{i / 100:.2f}}", file=sys.stderr, flush=True)
    if i == 50:
        print("halfway there", file=sys.stderr, flush=True)
print("some other output")
print(json.dumps({{"status": "stopped", "reason": "watchdog", "t_end": 0.5,
                  "duration": float(cfg["duration"])}}))
sys.exit(3)
"""


def test_runner_draws_progress_and_reads_the_result_line(tmp_path):
    exe = tmp_path / "fake_servo"
    exe.write_text(FAKE_SERVO)
    exe.chmod(0o755)
    s = scene.load_scene(ROOT / "runtime" / "scenes" / "torus.toml")
    cfg = scene.write_config(s, tmp_path)

    class Stream:
        def __init__(self):
            self.text = ""

        def write(self, s):
            self.text += s

        def flush(self):
            pass

        def isatty(self):
            return True

    stream = Stream()
    code, result = scene.run_servo(exe, cfg, tmp_path, stream)
    assert code == 3
    assert result == {"status": "stopped", "reason": "watchdog", "t_end": 0.5,
                      "duration": 10.0}
    frames = stream.text.split("\r")
    assert "[" + "#" * 20 + "." * 20 + "]  50%" in frames
    assert "fake_servo: halfway there\n" in stream.text     # named after the program
    assert stream.text.endswith("[" + "#" * 40 + "] 100%\n")


def test_progress_bar_redraws_every_10_percent_off_a_terminal():
    class Log(list):
        def write(self, s):
            self.append(s)

        def flush(self):
            pass

    log = Log()
    bar = scene.ProgressBar(log, width=10)
    for i in range(101):
        bar.update(i / 100)
    bar.close()
    assert "".join(log).count("%") == 11
    assert "".join(log).endswith("[##########] 100%\n")


# -- end to end ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def servo():
    try:
        return scene.build_servo()
    except scene.RunError as err:
        pytest.skip(f"build/hapgen_servo cannot be built: {err}")


def test_hapgen_run_torus_end_to_end(servo, tmp_path):
    out = tmp_path / "torus"
    r = subprocess.run([sys.executable, "-m", "hapgen.codegen.cli", "run",
                        "runtime/scenes/torus.toml", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    run_stderr = r.stderr
    assert "# Scene torus: summary" in r.stdout and "100%" in r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["t_end"] == pytest.approx(10.0)
    assert summary["rows"] == 10000
    # the thesis' 7.2 reports 0.0018-0.007 m; the hand presses outward with 15 N
    assert 0.0005 < summary["e_normal"]["rms"] < 0.007
    assert summary["e_normal"]["max"] < 0.01
    assert all(j["fraction_of_limit"] < 1 for j in summary["tau"])
    assert summary["realtime_factor"] > 0 and summary["controller_ns_median"] > 0
    for name in plots.PLOT_FILES + ("servo.cfg", "servo.csv", "summary.md"):
        assert (out / name).stat().st_size > 0
    log = plots.read_log(out / "servo.csv")
    assert np.isfinite(log["e_normal"]).all()
    # [accuracy] tolerance = 1e-3: the PUMA model pruned to the scene's workspace meets it
    # along the scene's own run (against the full generated model at every logged state)
    acc = json.loads((out / "accuracy.json").read_text())
    assert acc["n_points"] == 10000 and acc["n_outside"] == 0
    for fn in ("inertia", "gravity", "coriolis_vector"):
        r = acc["functions"][fn]
        assert r["tol"] == pytest.approx(1e-3) and r["max_abs_error"] <= 1e-3 and r["ok"]
    kept, full = acc["terms"]["inertia"]
    assert kept < full                        # something was pruned
    assert "tolerance 0.001: met" in run_stderr


def test_hapgen_run_reports_a_safety_stop(servo, tmp_path):
    text = (ROOT / "runtime" / "scenes" / "torus.toml").read_text()
    text = text.replace("duration = 10.0", "duration = 1.5").replace(
        "stall_at = -1.0", "stall_at = 0.6").replace('name = "torus"', 'name = "stall"')
    path = tmp_path / "stall.toml"
    path.write_text(text)
    r = subprocess.run([sys.executable, "-m", "hapgen.codegen.cli", "run", str(path), "--out",
                        str(tmp_path / "out"), "--no-plots"],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 3, r.stderr
    assert "SAFETY STOP at t = 0.6" in r.stderr and "watchdog" in r.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "stopped" and 0.6 <= summary["t_end"] < 0.62
    assert not (tmp_path / "out" / "constraint_motion.png").exists()


def test_hapgen_run_rejects_a_bad_scene_before_building(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[scene]\nname = "bad"\n[gains]\nkp = "fast"\n')
    r = subprocess.run([sys.executable, "-m", "hapgen.codegen.cli", "run", str(path)], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert 'error: scene bad.toml: [gains].kp must be a number > 0 (N/m), got "fast"' \
        in r.stderr


# -- issue 13: sizes, physics and [accuracy] refused before any simulation ----------------------

def _db(**tables):
    d = doc("dumbbell_general")
    for t, kv in tables.items():
        d.setdefault(t, {}).update(kv)
    return d


def _torus(**tables):
    d = doc("torus")
    for t, kv in tables.items():
        d.setdefault(t, {}).update(kv)
    return d


BAD_SIZES_AND_PHYSICS = [
    (_torus(scene={"duration": 1e9}), "[scene].duration x [scene].plant_rate = 1e+13 plant "
                                      "steps, more than the 1e+07"),
    (_torus(scene={"duration": 1e300}), "plant steps, more than the 1e+07"),
    (_torus(scene={"duration": 1e-9}), "[scene].duration (1e-09 s) must be at least one "
                                       "controller period"),
    (_torus(scene={"plant_rate": 10**18}), "[scene].plant_rate must be an integer > 0 and "
                                           "<= 1e+07 (Hz), got 1000000000000000000"),
    (_torus(scene={"log_every": 10**11}), "[scene].log_every must be an integer >= 1 and "
                                          "<= 1e+09"),
    (_torus(scene={"controller_rate": 10**7, "plant_rate": 10**7}),
     "[scene].duration x [scene].plant_rate = 1e+08 plant steps"),
    (_torus(scene={"controller_rate": 10**6, "plant_rate": 10**6, "duration": 5.0}),
     "the log would have 5e+06 rows"),
    (_torus(scene={"seed": -1}), "[scene].seed must be an integer >= 0"),
    (_torus(sensor={"cutoff": 600.0}), "[sensor].cutoff (600 Hz) must be below the Nyquist "
                                       "frequency controller_rate / 2 = 500 Hz"),
    (_torus(sensor={"velocity_cutoff": 500.0}), "[sensor].velocity_cutoff (500 Hz) must be "
                                                "below the Nyquist"),
    (_torus(safety={"saturation_fraction": 0.0}), "[safety].saturation_fraction must be a "
                                                  "number > 0 and <= 1"),
    (_torus(safety={"chatter_window": 11.0}), "[safety].chatter_window must be a number > 0 "
                                              "and <= 10 (s)"),
    (_torus(scene={"duration": 0.001}, accuracy={"tolerance": 1e-3}),
     "[accuracy] checks the model along the run's log, which needs at least 2 rows"),
    (_db(user={"grip_path": [[0, 0, 0, 0], [1, 0, 0, 0.1], [0.5, 0, 0, 0]]}),
     "[user].grip_path must be a non-empty list of [t, dx, dy, dz] rows (s, m, m, m), times "
     "increasing; got the times [0, 1, 0.5] s"),
    (_db(dumbbell={"r": 0.1}), "[dumbbell].r (axle radius, 0.1 m) must be smaller than "
                               "[dumbbell].R (wheel radius, 0.06 m)"),
    (_db(dumbbell={"L": 1e-9}), "[dumbbell].L (axle length, wheel to wheel, 1e-09 m) must be "
                                "at least [dumbbell].R"),
    (_db(accuracy={"tolerance": 1e-3}), '[accuracy] applies to the PUMA model of the torus '
                                        'and shift displays, not to [display].kind = '
                                        '"dumbbell"'),
]


@pytest.mark.parametrize("d, message", BAD_SIZES_AND_PHYSICS,
                         ids=[m[:60] for _, m in BAD_SIZES_AND_PHYSICS])
def test_sizes_and_physics_are_refused_naming_the_field(d, message):
    with pytest.raises(scene.SceneError) as err:
        scene.scene_from_dict(d, "scene x.toml")
    assert message in str(err.value), str(err.value)


def test_a_suspicious_but_legal_mass_is_a_warning():
    s = scene.scene_from_dict(_db(dumbbell={"m_D": 1e12}), "scene x.toml")
    assert len(s.warnings) == 1 and "[dumbbell].m_D = 1e+12 kg" in s.warnings[0]
    assert not scene.scene_from_dict(_db(), "scene x.toml").warnings


def test_the_size_limits_are_the_executables():
    """scene.py and servo.hpp refuse the same sizes (the executables run alone too)."""
    text = (ROOT / "runtime" / "servo" / "servo.hpp").read_text()
    for name, value in (("MAX_RATE", scene.MAX_RATE), ("MAX_PLANT_STEPS", scene.MAX_PLANT_STEPS),
                        ("MAX_LOG_ROWS", scene.MAX_LOG_ROWS),
                        ("MAX_LOG_EVERY", scene.MAX_LOG_EVERY)):
        m = re.search(rf"constexpr double {name} = ([0-9.e+]+);", text)
        assert m and float(m.group(1)) == value, name
    cpp = (ROOT / "runtime" / "servo" / "servo.cpp").read_text()
    for key in ("safety.saturation_window", "safety.saturation_fraction",
                "safety.chatter_window", "safety.chatter_rate"):
        m = re.search(rf'\{{"{re.escape(key)}", "([^"]+)"\}}', cpp)
        assert m and float(m.group(1)) == scene.DEFAULTS[key], key


def test_hapgen_run_reports_a_runaway_as_a_safety_stop(servo, tmp_path):
    """gains.kp = 1e12: the summary says stopped, with the joint, and the exit is 3."""
    text = (ROOT / "runtime" / "scenes" / "torus.toml").read_text()
    text = text.replace("duration = 10.0", "duration = 1.0").replace(
        'name = "torus"', 'name = "runaway"').replace("kp = 5000.0", "kp = 1e12")
    assert "kp = 1e12" in text
    path = tmp_path / "runaway.toml"
    path.write_text(text)
    r = subprocess.run([sys.executable, "-m", "hapgen.codegen.cli", "run", str(path), "--out",
                        str(tmp_path / "out"), "--no-plots"],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 3, r.stderr[-500:]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "stopped"
    assert re.search(r"torque (saturation|chatter): joint [1-6]", summary["reason"])
    assert "SAFETY STOP" in r.stderr
