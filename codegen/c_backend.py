"""C backend: renders a model spec into ``<model>.h`` and ``<model>.c``.

All decisions are made here, in Python; the templates only lay out what this
module hands them (lists of statements and documentation strings).

Each function becomes

    int <model>_<function>(const <model>_params *p, const double *in..., double *out...);

with inputs and outputs as flat row-major arrays.  The body is straight-line
code after common-subexpression elimination over all outputs and guards of the
function; guards are tested before any output is written.  The leading guards that read
only the inputs and parameters (NaN or Inf inputs, masses) are tested before anything is
computed: a refused call returns at once, and the values of the function need not be kept
live across those tests (the Panda's forward-dynamics derivatives: 3 % faster).  They stay
in the spec's order, so the status of a call that fails several guards is unchanged.
"""
from __future__ import annotations

import sympy as sp
from jinja2 import Environment, FileSystemLoader, StrictUndefined
from sympy.printing.c import C99CodePrinter
from sympy.printing.precedence import precedence

from hapgen.derivations.spec import ModelSpec

from hapgen.codegen import GENERATOR, __version__
from hapgen.codegen.paths import TEMPLATES


class _Printer(C99CodePrinter):
    """C99 printer that writes small integer powers as products (exact and faster than pow),
    and Max/Min as comparisons: fmax/fmin are library calls here (their NaN rules keep gcc
    from inlining them), 3-5 ns each, where a comparison is one maxsd/minsd.  NaN never
    reaches them unnoticed: a NaN argument gives the other one, as fmax does, or NaN, and
    every function's guards refuse NaN inputs and check its outputs."""

    def _minmax(self, expr, fn):
        def tree(args):                         # balanced, as sums are (_print_Add)
            if len(args) == 1:
                return args[0]
            half = len(args) // 2
            return f"{fn}({tree(args[:half])}, {tree(args[half:])})"   # static inline, in model.c.j2
        return tree([self._print(a) for a in expr.args])

    def _print_Add(self, expr, order=None):
        # A sum of n terms as a balanced tree, depth log2(n): C evaluates "a + b + c + d"
        # left to right (a chain of n - 1 dependent additions, and -O3 may not reassociate
        # it), which put the longest sums, and the guards' sums of squares, on the critical
        # path of a call.
        terms = self._as_ordered_terms(expr, order=order)
        if len(terms) < 4:
            return super()._print_Add(expr, order=order)
        prec = precedence(expr)
        leaves = []
        for term in terms:
            t = self._print(term)
            neg = t.startswith("-") and not term.is_Add
            if neg:
                t = t[1:]
            if precedence(term) < prec or term.is_Add:
                t = f"({t})"
            leaves.append((neg, t))
        neg, text = _balanced(leaves)
        return f"-{text}" if neg else text[1:-1]

    def _print_Max(self, expr):
        return self._minmax(expr, "hg_max")

    def _print_Min(self, expr):
        return self._minmax(expr, "hg_min")

    def _print_Pow(self, expr):
        base, exp = expr.args
        if exp.is_Integer and 2 <= abs(int(exp)) <= 4:
            b = self.parenthesize(base, 100)  # atoms only are left bare
            prod = "*".join([b] * abs(int(exp)))
            return f"({prod})" if exp > 0 else f"(1.0/({prod}))"
        if exp == -1:
            return f"(1.0/{self.parenthesize(base, 100)})"
        if exp == sp.Rational(1, 2):
            return f"sqrt({self._print(base)})"
        if exp == -sp.Rational(1, 2):
            return f"(1.0/sqrt({self._print(base)}))"
        return super()._print_Pow(expr)


def _balanced(leaves):
    """(negated, text) of the sum of signed terms [(negated, text), ...] as a balanced tree;
    a compound text is parenthesised."""
    if len(leaves) == 1:
        return leaves[0]
    half = len(leaves) // 2
    (ln, lt), (rn, rt) = _balanced(leaves[:half]), _balanced(leaves[half:])
    if not ln:
        return False, f"({lt} {'-' if rn else '+'} {rt})"
    if not rn:
        return False, f"({rt} - {lt})"
    return True, f"({lt} + {rt})"


def _trig_args(e) -> tuple:
    """The arguments of the sines and cosines in ``e``, in order of appearance."""
    return tuple(dict.fromkeys(n.args[0] for n in sp.preorder_traversal(sp.sympify(e))
                               if isinstance(n, (sp.sin, sp.cos))))


def _sincos_pairs(function, arg_lists) -> tuple[list, dict]:
    """The sines and cosines of the function's inputs (joint angles) among ``arg_lists``
    (``_trig_args`` of its expressions), two angles to a ``hg_sincos2`` call (model.c.j2),
    each angle's both.  Returns the calls and {sin(x) or cos(x): the symbol the call
    writes}; other sines and cosines stay libm's."""
    where = {s: (a.name, i) for a in function.inputs for i, s in enumerate(a.symbols)}
    angles = list(dict.fromkeys(x for args in arg_lists for x in args if x in where))
    trig, calls = {}, []
    for k in range(0, len(angles), 2):
        pair = angles[k:k + 2]
        names = []
        for x in pair:
            arg, i = where[x]
            s, c = sp.Symbol(f"s_{arg}{i}"), sp.Symbol(f"c_{arg}{i}")
            trig[sp.sin(x)], trig[sp.cos(x)] = s, c
            names.append((f"{arg}[{i}]", str(s), str(c)))
        if len(names) == 1:                    # an odd one out: its angle twice
            names.append((names[0][0], "s_unused", "c_unused"))
        (x0, s0, c0), (x1, s1, c1) = names
        calls.append({"x0": x0, "x1": x1, "s0": s0, "c0": c0, "s1": s1, "c1": c1})
    return calls, trig


def _symbol_map(spec: ModelSpec, function) -> dict:
    names = {p.symbol: sp.Symbol(f"p->{p.name}") for p in spec.params}
    names.update({name: sp.Symbol(str(name)) for name, _ in function.locals})
    for arg in function.inputs:
        for i, s in enumerate(arg.symbols):
            names[s] = sp.Symbol(f"{arg.name}[{i}]")
    return names


def _function_context(spec: ModelSpec, function, printed_locals: dict) -> dict:
    printer = _Printer({"order": "none"})   # unsorted terms: fast, still deterministic
    names = _symbol_map(spec, function)
    # Locals arrive already shared (an expression graph); they are printed in order and
    # CSE runs over what comes after them, with the locals as atoms.  Functions of a
    # model share locals, so each is printed (and scanned, and counted) once: the angles'
    # symbols (s_q0, c_q0, ...) are the same in every function.
    for n, e in function.locals:
        if (n, e) not in printed_locals:
            printed_locals[(n, e)] = {"trig": _trig_args(e)}
    exprs = [g.expr for g in function.guards] + [e for o in function.outputs for e in o.exprs]
    sincos, trig = _sincos_pairs(function, [printed_locals[(n, e)]["trig"] for n, e in function.locals]
                                 + [_trig_args(e) for e in exprs])
    local_lines, local_ops = [], 0
    for n, e in function.locals:
        memo = printed_locals[(n, e)]
        if "rhs" not in memo:
            e = sp.sympify(e)
            if memo["trig"]:
                e = e.xreplace(trig)
            memo["rhs"], memo["ops"] = printer.doprint(e.xreplace(names)), sp.count_ops(e)
        local_lines.append({"name": str(n), "rhs": memo["rhs"]})
        local_ops += memo["ops"]
    exprs = [sp.sympify(e).xreplace(trig).xreplace(names) for e in exprs]
    temps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), order="canonical")
    n_guards = len(function.guards)
    guard_exprs, output_exprs = reduced[:n_guards], reduced[n_guards:]
    # the leading guards on the inputs and parameters alone are tested first (module
    # docstring), after the CSE temps they need, which read nothing else either
    local_symbols = {n for n, _ in function.locals}
    n_early = 0
    while (n_early < n_guards
           and not sp.sympify(function.guards[n_early].expr).free_symbols & local_symbols
           and not _trig_args(sp.sympify(function.guards[n_early].expr))):
        n_early += 1
    temp_deps = {t: e.free_symbols for t, e in temps}
    early_temps, todo = set(), [s for ge in guard_exprs[:n_early] for s in ge.free_symbols]
    while todo:
        t = todo.pop()
        if t in temp_deps and t not in early_temps:
            early_temps.add(t)
            todo.extend(temp_deps[t])

    outputs, k = [], 0
    for o in function.outputs:
        assigns = []
        for i in range(len(o.exprs)):
            assigns.append({"lhs": f"{o.name}[{i}]", "rhs": printer.doprint(output_exprs[k])})
            k += 1
        outputs.append({"name": o.name, "shape": "x".join(map(str, o.shape)),
                        "rows": o.shape[0], "cols": o.shape[1] if len(o.shape) > 1 else 1,
                        "size": len(o.exprs), "unit": o.unit, "doc": o.doc, "assigns": assigns})
    return {
        "name": f"{spec.name}_{function.name}",
        "short": function.name,
        "doc": function.doc,
        "equations": function.equations,
        "inputs": [{"name": a.name, "shape": "x".join(map(str, a.shape)), "size": a.size,
                    "unit": a.unit, "doc": a.doc,
                    "fill": "fill_rotation" if a.kind == "rotation" else "fill"}
                   for a in function.inputs],
        "outputs": outputs,
        "locals": local_lines,
        "temps": [{"name": str(t), "rhs": printer.doprint(e), "early": t in early_temps}
                  for t, e in temps],
        "guards": [{"status": f"{spec.name.upper()}_{g.name}", "expr": printer.doprint(ge),
                    "message": g.message, "early": k < n_early}
                   for k, (g, ge) in enumerate(zip(function.guards, guard_exprs))],
        "sincos": sincos,
        "sincos_small": " && ".join(dict.fromkeys(f"fabs({x}) < 1e5" for t in sincos
                                                  for x in (t["x0"], t["x1"]))),
        "n_ops": int(sum(sp.count_ops(e) for e in reduced) + sum(sp.count_ops(e) for _, e in temps)
                     + local_ops + len(trig)),            # a sin or cos: one operation
    }


def render(spec: ModelSpec, spec_hash: str, spec_file: str) -> dict[str, str]:
    """Return {file name: text} for the model's header and source."""
    env = Environment(loader=FileSystemLoader(str(TEMPLATES)), undefined=StrictUndefined,
                      keep_trailing_newline=True, trim_blocks=True, lstrip_blocks=True)
    statuses, printed_locals = {}, {}
    for f in spec.functions:
        for g in f.guards:
            statuses[g.code] = {"name": f"{spec.name.upper()}_{g.name}", "code": g.code,
                                "message": g.message}
    context = {
        "generator": GENERATOR, "version": __version__, "spec_hash": spec_hash,
        "spec_file": spec_file, "model": spec.name, "MODEL": spec.name.upper(),
        "doc": spec.doc, "source": spec.source,
        "params": [{"name": p.name, "unit": p.unit, "doc": p.doc, "default": repr(float(p.default))}
                   for p in spec.params],
        "statuses": [statuses[c] for c in sorted(statuses)],
        "functions": [_function_context(spec, f, printed_locals) for f in spec.functions],
    }
    return {
        f"{spec.name}.h": env.get_template("model.h.j2").render(context),
        f"{spec.name}.c": env.get_template("model.c.j2").render(context),
        f"bench/{spec.name}_bench.c": env.get_template("bench.c.j2").render(context),
    }
