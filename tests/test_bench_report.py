"""The speed-against-error report (codegen/bench/report.py) on the torus, its 50-digit
reference against the project's evalf reference, and the numeric C RNEA against the
generated PUMA dynamics and the numpy RNEA of tests/reference_robot.py.

The build directory is $HAPGEN_BUILD_DIR if set (only the targets needed are built),
else the session's build/ (conftest)."""
import csv
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

import reference_robot as ref
from hapgen.codegen.bench import report as bench_report
from hapgen.codegen import handle
from hapgen.codegen.evaluate import DomainError, ReferenceEvaluator

POINTS = 4
TORUS_FUNCTIONS = 8
TORUS_BACKENDS = {"our C", "CasADi C", "CasADi VM", "numpy"}


@pytest.fixture(scope="module")
def bdir(request):
    env = os.environ.get("HAPGEN_BUILD_DIR")
    if env:
        bench_report.build(Path(env), ["torus", "puma560"])
        return Path(env)
    return request.getfixturevalue("build_dir")


@pytest.fixture(scope="module")
def report(bdir, tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    path = bench_report.write_report(out, models=["torus"], reps=20, points=POINTS,
                                     build_dir=bdir, seed=3, batch=32, batches=3,
                                     log=lambda *a: None)
    data = json.loads((out / "bench.json").read_text())
    with open(out / "bench.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return path, data, rows


def test_files_exist_and_link(report):
    path, data, _ = report
    out = path.parent
    assert path.name == "report.md"
    assert (out / "torus.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = path.read_text()
    assert "![torus: ns/call against worst relative error](torus.png)" in md
    assert "## Summary" in md
    for b in TORUS_BACKENDS:
        assert f"| torus | {b} | {TORUS_FUNCTIONS} |" in md
    assert data["meta"]["points"] == POINTS and data["meta"]["digits"] == 50


def test_csv_and_json_hold_the_same_rows(report):
    _, data, rows = report
    assert len(rows) == len(data["rows"]) == TORUS_FUNCTIONS * len(TORUS_BACKENDS)
    for c, j in zip(rows, data["rows"]):
        assert list(c) == bench_report.FIELDS
        for k in bench_report.FIELDS:
            if j[k] is None:
                assert c[k] == ""
            elif isinstance(j[k], float):
                assert float(c[k]) == j[k], k
            else:
                assert c[k] == str(j[k]), k


def test_every_row_has_a_speed_and_an_error(report):
    _, data, _ = report
    by_function = {}
    for r in data["rows"]:
        by_function.setdefault(r["function"], set()).add(r["backend"])
        assert 0 < r["ns_min"] <= r["ns_median"] <= r["ns_max"], r
        assert r["n_timed"] > 0
        assert r["worst_rel_err"] is not None and r["worst_rel_err"] >= 0, r
        assert r["err_points"] == POINTS and r["refused_points"] == 0
        if r["backend"] != "numpy":
            assert isinstance(r["ops"], int) and r["ops"] > 0
    assert len(by_function) == TORUS_FUNCTIONS
    assert all(b == TORUS_BACKENDS for b in by_function.values())


def test_every_backend_agrees_with_the_50_digit_reference(report):
    _, data, _ = report
    worst = {}
    for r in data["rows"]:
        worst[r["backend"]] = max(worst.get(r["backend"], 0.0), r["worst_rel_err"])
    assert worst["our C"] < 1e-12, worst
    assert max(worst.values()) < 1e-12, worst


def test_summary_is_the_rows_summarised(report):
    _, data, _ = report
    for s in data["summary"]:
        sel = [r for r in data["rows"] if r["backend"] == s["backend"]]
        assert s["functions"] == len(sel)
        assert s["worst_rel_err"] == max(r["worst_rel_err"] for r in sel)
        assert s["median_ns"] == pytest.approx(np.median([r["ns_median"] for r in sel]))
        if s["backend"] == "our C":
            assert s["geomean_ratio_vs_our_C"] == pytest.approx(1.0)


def test_rel_error_is_normwise_per_output():
    got = [np.array([1.0, 2.0 + 1e-6]), np.array([[0.0]])]
    expected = [np.array([1.0, 2.0]), np.array([[0.0]])]
    assert bench_report.rel_error(got, expected) == pytest.approx(5e-7)
    assert bench_report.rel_error([np.array([1e-20])], [np.array([0.0])]) > 1e200


def test_mpmath50_matches_the_evalf_reference():
    """Dyadic inputs and parameters, so that both references start from the same numbers
    (ReferenceEvaluator reads the decimal repr, Mpmath50 the binary value)."""
    spec = handle.spec("torus")
    fast, slow = bench_report.Mpmath50(spec), ReferenceEvaluator(spec, digits=50)
    params = {"L1": 0.25, "L2": 0.0625, "x_C": 0.125, "y_C": -0.0625, "z_C": 0.03125}
    rng = np.random.default_rng(11)
    for f in spec.functions:
        x = [np.round(rng.uniform(-1, 1, 2 if a.name == "theta" else 3) * 1024) / 2048
             for a in f.inputs]
        a, b = fast.call(f.name, *x, params=params), slow.call(f.name, *x, params=params)
        assert [v.shape for v in a] == [v.shape for v in b]
        assert bench_report.rel_error(a, b) <= 1e-15, f.name
    with pytest.raises(DomainError):          # on the torus axis: no unique nearest point
        fast.call("closest_point", [params["x_C"], 0.3, params["z_C"]], params=params)


@pytest.fixture(scope="module")
def rnea(tmp_path_factory):
    return bench_report.Rnea(bench_report.build_rnea(tmp_path_factory.mktemp("rnea")))


def _puma_reference():
    from hapgen.derivations import puma560
    r = puma560.robot()
    inertia = [[[i[0], i[3], i[5]], [i[3], i[1], i[4]], [i[5], i[4], i[2]]] for i in r.inertia]
    return ref.Robot(convention="standard", a=r.a, d=r.d, alpha=r.alpha, offset=r.offset,
                     mass=r.mass, com=r.com, inertia=np.array(inertia), armature=r.armature,
                     gravity=np.array([0.0, 0.0, -r.gravity]))


def test_c_rnea_agrees_with_the_generated_puma_dynamics(rnea, bdir):
    puma = handle.load("puma560", bdir, rebuild=False)
    robot = _puma_reference()
    rng = np.random.default_rng(17)
    worst = {}
    for _ in range(50):
        q, qd, qdd, F = (rng.uniform(-np.pi, np.pi, 6), rng.uniform(-2, 2, 6),
                         rng.uniform(-5, 5, 6), rng.uniform(-20, 20, 6))
        tau = rng.uniform(-20, 20, 6)
        for fn, args in (("inverse_dynamics", (q, qd, qdd, F)), ("inertia", (q,)),
                         ("gravity", (q,)), ("coriolis_vector", (q, qd)),
                         ("forward_dynamics", (q, qd, tau, F))):
            got, expected = rnea.call(fn, *args), puma.call(fn, *args)
            assert got[0].shape == expected[0].shape
            worst[fn] = max(worst.get(fn, 0.0), bench_report.rel_error(got, expected))
        # and the numpy RNEA (f_ext there is the wrench ON the flange, = -F_r)
        expected = ref.rnea(robot, q, qd, qdd, f_ext=-F) + puma.call("friction", qd)[0]
        worst["numpy RNEA"] = max(worst.get("numpy RNEA", 0.0), bench_report.rel_error(
            rnea.call("inverse_dynamics", q, qd, qdd, F), [expected]))
    assert max(worst.values()) <= 1e-10, worst


def test_c_rnea_bench_reports_every_batch(rnea):
    x = [np.full(6, 0.3), np.full(6, -0.2), np.full(6, 1.0), np.zeros(6)]
    ns = rnea.bench("inverse_dynamics", x, reps=10, batches=4)
    assert ns.shape == (4,) and np.all(np.isfinite(ns)) and np.all(ns > 0)
    with pytest.raises(TypeError):
        rnea.call("inverse_dynamics", x[0])


def test_main_writes_the_report(bdir, tmp_path, capsys):
    assert bench_report.main(["--out", str(tmp_path), "--model", "torus", "--reps", "10",
                              "--points", "2", "--build-dir", str(bdir)]) == 0
    assert "| torus | our C | 8 |" in capsys.readouterr().out
    rows = json.loads((tmp_path / "bench.json").read_text())["rows"]
    assert {r["err_points"] for r in rows} == {2}
    assert all(math.isfinite(r["worst_rel_err"]) for r in rows)
