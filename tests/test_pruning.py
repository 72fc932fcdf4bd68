"""Model reduction (hapgen.derivations.reduction, and the study
hapgen.runtime.studies.pruning*): the interval bounds of sin and cos are correct, the exact
expansion is the spec's function, pruning keeps |pruned - full| <= tol over the workspace
box (and fewer terms for a larger tol), the pruned spec goes through the generator and the C compiler,
and check_trajectory reports the error along a trajectory.

Outside the box the bound is not claimed: check_trajectory counts such samples and reports
their error apart, without judging it (test_outside_the_box_is_reported_not_judged).
No timing assertions.  The C is compiled into a temporary directory named hD_pruning_*."""
import math
import shutil
import tempfile

import numpy as np
import pytest

from hapgen.codegen import handle
from hapgen.derivations import joint_workspace, reduction, trig_bounds, trig_polynomials
from hapgen.runtime.studies import pruning, pruning_build, pruning_check
from hapgen.codegen.evaluate import SympyEvaluator
from hapgen.derivations.spec import ModelSpec

FUNCTIONS = reduction.FUNCTIONS
TOLS = (1e-2, 1e-4)


# -- interval bounds --------------------------------------------------------------------

def _intervals(rng, n):
    out = [(0.0, 0.0), (-0.1, 0.1), (1.5, 1.6), (math.pi / 2, math.pi / 2), (-7.0, 7.0),
           (3.0, 3.3), (-math.pi, 0.0), (2.0, 2.0 + 2 * math.pi - 1e-9)]
    for _ in range(n):
        lo = rng.uniform(-8.0, 8.0)
        out.append((lo, lo + rng.choice([1e-6, 0.01, 0.3, 1.0, 3.0, 6.0]) * rng.uniform()))
    return out


def test_sin_cos_interval_ranges_against_dense_sampling():
    rng = np.random.default_rng(3)
    for lo, hi in _intervals(rng, 300):
        t = np.linspace(lo, hi, 20001)
        for fn, rng_fn in ((np.sin, trig_bounds.sin_range), (np.cos, trig_bounds.cos_range)):
            mn, mx = rng_fn(lo, hi)
            v = fn(t)
            assert mn <= v.min() + 1e-15 and v.max() <= mx + 1e-15, (fn, lo, hi)
            # tight: within the sampling resolution of the true extremes
            h = (hi - lo) / 20000
            assert mx - v.max() <= h * h + 2e-15 and v.min() - mn <= h * h + 2e-15
        assert trig_bounds.sin_abs_max(lo, hi) >= np.abs(np.sin(t)).max()
        assert trig_bounds.cos_abs_max(lo, hi) >= np.abs(np.cos(t)).max()


def test_trig_monomial_max_against_dense_sampling():
    rng = np.random.default_rng(4)
    for lo, hi in _intervals(rng, 120):
        t = np.linspace(lo, hi, 20001)
        s, c = np.abs(np.sin(t)), np.abs(np.cos(t))
        h = (hi - lo) / 20000
        for a in range(5):
            for b in range(5):
                bound = trig_bounds.trig_monomial_max(a, b, lo, hi)
                v = (s ** a * c ** b).max()
                assert v <= bound * (1 + 1e-14), (a, b, lo, hi)
                assert bound - v <= 4 * (a + b) * h * h + 2e-12, (a, b, lo, hi, bound, v)
                # never looser than the product of the separate bounds
                assert bound <= trig_bounds.sin_abs_max(lo, hi) ** a * \
                    trig_bounds.cos_abs_max(lo, hi) ** b * (1 + 1e-11)


# -- the model --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def spec():
    return handle.spec("puma560")


@pytest.fixture(scope="module")
def full(spec):
    """The full spec's three functions on sympy -> numpy (independent of this module)."""
    sub = ModelSpec(spec.name, spec.doc, spec.source, spec.params,
                    [spec.function(f) for f in FUNCTIONS])
    return SympyEvaluator(sub)


@pytest.fixture(scope="module")
def workspace():
    return pruning.scene_workspace()               # torus scene: q0 +- 0.6 rad, |qd| <= 1


@pytest.fixture(scope="module")
def basis(workspace):
    return trig_polynomials.Basis.make("angles", workspace)


@pytest.fixture(scope="module")
def expanded(spec, basis):
    return reduction.expand_model(spec, FUNCTIONS, basis)


@pytest.fixture(scope="module")
def points(workspace):
    rng = np.random.default_rng(11)
    q, qd = workspace.sample(150, rng)
    qc, qdc = workspace.corners(with_qd=True)
    pick = rng.choice(len(qc), 60, replace=False)      # some of the 4096 corners
    return np.vstack([q, qc[pick]]), np.vstack([qd, qdc[pick]])


@pytest.fixture(scope="module")
def full_values(full, points):
    q, qd = points
    out = {}
    for fn in FUNCTIONS:
        ins = (lambda k: [q[k], qd[k]]) if fn == "coriolis_vector" else (lambda k: [q[k]])
        out[fn] = np.array([full.call(fn, *ins(k))[0].reshape(-1) for k in range(len(q))])
    return out


@pytest.fixture(scope="module")
def build_dir():
    d = tempfile.mkdtemp(prefix="hD_pruning_")
    yield d
    shutil.rmtree(d, ignore_errors=True)


def test_workspace_from_scene_is_clipped_to_joint_limits():
    cfg = {"robot.q0": [0.0, 0.5, 0.45, 0.0, 1.5, 0.0],
           "robot.joint_lower": [-2.79, -3.93, -0.79, -1.92, -1.75, -4.64],
           "robot.joint_upper": [2.79, 0.79, 3.93, 2.97, 1.75, 4.64]}
    ws = joint_workspace.Workspace.from_scene(cfg, half_width=0.6, qd_max=2.0)
    assert ws.hi[1] == pytest.approx(0.79) and ws.lo[1] == pytest.approx(-0.1)
    assert ws.hi[4] == pytest.approx(1.75) and ws.lo[4] == pytest.approx(0.9)
    assert ws.qd_max == (2.0,) * 6


def test_christoffel_of_the_expanded_H_is_the_spec_coriolis_vector(expanded, basis):
    """Two routes to C qd, exactly (rational coefficients): the spec's own graph, and the
    Christoffel symbols of the expanded H."""
    assert reduction.christoffel_vector(expanded["inertia"][0], basis) == \
        expanded["coriolis_vector"][0]


def test_exact_expansion_is_the_full_model(expanded, basis, points, full_values):
    q, qd = points
    for fn in FUNCTIONS:
        polys = [trig_polynomials.float_poly(p) for p in expanded[fn][0]]
        y = trig_polynomials.eval_polys(polys, basis, q, qd)
        ref = full_values[fn]
        assert np.abs(y - ref).max() <= 1e-12 * max(np.abs(ref).max(), 1.0), fn


def test_raw_and_centred_bases_expand_to_the_same_function(spec, workspace, points,
                                                           full_values):
    q, qd = points
    for kind in ("raw", "centred"):
        b = trig_polynomials.Basis.make(kind, workspace)
        polys = [trig_polynomials.float_poly(p)
                 for p in reduction.expand_function(spec, "gravity", b)]
        ref = full_values["gravity"]
        assert np.abs(trig_polynomials.eval_polys(polys, b, q) - ref).max() <= 1e-12 * \
            np.abs(ref).max(), kind


@pytest.fixture(scope="module")
def pruned(spec, workspace, basis, expanded):
    return {tol: reduction.prune(spec, workspace, tol, FUNCTIONS, basis, expanded=expanded)
            for tol in (0.0, 1e-6) + TOLS + (1e-1,)}


def test_tol_zero_in_C_reproduces_the_full_model(pruned, build_dir, points, full_values):
    pm = pruned[0.0]
    for fn in FUNCTIONS:
        assert pm.functions[fn].n_kept == pm.functions[fn].n_terms
    ev, ops, _, _ = pruning_build.build_pruned(pm, build_dir)
    assert set(ops) == set(FUNCTIONS) and all(n > 0 for n in ops.values())
    runner = pruning_build.Runner(build_dir)
    q, qd = points
    for fn in FUNCTIONS:
        y = runner.evaluate(ev, fn, q, qd if fn == "coriolis_vector" else None)
        ref = full_values[fn]
        assert np.abs(y - ref).max() <= 1e-12 * max(np.abs(ref).max(), 1.0), fn
    # the ctypes evaluator of hapgen.codegen.evaluate agrees with the batch runner
    h, = ev.call("inertia", q[0])
    assert np.array_equal(h.reshape(-1), runner.evaluate(ev, "inertia", q[:1])[0])


def test_pruned_spec_keeps_names_and_io(spec, pruned):
    ps = pruned[1e-2].spec()
    assert ps.name == reduction.PRUNED_NAME
    for fn in FUNCTIONS:
        a, b = ps.function(fn), spec.function(fn)
        assert [(x.name, x.shape, x.unit) for x in a.inputs] == \
            [(x.name, x.shape, x.unit) for x in b.inputs]
        assert [(o.name, o.shape, o.unit) for o in a.outputs] == \
            [(o.name, o.shape, o.unit) for o in b.outputs]
    assert "DEFAULT parameters" in ps.doc


@pytest.mark.parametrize("tol", TOLS)
def test_measured_error_within_tol_over_the_box(tol, pruned, basis, points, full_values,
                                                build_dir):
    pm = pruned[tol]
    q, qd = points
    for fn in FUNCTIONS:
        pf = pm.functions[fn]
        assert pf.bound <= tol
        err = np.abs(pm.evaluate(fn, q, qd) - full_values[fn]).max()
        assert err <= pf.bound + 1e-12, (fn, err, pf.bound)
    # the emitted C, through the generator, holds it too
    ev, _, _, _ = pruning_build.build_pruned(pm, build_dir)
    runner = pruning_build.Runner(build_dir)
    for fn in FUNCTIONS:
        y = runner.evaluate(ev, fn, q, qd if fn == "coriolis_vector" else None)
        assert np.abs(y - full_values[fn]).max() <= tol, fn


def test_terms_kept_decrease_with_tol(pruned):
    tols = sorted(pruned)
    for fn in FUNCTIONS:
        kept = [pruned[t].functions[fn].n_kept for t in tols]
        assert all(a >= b for a, b in zip(kept, kept[1:])), (fn, kept)
    total = [sum(pruned[t].functions[fn].n_kept for fn in FUNCTIONS) for t in TOLS]
    assert total[0] < total[1]                           # 1e-2 keeps fewer than 1e-4


def test_relative_tolerance_uses_the_sampled_output_max(spec, workspace, basis, expanded):
    pm = reduction.prune(spec, workspace, 1e-3, ["inertia"], basis, relative=True,
                       expanded=expanded)
    scale = pm.scales["inertia"]
    assert 1.0 < scale < 10.0                  # H's largest entry over the box, kg m^2
    assert pm.functions["inertia"].tol == pytest.approx(1e-3 * scale)


def _synthetic(workspace, n=120, inside=True):
    t = np.linspace(0.0, 2.0, n)[:, None]
    lo, hi = np.array(workspace.lo), np.array(workspace.hi)
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    amp = 0.9 if inside else 1.5
    w = np.arange(1, 7)[None, :] * 0.7
    q = mid + amp * half * np.sin(w * t)
    qd = amp * half * w * np.cos(w * t)
    qd = np.clip(qd, -0.95 * np.array(workspace.qd_max), 0.95 * np.array(workspace.qd_max))
    return q, qd


def test_check_trajectory_on_a_synthetic_run(pruned, full, workspace, build_dir):
    q, qd = _synthetic(workspace)
    pm = pruned[1e-2]
    res = pruning_check.check_trajectory(pm, full, q, qd, 1e-2)
    assert res["n_points"] == len(q) and res["n_outside"] == 0 and res["ok"]
    for fn in FUNCTIONS:
        r = res["functions"][fn]
        assert 0 <= r["max_abs_error"] <= 1e-2 and r["ok"]
    # the compiled pruned model against the full one, per function tolerance from the model
    ev, _, _, _ = pruning_build.build_pruned(pm, build_dir)
    res_c = pruning_check.check_trajectory(ev, pm, q[:20], qd[:20], 1e-12)
    assert res_c["ok"]                          # the C is the PrunedModel to round-off
    assert pruning_check.check_trajectory(pm, full, q, qd)["ok"]          # tol from the model


def test_outside_the_box_is_reported_not_judged(pruned, full, workspace):
    q, qd = _synthetic(workspace, inside=False)
    pm = pruned[1e-1]
    res = pruning_check.check_trajectory(pm, full, q, qd)
    n_out = int((~workspace.contains(q, qd)).sum())
    assert 0 < n_out < len(q) and res["n_outside"] == n_out
    for fn in FUNCTIONS:
        r = res["functions"][fn]
        assert r["max_abs_error_outside"] is not None
        assert r["max_abs_error"] <= r["tol"]             # inside: claimed and met


def test_load_log_reads_servo_columns(tmp_path, workspace):
    q, qd = _synthetic(workspace, n=5)
    head = ["t[s]"] + [f"q{i}[rad]" for i in range(1, 7)] + \
        [f"qd{i}[rad/s]" for i in range(1, 7)] + ["tau1[N m]"]
    rows = np.hstack([np.arange(5)[:, None] * 1e-3, q, qd, np.zeros((5, 1))])
    path = tmp_path / "servo.csv"
    path.write_text(",".join(head) + "\n" + "\n".join(",".join(f"{v:.17g}" for v in r)
                                                      for r in rows) + "\n")
    t, q2, qd2 = pruning_check.load_log(path)
    assert np.array_equal(q2, q) and np.array_equal(qd2, qd) and len(t) == 5
    path.write_text("t[s],q1[rad]\n0,0\n")
    with pytest.raises(ValueError, match="qd1"):
        pruning_check.load_log(path)


def test_command_line_workspace_and_markdown(pruned, full, workspace):
    import argparse
    ap = pruning.add_arguments(argparse.ArgumentParser())
    box = [v for i in range(6) for v in (-0.1 * (i + 1), 0.2 * (i + 1))]
    args = ap.parse_args(["--box", *map(str, box), "--qd-max", "0.5", "--tol", "1e-3",
                          "--tol", "0"])
    ws = pruning.workspace_from_args(args)
    assert ws.lo[2] == pytest.approx(-0.3) and ws.hi[5] == pytest.approx(1.2)
    assert ws.qd_max == (0.5,) * 6 and args.tol == [1e-3, 0.0]
    assert pruning.workspace_from_args(ap.parse_args([])) == workspace
    q, qd = _synthetic(workspace, n=10)
    text = pruning_check.trajectory_markdown(
        pruning_check.check_trajectory(pruned[1e-1], full, q, qd))
    assert "| inertia |" in text and "| coriolis_vector |" in text
