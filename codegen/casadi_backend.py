"""CasADi backend: the spec's functions as ``casadi.Function`` objects.

Each function ``<model>_<f>`` becomes a CasADi Function named ``<model>_<f>_ca``
with inputs ``(<inputs...>, p)`` where ``p`` is the parameter vector in spec
order, and outputs the spec's outputs as dense matrices of their spec shapes
(CasADi stores them column-major).  Functions with guards get one extra output,
``guard``: the guard expressions, all of which must be > 0 for the outputs to
be meaningful (CasADi functions have no status code).

The functions are saved with ``Function.save`` (read back by
``casadi.Function.load``) and passed through CasADi's own C code generator, so
that our C and CasADi's C can be compared call for call.
"""
from __future__ import annotations

import casadi as ca
import sympy as sp

from hapgen.derivations.spec import FunctionSpec, ModelSpec

_UNARY = {
    sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan, sp.exp: ca.exp, sp.log: ca.log,
    sp.asin: ca.asin, sp.acos: ca.acos, sp.atan: ca.atan, sp.Abs: ca.fabs,
    sp.sinh: ca.sinh, sp.cosh: ca.cosh, sp.tanh: ca.tanh, sp.sign: ca.sign,
}


class SympyToCasadi:
    """Translate sympy expressions to CasADi SX, sharing repeated subtrees."""

    def __init__(self, symbols: dict):
        self.memo = dict(symbols)

    def __call__(self, expr):
        expr = sp.sympify(expr)
        hit = self.memo.get(expr)
        if hit is not None:
            return hit
        out = self._translate(expr)
        self.memo[expr] = out
        return out

    def _translate(self, e):
        if e.is_Symbol:
            raise KeyError(f"symbol {e} is neither a parameter nor an input")
        if e.is_Integer or e.is_Rational or e.is_Float:
            return ca.SX(float(e))
        if e is sp.pi:
            return ca.SX(float(sp.pi))
        if e.is_Add:
            terms = [self(a) for a in e.args]
            acc = terms[0]
            for t in terms[1:]:
                acc = acc + t
            return acc
        if e.is_Mul:
            factors = [self(a) for a in e.args]
            acc = factors[0]
            for f in factors[1:]:
                acc = acc * f
            return acc
        if e.is_Pow:
            base, exp = e.args
            b = self(base)
            if exp == sp.Rational(1, 2):
                return ca.sqrt(b)
            if exp == -sp.Rational(1, 2):
                return 1 / ca.sqrt(b)
            if exp.is_Integer:
                n = int(exp)
                if n == -1:
                    return 1 / b
                if n == 2:
                    return b * b
                return ca.constpow(b, n)
            return ca.power(b, self(exp))
        if isinstance(e, (sp.Max, sp.Min)):
            fn = ca.fmax if isinstance(e, sp.Max) else ca.fmin
            args = [self(a) for a in e.args]
            acc = args[0]
            for a in args[1:]:
                acc = fn(acc, a)
            return acc
        if isinstance(e, sp.atan2):
            return ca.atan2(self(e.args[0]), self(e.args[1]))
        for fn, cafn in _UNARY.items():
            if isinstance(e, fn):
                return cafn(self(e.args[0]))
        raise NotImplementedError(f"no CasADi translation for {type(e).__name__}: {e}")


def _dense(exprs, shape, translate):
    rows = shape[0]
    cols = shape[1] if len(shape) > 1 else 1
    m = ca.SX.zeros(rows, cols)
    for k, e in enumerate(exprs):  # spec order is row-major
        m[k // cols, k % cols] = translate(e)
    return ca.densify(m)


def function_name(spec: ModelSpec, f: FunctionSpec) -> str:
    return f"{spec.name}_{f.name}_ca"


def build_function(spec: ModelSpec, f: FunctionSpec) -> ca.Function:
    p = ca.SX.sym("p", len(spec.params))
    symbols = {par.symbol: p[i] for i, par in enumerate(spec.params)}
    args = []
    for a in f.inputs:
        x = ca.SX.sym(a.name, a.size)
        args.append(x)
        for i, s in enumerate(a.symbols):
            symbols[s] = x[i]
    tr = SympyToCasadi(symbols)
    for name, e in f.locals:          # in order: each may use the ones before
        tr.memo[name] = tr(e)
    outs = [_dense(o.exprs, o.shape, tr) for o in f.outputs]
    names_out = [o.name for o in f.outputs]
    if f.guards:
        outs.append(ca.vertcat(*[tr(g.expr) for g in f.guards]))
        names_out.append("guard")
    return ca.Function(function_name(spec, f), args + [p], outs,
                       [a.name for a in f.inputs] + ["p"], names_out)


def build_functions(spec: ModelSpec) -> list[ca.Function]:
    return [build_function(spec, f) for f in spec.functions]


def generate_c(functions: list[ca.Function], basename: str, directory: str) -> None:
    """CasADi's own C code generation of all functions into <basename>.c/.h."""
    cg = ca.CodeGenerator(f"{basename}.c", {"with_header": True})
    for fn in functions:
        cg.add(fn)
    cg.generate(directory.rstrip("/") + "/")
