"""hapgen.runtime.studies.integrators against properties it must show and that it does not compute
itself: the convergence orders read off its error column (least squares here), bounded
energy error of semi-implicit Euler against the linear drift of explicit Euler, the
implicit midpoint's energy against explicit midpoint and Euler on long runs, RK4's larger
stable step, and the quick report's files (CSV = JSON, every row present, the figures
recomputed in this process equal to those from the worker processes).  No timing is
asserted.

The build directory is $HAPGEN_BUILD_DIR if set (only the targets the report needs are
built), else the session's build/ (conftest)."""
import csv
import json
import math
import os
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from hapgen.runtime.studies import integrators as ir

EXPECTED_ORDER = {"euler": 1, "semi_implicit_euler": 1, "midpoint": 2, "rk4": 4,
                  "implicit_midpoint": 2}
SMALL = ir.Settings(dumbbell_T=1.0, plant_T=0.2,
                    steps=(5e-2, 2e-2, 1e-2, 5e-3, 2e-3, 1e-3, 5e-4), samples=50,
                    stable_T=0.5, long_steps=(), c_timed_steps=100, py_timed_steps=10,
                    repeats=1)


@pytest.fixture(scope="module")
def bdir(request):
    env = os.environ.get("HAPGEN_BUILD_DIR")
    path = Path(env) if env else request.getfixturevalue("build_dir")
    ir.build(path, log=lambda *a: None)
    return path


@pytest.fixture(scope="module")
def small(bdir):
    """One dumbbell mode (free flight) and the plant, serially in this process."""
    return ir.collect(SMALL, ["dumbbell/free", ir.PLANT], bdir, workers=0,
                      log=lambda *a: None)


def fitted_order(rows, system, integrator):
    """Least-squares slope of log err on log h over the steps whose error is clear of
    the reference (not flagged) and of round-off (> 1e-10), and below 1e-2."""
    pts = [(r["h"], r["err"]) for r in rows if r["system"] == system
           and r["integrator"] == integrator and r["status"] == "ok"
           and not r["at_ref_floor"] and 1e-10 < r["err"] < 1e-2]
    assert len(pts) >= 2, (system, integrator, pts)
    h, e = np.log(np.array(pts)).T
    return float(np.polyfit(h, e, 1)[0])


@pytest.mark.parametrize("system", ["dumbbell/free", ir.PLANT])
def test_observed_orders(small, system):
    for integ in ir.integrators_of(system):
        p = fitted_order(small["rows"], system, integ)
        assert abs(p - EXPECTED_ORDER[integ]) <= 0.4, (system, integ, p)


def test_references_converged(small):
    for r in small["references"]:
        assert r["converged"] and r["diff"] <= SMALL.ref_tol, r


def _window(trace, t1):
    return max(d for t, d in trace if t <= t1 * (1 + 1e-9))


def test_semi_implicit_euler_energy_bounded_explicit_euler_drifts(bdir):
    """The conservative plant (no friction, no torque), h = 2 ms: semi-implicit Euler's
    energy error over [0, 2T] is about that over [0, T]; explicit Euler's doubles."""
    T, h = 4.0, 2e-3
    ratio = {}
    for integ in ("semi_implicit_euler", "euler"):
        r = ir.plant_run(integ, h, 2 * T, samples=400, build_dir=bdir, trace=True)
        assert r["status"] == "ok"
        ratio[integ] = _window(r["trace"], 2 * T) / _window(r["trace"], T)
    assert ratio["semi_implicit_euler"] < 1.5, ratio
    assert ratio["euler"] > 1.8, ratio


def test_implicit_midpoint_conserves_energy_better(bdir):
    """16 s of the free-swinging arm at equal steps: the symplectic implicit midpoint's
    energy error is below explicit midpoint's and explicit Euler's (over short runs the
    explicit midpoint's O(h^2) error can be the smaller; it is its drift that loses)."""
    for h in (5e-2, 2e-2, 1e-2):
        e = {}
        for integ in ("implicit_midpoint", "midpoint", "euler"):
            r = ir.plant_run(integ, h, 16.0, samples=200, build_dir=bdir)
            assert r["status"] == "ok", (integ, h, r["status"])
            e[integ] = r["energy_drift"]
        assert e["implicit_midpoint"] < e["midpoint"] < e["euler"], (h, e)


def test_implicit_midpoint_iterations(small):
    rows = [r for r in small["rows"] if r["integrator"] == "implicit_midpoint"]
    for r in rows:
        assert 1 <= r["iterations_mean"] <= r["iterations_max"] <= ir.IMID_MAX_ITER, r
        assert r["rhs_per_s"] == pytest.approx(r["iterations_mean"] / r["h"])
    # fewer iterations at smaller steps (the fixed point contracts by ~ h L / 2)
    by_h = sorted(rows, key=lambda r: r["h"])
    assert by_h[0]["iterations_mean"] < by_h[-1]["iterations_mean"]


@pytest.mark.parametrize("system,T", [(ir.PLANT, 1.0), ("dumbbell/sliding_w1", 0.5)])
def test_rk4_has_the_larger_stable_step(bdir, system, T):
    st = {i: ir.stability(system, i, T, SMALL, bdir) for i in ("euler", "rk4")}
    assert st["euler"]["h_stable"] is not None and st["euler"]["h_unstable"] is not None, st
    assert st["rk4"]["h_stable"] > st["euler"]["h_unstable"], st


def test_costs_count_evaluations(small):
    for r in small["rows"]:
        kind = ir.kind_of(r["system"])
        if r["integrator"] != "implicit_midpoint":
            assert r["rhs_per_s"] == pytest.approx(ir.RHS_PER_STEP[kind][r["integrator"]]
                                                   / r["h"])
        if kind == "plant":
            fd = r["c_calls"]["forward_dynamics"]
            if r["integrator"] == "implicit_midpoint":
                # one qd = H^-1 p per fixed-point iteration, with Hdot and C qd + g
                assert fd == r["c_calls"]["inertia_dot"] == r["c_calls"]["inverse_dynamics"]
            else:
                assert fd == pytest.approx(r["rhs_per_s"])


# -- the quick report ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def quick(bdir, tmp_path_factory):
    out = tmp_path_factory.mktemp("integrators")
    path = ir.write_report(out, build_dir=bdir, quick=True, log=lambda *a: None)
    data = json.loads((out / "integrators.json").read_text())
    with open(out / "integrators.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return path, data, rows


def test_quick_report_files(quick):
    path, data, _ = quick
    out = path.parent
    assert path.name == "integrators.md"
    for name, _ in ir.PLOTS.values():
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = path.read_text()
    assert "## Summary" in md and "## References" in md
    for s in ir.SYSTEMS:
        assert f"## {s}\n" in md
    assert data["meta"]["quick"] and data["meta"]["result_fields"] == ir.RESULT_FIELDS
    assert all(r["converged"] for r in data["references"])


def test_quick_csv_and_json_hold_the_same_rows(quick):
    _, data, rows = quick
    expected = sum(len(ir.integrators_of(s)) for s in ir.SYSTEMS) * len(ir.QUICK.steps)
    assert len(rows) == len(data["rows"]) == expected
    keys = {(r["system"], r["integrator"], r["h"]) for r in data["rows"]}
    assert len(keys) == expected
    for c, j in zip(rows, data["rows"]):
        assert list(c) == ir.FIELDS
        for k in ir.FIELDS:
            if j[k] is None:
                assert c[k] == "", k
            elif isinstance(j[k], bool):
                assert c[k] == str(j[k]), k
            elif isinstance(j[k], float):
                assert float(c[k]) == j[k], k
            elif isinstance(j[k], dict):
                assert json.loads(c[k]) == j[k], k
            else:
                assert c[k] == str(j[k]), k
    n_sum = sum(len(ir.integrators_of(s)) for s in ir.SYSTEMS)
    assert len(data["summary"]) == len(data["stability"]) == n_sum


def test_quick_results_do_not_depend_on_where_they_ran(quick, bdir):
    """Rows computed by the worker processes equal the same tasks run here, bit for bit
    (timing fields excepted)."""
    _, data, _ = quick
    by_key = {(r["system"], r["integrator"], r["h"]): r for r in data["rows"]}
    common = {"settings": asdict(ir.QUICK), "build_dir": str(Path(bdir).resolve())}
    for system, integ, h in (("dumbbell/rolling_w1", "rk4", 1e-3),
                             ("dumbbell/sliding_both", "semi_implicit_euler", 5e-3),
                             (ir.PLANT, "implicit_midpoint", 2e-3)):
        res = ir.run_task({**common, "kind": "run", "system": system, "integrator": integ,
                           "h": h})["result"]
        row = by_key[(system, integ, h)]
        for k in ("steps", "status", "energy_drift", "energy_drift_half", "max_T", "gap",
                  "vel_residual", "rhs_per_s", "iterations_mean", "iterations_max",
                  "c_calls"):
            v = res[k]
            if isinstance(v, float) and math.isnan(v):
                v = None
            assert row[k] == v, (system, integ, h, k, row[k], v)
