"""A shared expression graph: named intermediate quantities (a spec's ``locals``) in
evaluation order, forward-mode derivatives through them, and an unrolled solve of a
symmetric positive definite system on them.

Derivations hand generated code a graph rather than one expanded tree per output: each
node is printed once, and derivatives and solves stay the size of the graph."""
from __future__ import annotations

import sympy as sp


class Graph:
    """Named intermediate quantities in evaluation order (the spec's ``locals``), with
    forward-mode derivatives: differentiating a CSE'd graph node by node keeps every
    expression small, where sympy's diff of the expanded trees of H would take minutes."""

    def __init__(self, prefix: str):
        self.prefix = prefix
        self.locals: list[tuple[sp.Symbol, sp.Expr]] = []
        self._d: dict[tuple[sp.Symbol, sp.Symbol], sp.Expr] = {}   # (local, var) -> d/dvar
        self._n = 0

    def _new(self, expr, tag=""):
        s = sp.Symbol(f"{self.prefix}{self._n}{tag}", real=True)
        self._n += 1
        self.locals.append((s, expr))
        return s

    def add(self, exprs):
        """CSE ``exprs`` into the graph; return them rewritten over its locals."""
        counter = iter(range(10**9))
        names = (sp.Symbol(f"{self.prefix}{self._n + next(counter)}", real=True) for _ in iter(int, 1))
        repl, reduced = sp.cse(list(exprs), symbols=names, order="canonical")
        self._n += len(repl)
        self.locals.extend(repl)
        return reduced

    def diff(self, expr, var):
        """d expr / d var, through the locals expr depends on (chain rule)."""
        out = expr.diff(var)
        for s in sorted(expr.free_symbols, key=str):   # sorted: locals are numbered as made
            ds = self._dlocal(s, var)
            if ds != 0:
                out += expr.diff(s) * ds
        return out

    def _dlocal(self, s, var):
        key = (s, var)
        if key in self._d:
            return self._d[key]
        definitions = dict(self.locals)
        if s not in definitions:
            return 0
        d = self.diff(definitions[s], var)      # depends only on earlier locals
        value = 0 if d == 0 else self._new(d, f"_d{var}")
        self._d[key] = value
        return value

    def needed(self, exprs):
        """The locals that ``exprs`` use, directly or not, in evaluation order."""
        defs = dict(self.locals)
        todo = [e for e in exprs]
        used = set()
        while todo:
            for sym in sp.sympify(todo.pop()).free_symbols:
                if sym in defs and sym not in used:
                    used.add(sym)
                    todo.append(defs[sym])
        return [(sym, e) for sym, e in self.locals if sym in used]

    def new(self, expr, tag=""):
        """A local for ``expr`` (returned as its symbol); 0 and atoms are not wrapped."""
        expr = sp.sympify(expr)
        if expr.is_Atom:
            return expr
        return self._new(expr, tag)

    def spd_solve(self, a: sp.Matrix, b: sp.Matrix, tag: str = ""):
        """x with a x = b for symmetric positive definite ``a``, by an unrolled LDL^T
        factorisation (no square roots); structural zeros of ``a`` are skipped.

        Returns (x, pivots): x as a column of graph symbols, pivots the diagonal of D (all
        > 0 exactly when ``a`` is positive definite; a guard on min(pivots) catches a
        singular or NaN matrix)."""
        n = a.rows
        low = sp.zeros(n, n)
        d = [None] * n
        for j in range(n):
            d[j] = self.new(a[j, j] - sum(low[j, k] ** 2 * d[k] for k in range(j)), f"_D{tag}")
            for i in range(j + 1, n):
                s = a[i, j] - sum(low[i, k] * low[j, k] * d[k] for k in range(j))
                low[i, j] = 0 if s == 0 else self.new(s / d[j], f"_L{tag}")
        y = [None] * n
        for i in range(n):
            y[i] = self.new(b[i] - sum(low[i, k] * y[k] for k in range(i)), f"_y{tag}")
        x = [None] * n
        for i in reversed(range(n)):
            x[i] = self.new(y[i] / d[i] - sum(low[k, i] * x[k] for k in range(i + 1, n)),
                            f"_x{tag}")
        return sp.Matrix(x), d
