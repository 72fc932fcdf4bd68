"""The servo loop on every model backend (runtime/servo/backends.hpp) and the plant's
CVODES reference (runtime/studies/cvodes_reference.py).

Bounds: the three backends evaluate the same expressions and agree call for call to
<= 1e-12 relative (tests/test_backends.py; in practice 1e-15); the loop's filters and its
stable closed loop do not amplify that over a short scene, so the logged trajectories
must agree to 1e-9 (state absolutely, every other column relative to its magnitude) -
observed 1e-14 (state) and 3e-13 (the hand's force).  The comparison logs at 17
significant digits, so the bound is not hidden by the log's rounding.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import tomllib

import numpy as np
import pytest

from hapgen.codegen import casadi_archive
from hapgen.codegen.paths import BUILD, ROOT
from hapgen.runtime import backend_compare, scene as scenes
from hapgen.runtime.studies import cvodes_reference

AGREEMENT = 1e-9
pytestmark = pytest.mark.skipif(shutil.which("cmake") is None, reason="needs CMake")


def short_scene(tmp_path, name: str, duration: float, **tables) -> str:
    """A committed scene shortened to ``duration`` s, tables overridden, no plots."""
    doc = tomllib.loads((ROOT / "runtime" / "scenes" / f"{name}.toml").read_text())
    doc["scene"]["duration"] = duration
    doc.pop("accuracy", None)
    doc["outputs"] = {"plots": False}
    for t, keys in tables.items():
        doc.setdefault(t, {}).update(keys)
    path = tmp_path / f"{name}_short.toml"
    path.write_text(_toml(doc))
    return str(path)


def _toml(doc: dict) -> str:
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)
    return "".join(f"[{t}]\n" + "".join(f"{k} = {value(v)}\n" for k, v in keys.items())
                   for t, keys in doc.items())


@pytest.fixture(scope="module")
def torus_report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("torus_backends")
    code = backend_compare.run(short_scene(tmp, "torus", 0.5), "all", out=tmp, cvodes=True)
    return code, json.loads((tmp / "backends" / "backends.json").read_text()), tmp


def test_torus_scene_agrees_on_every_backend(torus_report):
    code, report, _ = torus_report
    assert code == 0
    runs = report["backends"]
    assert set(runs) == {"c", "casadi_c", "casadi"}
    for b, r in runs.items():
        # the loop's own safety checks: no monitor tripped, the whole scene ran
        assert r["status"] == "ok" and r["reason"] == "", (b, r)
        assert r["rows"] == r["rows_compared"] == 500
        assert r["max_state_diff"] <= AGREEMENT, (b, r)
        assert r["max_relative_diff"] <= AGREEMENT, (b, r)
        assert r["controller_ns_median"] > 0 and r["plant_ns_median"] > 0


def test_dumbbell_scene_agrees_on_every_backend(tmp_path):
    # the push along x starts at 0.5 s: 1.2 s covers the dumbbell's motion and its stop
    code = backend_compare.run(short_scene(tmp_path, "dumbbell_translation", 1.2), "all",
                               out=tmp_path)
    report = json.loads((tmp_path / "backends" / "backends.json").read_text())
    assert code == 0
    for b, r in report["backends"].items():
        assert r["status"] == "ok", (b, r)
        assert r["rows"] == 1200
        assert r["max_state_diff"] <= AGREEMENT, (b, r)
        assert r["max_relative_diff"] <= AGREEMENT, (b, r)
        # every model of the loop, the dumbbell's hybrid simulation too, on that backend
        cfg = (tmp_path / "backends" / b / scenes.CONFIG_NAME).read_text()
        for model in ("puma560", "torus", "dumbbell"):
            assert f"backend.{model} = {b}\n" in cfg, (b, model)
    log = backend_compare.read_log(tmp_path / "backends" / "casadi" / scenes.LOG_NAME)
    assert np.max(np.abs(log["xdm"] - log["xdm"][0])) > 1e-3      # the dumbbell did move


def test_dumbbell_contacts_agree_on_every_backend(tmp_path):
    """The dumbbell's hybrid simulation (runtime/hybrid) on each backend of its functions,
    through an impact (0.24 s), rolling on both wheels, and the release of one wheel then
    the other (2.31 s): the same mode at every sample, the trajectory within AGREEMENT.

    The bound: the 33 dumbbell functions the module calls agree between the backends to
    4.4e-15 relative (50 random points each, our C against CasADi's C and its Functions);
    one step makes about 30 calls, and the contact decisions (impact by bisection to
    gap_tol = 1e-9 m, release on the sign of a normal force) are far from their thresholds
    at these samples, so the difference grows only by the dynamics: observed 6e-14 (state)
    at 2 s and 9e-13 at 3 s.  Over the whole 7 s scene it reaches 1.1e-9: after lift-off the
    spinning free body doubles a perturbation every ~0.35 s, hence the 3 s here."""
    code = backend_compare.run(short_scene(tmp_path, "dumbbell_liftoff", 3.0), "all",
                               out=tmp_path)
    report = json.loads((tmp_path / "backends" / "backends.json").read_text())
    assert code == 0
    logs = {b: backend_compare.read_log(tmp_path / "backends" / b / scenes.LOG_NAME)
            for b in report["backends"]}
    modes = logs["c"]["mode1"]
    assert {0, 8} <= set(np.unique(modes))                      # free flight, rolling_both
    assert np.count_nonzero(np.diff(modes)) >= 3                # impact, release, release
    for b, r in report["backends"].items():
        assert r["status"] == "ok" and r["rows"] == 3000, (b, r)
        assert np.array_equal(logs[b]["mode1"], modes), b
        assert r["max_state_diff"] <= AGREEMENT, (b, r)
        assert r["max_relative_diff"] <= AGREEMENT, (b, r)


@pytest.mark.parametrize("backend", ["casadi_c", "casadi"])
def test_dumbbell_nan_stop_is_the_same_on_the_casadi_backends(tmp_path, backend):
    """An injected NaN sensor on the admittance display, the dumbbell on a CasADi backend:
    the same stop, with the same message, at the same instant as on our C."""
    path = short_scene(tmp_path, "dumbbell_liftoff", 0.3, fault={"nan_sensor_at": 0.1})
    backend_compare.run(path, f"c,{backend}", out=tmp_path)
    report = json.loads((tmp_path / "backends" / "backends.json").read_text())
    ours, theirs = report["backends"]["c"], report["backends"][backend]
    assert ours["status"] == theirs["status"] == "stopped"
    assert "NaN" in ours["reason"] and theirs["reason"] == ours["reason"]
    assert theirs["t_end"] == ours["t_end"]
    assert f"backend.dumbbell = {backend}\n" in (
        tmp_path / "backends" / backend / scenes.CONFIG_NAME).read_text()


@pytest.mark.parametrize("backend", ["casadi_c", "casadi"])
def test_safety_stops_are_the_same_on_the_casadi_backends(tmp_path, backend):
    """An injected NaN sensor stops the loop at the same instant, and a model guard that
    refuses the plant's input (a 1e15 N hand force past an absurd transducer range) stops
    it with our C's status message: the CasADi guard output is mapped to our codes."""
    nan = short_scene(tmp_path, "torus", 0.3, fault={"nan_sensor_at": 0.1})
    huge = short_scene(tmp_path, "torus", 0.3, user={"mode": "script", "script":
                                                        [[0.0, 0, 0, 0], [0.05, 1e15, 0, 0]]},
                       sensor={"limit": [1e300] * 6})
    for path, why in ((nan, "NaN"), (huge, "puma560_")):
        backend_compare.run(path, f"c,{backend}", out=tmp_path / why)
        report = json.loads((tmp_path / why / "backends" / "backends.json").read_text())
        ours, theirs = report["backends"]["c"], report["backends"][backend]
        assert ours["status"] == theirs["status"] == "stopped"
        assert why in ours["reason"] and theirs["reason"] == ours["reason"]
        assert theirs["t_end"] == ours["t_end"]


def test_unknown_backend_is_refused_naming_the_key(tmp_path):
    exe = scenes.build_servo()
    cfg = tmp_path / "servo.cfg"
    cfg.write_text("duration = 0.01\nbackend.torus = pinocchio\n")
    r = subprocess.run([str(exe), str(cfg)], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2
    assert "backend.torus must be c, casadi_c or casadi, got pinocchio" in r.stderr
    admittance = scenes.build_servo(target=scenes.ADMITTANCE_TARGET)
    cfg.write_text("duration = 0.01\ndisplay = dumbbell\nbackend.dumbbell = pinocchio\n")
    r = subprocess.run([str(admittance), str(cfg)], capture_output=True, text=True,
                       cwd=tmp_path)
    assert r.returncode == 2
    assert "backend.dumbbell must be c, casadi_c or casadi, got pinocchio" in r.stderr
    # the dumbbell's Functions are read from backend.casadi_dir too: a missing one is named
    cfg.write_text(f"duration = 0.01\ndisplay = dumbbell\nbackend.dumbbell = casadi\n"
                   f"backend.casadi_dir = {tmp_path}\nlog = l.csv\n")
    r = subprocess.run([str(admittance), str(cfg)], capture_output=True, text=True,
                       cwd=tmp_path)
    assert r.returncode == 2
    assert (f"{tmp_path}/dumbbell_" in r.stderr and "_ca.casadi" in r.stderr
            or "needs CasADi's C++ library" in r.stderr), r.stderr
    with pytest.raises(scenes.SceneError, match=r"\[backends\].puma560 must be one of"):
        scenes.scene_from_dict({"scene": {"name": "x"}, "backends": {"puma560": "fast"}})


def test_build_without_casadi_builds_the_default_and_names_what_is_missing(tmp_path):
    build = tmp_path / "build"
    # Debug (-O0): what is tested is the configuration, the link and the refusal, not speed;
    # the optimiser on the generated C is most of a Release build's minute
    for cmd in (["cmake", "-S", str(ROOT), "-B", str(build), "-DCMAKE_BUILD_TYPE=Debug",
                 "-DHAPGEN_WITH_CASADI=OFF", "-DHAPGEN_BUILD_EXAMPLES=OFF"],
                ["cmake", "--build", str(build), "--target", "hapgen_servo", "--parallel"]):
        r = subprocess.run(cmd, capture_output=True, text=True)
        assert r.returncode == 0, r.stdout + r.stderr
    cfg = tmp_path / "servo.cfg"
    for backend, code in (("c", 0), ("casadi_c", 0), ("casadi", 2)):
        cfg.write_text(f"duration = 0.01\nbackend.puma560 = {backend}\nlog = l.csv\n")
        r = subprocess.run([str(build / "hapgen_servo"), str(cfg)], capture_output=True,
                           text=True, cwd=tmp_path)
        assert r.returncode == code, (backend, r.stderr)
    assert "needs CasADi's C++ library" in r.stderr and "casadi_DIR" in r.stderr


# -- the CVODES reference ------------------------------------------------------------------

def test_replay_reproduces_the_plant_and_rk4_error_is_reported(torus_report):
    _, report, _ = torus_report
    cv = report["cvodes"]
    # the replay (RK4 on CasADi's forward dynamics, from the plant's own inputs) is the
    # plant's scheme on another implementation: the same state to round-off
    assert cv["replay_vs_log_q_rad"] <= 1e-12 and cv["replay_vs_log_qd_rad_s"] <= 1e-12
    # RK4 at 0.1 ms is close to the reference but not equal to it, period by period
    assert 0 < cv["rk4_vs_cvodes_q_rad"] <= 1e-8 and 0 < cv["rk4_vs_cvodes_qd_rad_s"] <= 1e-5
    assert cv["periods"] == 500
    # the energy balance with the applied work: both far below the work done, the
    # reference's far below RK4's bound
    assert abs(cv["energy_drift_rk4_J"]) <= 1e-6 * cv["applied_work_J"]
    assert abs(cv["energy_drift_cvodes_J"]) <= 1e-8 * cv["applied_work_J"]


def test_rk4_converges_to_cvodes_at_fourth_order(torus_report):
    """On the run's first 30 ms of plant inputs: halving RK4's step divides its distance to
    CVODES by ~16 until it reaches CVODES' own error."""
    _, _, tmp = torus_report
    inputs = cvodes_reference.read_trace(tmp / "backends" / "c" / backend_compare.TRACE_NAME)
    inputs = inputs[:300]
    plant = cvodes_reference.Plant()
    x0 = np.concatenate([[0.0, -1.0, 0.45, 0.0, 1.1, 0.0], np.zeros(7)])
    ref = plant.cvodes(x0, inputs, 1e-4)
    err = [np.max(np.abs(plant.rk4(x0, inputs, 1e-4, s)[:, :12] - ref[:, :12])) for s in (1, 2)]
    assert err[0] / err[1] >= 8, err           # 16 for 4th order; the stiff friction blurs it
    assert err[1] <= 1e-7


def test_cvodes_conserves_energy_of_the_frictionless_falling_arm():
    """Independent of RK4 and of the servo: with the friction parameters zeroed and no
    input, the arm falls under gravity and E = T + P must stay constant."""
    import json as _json
    spec = _json.loads((ROOT / "generated" / "puma560" / "puma560.spec.json")
                       .read_text())["spec"]
    p = np.array([0.0 if par["name"].startswith(("B_", "Tc_")) else float(par["default"])
                  for par in spec["params"]])
    plant = cvodes_reference.Plant(p)
    x0 = np.concatenate([[0.0, -1.0, 0.45, 0.0, 1.1, 0.0], np.zeros(7)])
    steps = 2000                                # 0.2 s at 0.1 ms
    ref = plant.cvodes(x0, np.zeros((steps, cvodes_reference.N_INPUTS)), 1e-4)
    E = plant.energies(ref)
    T = E - plant.energies(np.column_stack([ref[:, :6], np.zeros((len(ref), 7))]))
    assert T[-1] > 1.0                          # it did fall: over a joule of kinetic energy
    assert np.max(np.abs(E - E[0])) <= 1e-8 * T[-1]
    assert np.max(np.abs(ref[:, 12])) <= 1e-12  # no work without inputs or friction


def test_a_casadi_users_own_functions_run_the_loop(tmp_path):
    """backend.casadi_dir: a directory of the user's .casadi Functions.  One of them built
    by the user (an MX Function calling ours, i.e. another evaluation path) runs the loop
    to the same trajectory; a missing file and a Function of the wrong size are refused at
    start naming the file and the size."""
    import casadi as ca
    exe = scenes.build_servo()
    mine = tmp_path / "functions"
    mine.mkdir()
    for model in ("puma560", "torus"):          # ours, as loose files (from the archives)
        casadi_archive.extract(model, mine)
    ours = ca.Function.load(str(mine / "torus_frame_ca.casadi"))
    th, p = ca.MX.sym("theta", 2), ca.MX.sym("p", ours.size1_in(1))
    R, guard = ours(th, p)
    ca.Function("torus_frame_ca", [th, p], [R.T.T, guard], ["theta", "p"],
                ["R_v", "guard"]).save(str(mine / "torus_frame_ca.casadi"))

    def run(backend, extra=""):
        cfg = tmp_path / f"{backend}.cfg"
        cfg.write_text(f"duration = 0.2\nlog_digits = 17\nlog = {backend}.csv\n"
                       f"backend.puma560 = {backend}\nbackend.torus = {backend}\n"
                       f"backend.casadi_dir = {mine}\n{extra}")
        return subprocess.run([str(exe), str(cfg)], capture_output=True, text=True,
                              cwd=tmp_path)
    r = run("casadi")
    if r.returncode == 2 and "needs CasADi's C++ library" in r.stderr:
        pytest.skip("this build has no CasADi C++ library")
    assert r.returncode == 0, r.stderr
    assert run("c").returncode == 0
    a = backend_compare.read_log(tmp_path / "c.csv")
    b = backend_compare.read_log(tmp_path / "casadi.csv")
    assert backend_compare.differences(a, b)["max_state_diff"] <= AGREEMENT

    (mine / "torus_position_ca.casadi").unlink()
    r = run("casadi")
    assert r.returncode == 2 and f"{mine}/torus_position_ca.casadi" in r.stderr
    x, p = ca.SX.sym("theta", 3), ca.SX.sym("p", 6)
    ca.Function("torus_position_ca", [x, p], [x, ca.vertcat(1.0)]).save(
        str(mine / "torus_position_ca.casadi"))
    r = run("casadi")
    assert r.returncode == 2 and "input 0 has 3 elements, expected 2" in r.stderr
