"""The recursive dynamics (``dh_recursive``) equal the Lagrange model (the derivation of
record), exactly.

Both forms are polynomials (the forward dynamics a rational function) in the sines and
cosines of the joint angles, the joint rates, accelerations, torques, the flange wrench
and the parameters.  Two such functions that agree at a random point of the variety
c_i^2 + s_i^2 = 1 are equal there with probability 1 - deg/|S| for points drawn from a set
S (Schwartz-Zippel); here each coordinate is drawn from ~1e12 rationals, the cosines and
sines as rational points of the unit circle ((1 - t^2)/(1 + t^2), 2t/(1 + t^2)), and the
two graphs are evaluated in exact rational arithmetic (fractions.Fraction): no round-off,
no tolerance.  A sympy ``simplify`` of the difference proves the same for a planar arm,
where it finishes in seconds (on the PUMA it does not).
"""
from __future__ import annotations

import random
from fractions import Fraction

import sympy as sp

FUNCTIONS = ("inertia", "coriolis", "coriolis_vector", "inertia_dot", "gravity",
             "inverse_dynamics", "forward_dynamics", "jacobian_dot_qd")


class ExactEvaluator:
    """A spec's functions in Fraction arithmetic, with cos(q_i) and sin(q_i) taken from the
    point rather than computed.  tanh (the friction step, which enters both forms through
    the same friction term) is replaced by the rational odd function x / (1 + |x|) of its
    argument's value: the identity holds for any function there, and CSE may have
    rewritten the argument differently in the two forms."""

    def __init__(self, spec):
        self.spec = spec

    def call(self, function: str, values: dict, trig: dict) -> list[Fraction]:
        f = self.spec.function(function)
        env = dict(values)
        memo: dict = {}

        def ev(e):
            if e in memo:
                return memo[e]
            if e.is_Symbol:
                r = env[e]
            elif e.is_Integer or e.is_Rational:
                r = Fraction(int(e.p), int(e.q))
            elif e.is_Float:
                r = Fraction(float(e))
            elif e.is_Add:
                r = sum((ev(a) for a in e.args), Fraction(0))
            elif e.is_Mul:
                r = Fraction(1)
                for a in e.args:
                    r *= ev(a)
            elif e.is_Pow and e.exp.is_Integer:
                r = ev(e.base) ** int(e.exp)
            elif isinstance(e, (sp.cos, sp.sin)):
                r = trig[(type(e), e.args[0])]
            elif isinstance(e, sp.tanh):
                x = ev(e.args[0])
                r = x / (1 + abs(x))
            elif isinstance(e, sp.Max):
                r = max(ev(a) for a in e.args)
            elif isinstance(e, sp.Min):
                r = min(ev(a) for a in e.args)
            elif isinstance(e, sp.Abs):
                r = abs(ev(e.args[0]))
            else:
                raise TypeError(f"exact evaluation of {type(e).__name__} is not supported")
            memo[e] = r
            return r

        for name, e in f.locals:
            env[name] = ev(e)
        return [ev(e) for o in f.outputs for e in o.exprs]


def _rational(rng, lo, hi, den=10**6):
    return Fraction(rng.randint(int(lo * den), int(hi * den)), den)


def random_point(spec, rng: random.Random):
    """Inputs, parameters (the robot's values perturbed by up to 50 %, so that no identity
    rests on the particular numbers) and the trig of each joint angle."""
    values, trig = {}, {}
    for f in spec.functions:
        for a in f.inputs:
            for s in a.symbols:
                if s not in values:
                    values[s] = _rational(rng, -3, 3)
    for p in spec.params:
        values[p.symbol] = Fraction(p.default) * _rational(rng, 0.5, 1.5)
    qs = [s for s in values if s.name.startswith("q_")]
    for q in qs:
        t = _rational(rng, -2, 2)
        trig[(sp.cos, q)] = (1 - t * t) / (1 + t * t)
        trig[(sp.sin, q)] = 2 * t / (1 + t * t)
    return values, trig


def compare(recursive, lagrange, points: int = 2, seed: int = 12,
            functions=FUNCTIONS) -> dict[str, int]:
    """{function: number of outputs that differ} over ``points`` exact random points
    (0 everywhere: the forms are equal)."""
    if [p.name for p in recursive.params] != [p.name for p in lagrange.params]:
        raise ValueError("the two specs must have the same parameters")
    rng = random.Random(seed)
    er, el = ExactEvaluator(recursive), ExactEvaluator(lagrange)
    out = {f: 0 for f in functions}
    for _ in range(points):
        values, trig = random_point(lagrange, rng)
        for fn in functions:
            a, b = er.call(fn, values, trig), el.call(fn, values, trig)
            out[fn] += sum(x != y for x, y in zip(a, b))
    return out


def planar_symbolic() -> dict[str, sp.Expr]:
    """A planar 2R arm (full inertias, armature, friction, a flange wrench): the recursive
    and Lagrange forms subtracted and simplified by sympy, per function."""
    from hapgen.derivations import dh_robot
    arm = dh_robot.DHRobot(
        name="planar2", convention="standard", alpha=(0.0, 0.0), a=(0.4, 0.3), d=(0.0, 0.1),
        offset=(0.0, 0.0), mass=(2.0, 1.0), com=((-0.2, 0.01, 0.02), (-0.15, 0.02, 0.01)),
        inertia=((0.01, 0.02, 0.03, 0.001, 0.002, 0.003),
                 (0.005, 0.01, 0.015, 0.001, 0.002, 0.003)),
        armature=(0.1, 0.2), viscous_pos=(1.0, 1.0), viscous_neg=(1.0, 1.0),
        coulomb_pos=(1.0, 1.0), coulomb_neg=(-1.0, -1.0))
    rec = dh_robot.robot_spec(arm, "planar2", "", "", form="recursive")
    lag = dh_robot.robot_spec(arm, "planar2", "", "", form="lagrange")
    q = [sp.Symbol(f"q_{i}", real=True) for i in range(2)]
    c = [sp.Symbol(f"c{i}", real=True) for i in range(2)]
    s_ = [sp.Symbol(f"s{i}", real=True) for i in range(2)]
    trig = {sp.cos(qi): ci for qi, ci in zip(q, c)} | {sp.sin(qi): si for qi, si in zip(q, s_)}
    circle = [si**2 + ci**2 - 1 for ci, si in zip(c, s_)]   # a Groebner basis (lex, s > c)
    out = {}
    for fn in ("inertia", "coriolis_vector", "gravity", "inverse_dynamics", "inertia_dot",
               "jacobian_dot_qd"):
        a, b = (_inline(s.function(fn)) for s in (rec, lag))
        rem = []
        for x, y in zip(a, b):
            d = sp.expand((x - y).xreplace(trig))
            rem.append(0 if d == 0 else sp.reduced(d, circle, *s_, *c, order="lex")[1])
        out[fn] = sp.Matrix(rem)      # the remainder modulo c^2 + s^2 = 1: zero iff equal
    return out


def _inline(f):
    subs = {}
    for name, e in f.locals:
        subs[name] = e.xreplace(subs)
    return [e.xreplace(subs) for o in f.outputs for e in o.exprs]


def results(points: int = 2):
    """``identities.Result`` rows for ``hapgen verify``."""
    from hapgen.derivations import puma560
    from hapgen.derivations.dh_robot import robot_spec
    from hapgen.derivations.identity_core import Result
    robot = puma560.robot()
    rec = robot_spec(robot, "puma560", "", "", form="recursive", forward=puma560.FORWARD)
    lag = robot_spec(robot, "puma560", "", "", form="lagrange")
    diff = compare(rec, lag, points)
    # residual: the number of outputs that differ (0: equal)
    rows = [Result(f"PUMA 560 {fn}: recursive = Lagrange", "(3.5)",
                   "exact rationals (Schwartz-Zippel)", points, float(diff[fn]), 0.0)
            for fn in FUNCTIONS]
    planar = planar_symbolic()
    rows += [Result(f"planar 2R {fn}: recursive = Lagrange", "(3.5)", "sympy (symbolic)", 0,
                    0.0 if m.is_zero_matrix else float("inf"), 0.0)
             for fn, m in planar.items()]
    return rows
