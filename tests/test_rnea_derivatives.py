"""The analytical RNEA partials (derivations/rnea_derivatives.py, what is emitted) equal
forward-mode differentiation of the Newton-Euler graph (dynamics_derivatives.
forward_mode_partials, the reference builder) exactly: both are polynomials in the cosines
and sines of the joint angles, the rates, accelerations, the flange wrench and the
parameters, evaluated in rational arithmetic at random rational points of the unit circles
(Schwartz-Zippel, as derivations/recursive_identities.py does for the recursive forms).
Pinocchio's derivatives and central differences of the generated code are compared in
test_urdf.py."""
import random
from fractions import Fraction
from types import SimpleNamespace

import pytest
import sympy as sp

from hapgen.derivations import dh_recursive as rec
from hapgen.derivations import dh_robot, dynamics_derivatives, puma560, rnea_derivatives
from hapgen.derivations import urdf_model, urdf_robot
from hapgen.derivations.graph import Graph
from hapgen.derivations.recursive_identities import ExactEvaluator

import urdf_text

POINTS = 3


def _urdf_chain(name, folded, tmp_path):
    if name == "mixed":
        path = tmp_path / "mixed.urdf"
        path.write_text(urdf_text.mixed_chain())
        uc = urdf_robot.load(path, "tool")
    else:
        entry = urdf_model.registry()[name]
        uc = urdf_robot.load(entry["urdf"], entry["tip"])
    ps, values = urdf_model.numbers(uc, folded)
    return urdf_model.chain(uc, values), ps


def _puma_chain():
    robot = puma560.robot()
    return rec.chain(robot), None


def _exact(ch):
    """The chain with its Float numbers as the rationals they are: sympy rounds products
    of Floats as it builds, differently in the two derivations (a 1e-20 difference)."""
    def ex(m):
        m = sp.sympify(m)
        return m.xreplace({f: sp.Rational(float(f)) for f in m.atoms(sp.Float)})
    joints = [rec.Joint(ex(j.rot), ex(j.pos), ex(j.mass), ex(j.com), ex(j.inertia),
                        ex(j.armature), j.kind) for j in ch.joints]
    return rec.Chain(joints, ex(ch.flange_rot), ex(ch.flange_pos))


def _graph_outputs(builder, ch, syms):
    gr = Graph("w")
    dq, dqd = builder(rec.Builder(gr), ch, *syms)
    outs = list(dq) + list(dqd)
    fn = SimpleNamespace(locals=gr.needed(outs), outputs=[SimpleNamespace(exprs=outs)])
    return SimpleNamespace(function=lambda name: fn)


def _rational(rng, lo, hi, den=10**6):
    return Fraction(rng.randint(int(lo * den), int(hi * den)), den)


@pytest.mark.parametrize("model", ["ur5", "panda_folded", "mixed", "puma560"])
def test_analytical_partials_equal_forward_mode_exactly(model, tmp_path):
    if model == "puma560":
        ch, _ = _puma_chain()
    else:
        ch, _ = _urdf_chain(model.removesuffix("_folded"), model.endswith("_folded"), tmp_path)
    ch = _exact(ch)
    n = len(ch.joints)

    def vec(p, k):
        return [sp.Symbol(f"{p}_{i}", real=True) for i in range(k)]

    q, qd, qdd, f_r = vec("q", n), vec("qd", n), vec("qdd", n), vec("F", 6)
    g0 = sp.Symbol("g0", real=True)
    syms = (q, qd, qdd, g0, f_r)
    new = ExactEvaluator(_graph_outputs(rnea_derivatives.partials, ch, syms))
    ref = ExactEvaluator(_graph_outputs(dynamics_derivatives.forward_mode_partials, ch, syms))
    free = set()
    for ev in (new, ref):
        fn = ev.spec.function("")
        free |= {s for _, e in fn.locals for s in e.free_symbols}
    locals_ = {s for ev in (new, ref) for s, _ in ev.spec.function("").locals}
    params = sorted(free - locals_ - set(q) - set(qd) - set(qdd) - set(f_r) - {g0}, key=str)
    rng = random.Random(16)
    for _ in range(POINTS):
        values = {s: _rational(rng, -2, 2) for s in q + qd + qdd}   # q: prismatic
        values.update({s: _rational(rng, -20, 20) for s in f_r})
        values.update({s: _rational(rng, 0.01, 1) for s in params})   # masses, lengths, ...
        values[g0] = _rational(rng, 9, 10)
        trig = {}
        for qi in q:
            t = _rational(rng, -3, 3)
            trig[(sp.cos, qi)] = (1 - t * t) / (1 + t * t)
            trig[(sp.sin, qi)] = 2 * t / (1 + t * t)
        a, b = new.call("", values, trig), ref.call("", values, trig)
        if model == "mixed":
            # its placements (rpy, an axis (1, -1, 1)/sqrt 3) are orthogonal to round-off
            # only, which the two derivations use differently
            scale = max(abs(y) for y in b)
            assert max(abs(x - y) for x, y in zip(a, b)) <= Fraction(1, 10**13) * scale
        else:
            assert a == b, [(k, float(x), float(y)) for k, (x, y) in enumerate(zip(a, b))
                            if x != y][:3]
        assert any(x != 0 for x in a)


def _outputs(gr, outs):
    fn = SimpleNamespace(locals=gr.needed(outs), outputs=[SimpleNamespace(exprs=outs)])
    return ExactEvaluator(SimpleNamespace(function=lambda name: fn))


def _solve_exact(a, b):
    """x with a x = b, a square (lists of Fractions), by Gauss-Jordan elimination."""
    n = len(b)
    m = [list(row) + [b[i]] for i, row in enumerate(a)]
    for c in range(n):
        p = next(r for r in range(c, n) if m[r][c] != 0)
        m[c], m[p] = m[p], m[c]
        for r in range(n):
            if r != c and m[r][c] != 0:
                f = m[r][c] / m[c][c]
                m[r] = [x - f * y for x, y in zip(m[r], m[c])]
    return [m[i][n] / m[i][i] for i in range(n)]


@pytest.mark.parametrize("model", ["ur5", "panda_folded"])
def test_forward_derivatives_equal_minus_h_inverse_of_forward_mode_exactly(model, tmp_path):
    """dqdd/dq, dqdd/dqd and H^-1 as emitted (one LDL^T, the analytical partials at qdd = FD
    with the joint components of the wrenches taken from tau, 2n solves) against
    H, the Newton-Euler bias of dh_recursive and forward-mode partials at the exact
    rational FD solution: H dqdd/dq = -dtau/dq, H dqdd/dqd = -dtau/dqd, H H^-1 = I."""
    ch, _ = _urdf_chain(model.removesuffix("_folded"), model.endswith("_folded"), tmp_path)
    ch = _exact(ch)
    n = len(ch.joints)

    def vec(p, k):
        return [sp.Symbol(f"{p}_{i}", real=True) for i in range(k)]

    q, qd, qdd, tau, f_r = vec("q", n), vec("qd", n), vec("qdd", n), vec("tau", n), vec("F", 6)
    g0 = sp.Symbol("g0", real=True)
    gr = Graph("w")
    zero = [0] * n                                      # friction: not the point here
    _, _, fq, fqd, finv, _ = dynamics_derivatives.derivatives(
        gr, ch, q, qd, qdd, tau, f_r, sp.Matrix(zero), zero, g0)
    new = _outputs(gr, list(fq) + list(fqd) + list(finv))
    ref_gr = Graph("r")
    b = rec.Builder(ref_gr)
    h = rec.crba(b, ch, q)
    bias = rec.rnea(b, ch, q, qd, zero, g0, f_r)
    ref_h = _outputs(ref_gr, list(h) + [sp.sympify(x) for x in bias])
    pgr = Graph("p")
    dq, dqd = dynamics_derivatives.forward_mode_partials(rec.Builder(pgr), ch, q, qd, qdd, g0,
                                                         f_r)
    forward = _outputs(pgr, list(dq) + list(dqd))
    graphs = (gr, ref_gr, pgr)
    free = {s for g in graphs for _, e in g.locals for s in e.free_symbols}
    free -= {s for g in graphs for s, _ in g.locals}
    params = sorted(free - set(q + qd + qdd + tau + f_r) - {g0}, key=str)
    rng = random.Random(17)
    for _ in range(2):
        values = {s: _rational(rng, -2, 2) for s in q + qd}
        values.update({s: _rational(rng, 0.01, 1) for s in params})
        values.update({s: _rational(rng, -5, 5) for s in tau})
        values.update({s: _rational(rng, -20, 20) for s in f_r})
        values[g0] = _rational(rng, 9, 10)
        trig = {}
        for qi in q:
            t = _rational(rng, -3, 3)
            trig[(sp.cos, qi)] = (1 - t * t) / (1 + t * t)
            trig[(sp.sin, qi)] = 2 * t / (1 + t * t)
        out = new.call("", values, trig)
        got_q, got_qd, got_inv = (out[i * n * n:(i + 1) * n * n] for i in range(3))
        hb = ref_h.call("", values, trig)
        hm, bias_v = [hb[i * n:(i + 1) * n] for i in range(n)], hb[n * n:]
        acc = _solve_exact(hm, [values[t] - c for t, c in zip(tau, bias_v)])
        at_acc = {**values, **dict(zip(qdd, acc))}
        ref = forward.call("", at_acc, trig)
        ref_q, ref_qd = ref[:n * n], ref[n * n:]

        def times_h(m):                                # H m, m row-major n x n
            return [sum(hm[i][j] * m[j * n + k] for j in range(n))
                    for i in range(n) for k in range(n)]

        assert times_h(got_q) == [-x for x in ref_q]
        assert times_h(got_qd) == [-x for x in ref_qd]
        assert times_h(got_inv) == [Fraction(int(i == k)) for i in range(n) for k in range(n)]
        assert any(x != 0 for x in got_q) and any(x != 0 for x in got_qd)
