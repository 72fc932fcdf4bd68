"""The plain, serialisable specification that every derivation produces.

A derivation (one module per model) builds a :class:`ModelSpec`: the model's
parameters and, for each function, its inputs, outputs (sympy expressions),
units, meaning and domain guards.  The spec is written to JSON; every backend
in ``codegen/`` renders from that JSON and from nothing else, and the hash of
the canonical JSON decides whether generated code is stale.

Conventions
-----------
* Matrices are flattened row-major; ``shape`` gives (rows, cols).
* Each input element is a sympy Symbol whose name is listed in
  ``Argument.symbols`` (row-major); each parameter is a Symbol named like the
  parameter.
* ``locals`` are named intermediate quantities, evaluated in order before the guards
  and outputs; each may use the inputs, the parameters and earlier locals.  They let
  a derivation hand over a shared expression graph (e.g. forward-mode derivatives
  of a mass matrix) instead of one huge tree per output.
* A guard is an expression ``g``: the inputs are valid only where ``g > 0``.
  Backends return the guard's code (and do not write outputs) otherwise, which
  also catches NaN inputs because ``NaN > 0`` is false.  A status code has one name and
  one message model-wide.
* The promise every function keeps: finite outputs with OK, or a status naming the cause
  and nothing written.  Standard guards (helpers at the end of this module):
  ``INPUT_NOT_FINITE`` (``finite_guard`` over the inputs), ``PARAMS_NOT_FINITE`` and the
  model's parameter domain (``range_guard`` or any expression), given to every function
  from the parameters it reads by ``guard_parameters``; ``RESULT_NOT_FINITE``
  (``result_guard``) where a function divides by a computed pivot.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Sequence

import sympy as sp
from sympy.printing.repr import ReprPrinter

SPEC_FORMAT = 2
# Expressions are stored as compact constructor text: srepr's tree, with A/M/P for
# Add/Mul/Pow, a symbol as its bare name (every symbol of a spec is real), an integer as
# itself and a double-precision Float as F('<shortest repr>').  Read back (A/M/P without
# re-evaluation), the tree is the one written (tests/test_generation.py checks it on the
# committed specs), and it is a third of srepr's size (format 1).
# Unordered printing is ~6x faster than sorting the terms and still deterministic (sympy
# keeps the arguments of Add and Mul in a canonical order; tests/test_generation.py checks
# byte-identical output across hash seeds).


class _CompactPrinter(ReprPrinter):
    def _print_Symbol(self, e):
        if not e.is_real or e.name in _NAMESPACE or e.name in "AMPF" or not e.name.isidentifier():
            raise ValueError(f"spec symbol {e.name!r}: symbols must be real and named by an "
                             "identifier that is not a sympy name")
        return e.name

    def _print_Integer(self, e):
        return str(e.p)

    def _print_Float(self, e):
        if e._prec == 53:       # a double: its shortest repr reads back to the same bits
            return f"F('{float(e)!r}')"
        return super()._print_Float(e)

    def _args(self, e):
        return ", ".join(self._print(a) for a in e.args)

    def _print_Add(self, e, order=None):
        return f"A({self._args(e)})"

    def _print_Mul(self, e, order=None):
        return f"M({self._args(e)})"

    def _print_Pow(self, e):
        return f"P({self._args(e)})"


_PRINTER = _CompactPrinter({"order": "none"})


def _srepr(expr) -> str:
    return _PRINTER.doprint(expr)


@dataclass(frozen=True)
class Param:
    name: str
    unit: str
    doc: str
    default: float

    @property
    def symbol(self) -> sp.Symbol:
        return sp.Symbol(self.name, real=True)


@dataclass(frozen=True)
class Argument:
    """An input array of a function.  ``kind`` says what a valid value is when it is not
    any array of numbers ("rotation": a 3x3 rotation matrix), so that benchmarks and
    samplers draw valid inputs."""
    name: str
    shape: tuple[int, ...]
    unit: str
    doc: str
    kind: str | None = None

    @property
    def size(self) -> int:
        n = 1
        for s in self.shape:
            n *= s
        return n

    @property
    def symbols(self) -> list[sp.Symbol]:
        return [sp.Symbol(f"{self.name}_{i}", real=True) for i in range(self.size)]


def _argument_dict(a: Argument) -> dict:
    d = {"name": a.name, "shape": list(a.shape), "unit": a.unit, "doc": a.doc}
    if a.kind is not None:          # only when set: specs without kinds keep their hash
        d["kind"] = a.kind
    return d


@dataclass
class Output:
    name: str
    shape: tuple[int, ...]
    unit: str
    doc: str
    exprs: list[sp.Expr]

    def __post_init__(self):
        n = 1
        for s in self.shape:
            n *= s
        if len(self.exprs) != n:
            raise ValueError(f"output {self.name!r}: shape {self.shape} needs {n} "
                             f"expressions, got {len(self.exprs)}")

    @classmethod
    def from_matrix(cls, name, matrix, unit, doc):
        m = sp.Matrix(matrix)
        shape = (m.rows,) if m.cols == 1 else (m.rows, m.cols)
        return cls(name, shape, unit, doc, [sp.sympify(e) for e in m])  # row-major

    def matrix(self) -> sp.Matrix:
        rows = self.shape[0]
        cols = self.shape[1] if len(self.shape) > 1 else 1
        return sp.Matrix(rows, cols, self.exprs)


@dataclass
class Guard:
    name: str        # upper-case identifier, used as the C status name
    code: int        # non-zero status returned when the guard fails
    expr: sp.Expr    # valid where expr > 0
    message: str


@dataclass
class FunctionSpec:
    name: str
    doc: str
    equations: str   # where in the thesis this comes from, e.g. "(3.115)"
    inputs: list[Argument]
    outputs: list[Output]
    guards: list[Guard] = field(default_factory=list)
    locals: list[tuple[sp.Symbol, sp.Expr]] = field(default_factory=list)


@dataclass
class ModelSpec:
    name: str
    doc: str
    source: str
    params: list[Param]
    functions: list[FunctionSpec]

    def function(self, name: str) -> FunctionSpec:
        for f in self.functions:
            if f.name == name:
                return f
        raise KeyError(f"model {self.name!r} has no function {name!r}; "
                       f"it has {[f.name for f in self.functions]}")

    # -- serialisation -------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "format": SPEC_FORMAT,
            "name": self.name,
            "doc": self.doc,
            "source": self.source,
            "params": [vars(p) for p in self.params],
            "functions": [
                {
                    "name": f.name,
                    "doc": f.doc,
                    "equations": f.equations,
                    "inputs": [_argument_dict(a) for a in f.inputs],
                    "outputs": [{"name": o.name, "shape": list(o.shape), "unit": o.unit,
                                 "doc": o.doc, "exprs": [_srepr(e) for e in o.exprs]}
                                for o in f.outputs],
                    "guards": [{"name": g.name, "code": g.code, "expr": _srepr(g.expr),
                                "message": g.message} for g in f.guards],
                    "locals": [[str(name), _srepr(e)] for name, e in f.locals],
                }
                for f in self.functions
            ],
        }

    def to_json(self) -> str:
        return canonical_json(self.to_dict())

    @classmethod
    def from_dict(cls, d: dict) -> "ModelSpec":
        if d.get("format") != SPEC_FORMAT:
            raise ValueError(f"spec format {d.get('format')!r} is not supported "
                             f"(expected {SPEC_FORMAT})")
        cache: dict[str, sp.Expr] = {}   # functions share locals: parse each text once

        def parse(text):
            e = cache.get(text)
            if e is None:
                e = cache[text] = _parse_expr(text)
            return e
        return cls(
            name=d["name"], doc=d["doc"], source=d["source"],
            params=[Param(**p) for p in d["params"]],
            functions=[
                FunctionSpec(
                    name=f["name"], doc=f["doc"], equations=f["equations"],
                    inputs=[Argument(a["name"], tuple(a["shape"]), a["unit"], a["doc"],
                                     a.get("kind")) for a in f["inputs"]],
                    outputs=[Output(o["name"], tuple(o["shape"]), o["unit"], o["doc"],
                                    [parse(e) for e in o["exprs"]]) for o in f["outputs"]],
                    guards=[Guard(g["name"], g["code"], parse(g["expr"]), g["message"])
                            for g in f["guards"]],
                    locals=[(sp.Symbol(name, real=True), parse(e))
                            for name, e in f.get("locals", [])],
                )
                for f in d["functions"]
            ],
        )

    @classmethod
    def from_json(cls, text: str) -> "ModelSpec":
        return cls.from_dict(json.loads(text))

    def hash(self) -> str:
        """sha256 of the canonical JSON.  A spec read by ``hapgen.codegen.generate.load_spec``
        carries the hash of the text it was read from (``_hash``), saving a re-print."""
        cached = getattr(self, "_hash", None)
        return cached if cached is not None else sha256_text(self.to_json())


_NAMESPACE = {name: getattr(sp, name) for name in dir(sp) if not name.startswith("_")}


# Add, Mul and Pow are rebuilt as written: evaluating them again could change the tree (a
# number times a sum is distributed), and the backends must render the derivation's tree
_UNEVALUATED = {op: (lambda op: lambda *args: op(*args, evaluate=False))(op)
                for op in (sp.Add, sp.Mul, sp.Pow)}


class _Names(dict):
    """The parser's names: sympy's constructors, A/M/P/F, and any other name a real Symbol."""

    def __missing__(self, name):
        symbol = self[name] = sp.Symbol(name, real=True)
        return symbol


def _parse_expr(text: str) -> sp.Expr:
    # the text is a Python expression over sympy constructors only (our own files)
    names = _Names(_NAMESPACE, A=_UNEVALUATED[sp.Add], M=_UNEVALUATED[sp.Mul],
                   P=_UNEVALUATED[sp.Pow],
                   F=lambda r: sp.Float(float(r), precision=53))   # via the exact double
    return sp.sympify(eval(text, {"__builtins__": {}}, names))  # noqa: S307


def canonical_json(obj) -> str:
    """The text that is hashed (sorted keys, one value per line)."""
    return json.dumps(obj, sort_keys=True, indent=1, ensure_ascii=True) + "\n"


def readable_json(obj, _depth: int = 0) -> str:
    """The same JSON as ``canonical_json``, but a list of plain values (a local's name and
    expression, a shape) on one line: a spec file 15 % smaller whose diffs show a changed
    local as one line."""
    pad = " " * _depth
    if isinstance(obj, dict) and obj:
        items = (f"{pad} {json.dumps(k)}: {readable_json(v, _depth + 1)}"
                 for k, v in sorted(obj.items()))
        text = "{\n" + ",\n".join(items) + "\n" + pad + "}"
    elif isinstance(obj, list) and any(isinstance(x, (dict, list)) for x in obj):
        items = (f"{pad} {readable_json(x, _depth + 1)}" for x in obj)
        text = "[\n" + ",\n".join(items) + "\n" + pad + "]"
    else:
        text = json.dumps(obj, ensure_ascii=True)
    return text + ("\n" if _depth == 0 else "")


def sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def input_symbols(function: FunctionSpec) -> list[sp.Symbol]:
    return [s for a in function.inputs for s in a.symbols]


def param_symbols(params: Sequence[Param]) -> list[sp.Symbol]:
    return [p.symbol for p in params]


# -- guards that keep the promise "finite outputs with OK, or a status and nothing written"
#
# Standard guard names: every model that has parameters gives every function that reads a
# parameter a PARAMS_NOT_FINITE guard (first), then its parameter-domain guards; inputs get
# INPUT_NOT_FINITE.  The helpers below build them; ``guard_parameters`` applies them to
# every function of a model from what each function's expressions actually read.

PARAMS_NOT_FINITE = "PARAMS_NOT_FINITE"
INPUT_NOT_FINITE = "INPUT_NOT_FINITE"
#: default bound of finite_guard: sqrt(sum of squares) below it.  1e150 keeps the sum of
#: squares itself finite; models whose expressions have products of high degree pass less.
FINITE_BOUND = 1e150


def finite_guard(symbols: Sequence[sp.Expr], code: int, message: str,
                 name: str = PARAMS_NOT_FINITE, bound: float = FINITE_BOUND) -> Guard:
    """Valid where every symbol (or expression) is finite and sqrt(sum of squares) <
    ``bound``: one comparison for any number of them (``bound**2 - sum s**2 > 0`` is false
    for a NaN, an infinity, and for a sum that overflows; a denormal squares to 0).
    ``bound`` must be <= 1e154 so that ``bound**2`` is a finite double."""
    if not 0 < bound <= 1e154:
        raise ValueError(f"finite_guard: bound must satisfy 0 < bound <= 1e154, got {bound!r}")
    symbols = list(symbols)
    if not symbols:
        raise ValueError(f"finite_guard {name}: no symbols to guard")
    total = sum((s**2 for s in symbols), sp.S.Zero)
    square = float(f"{float(bound) ** 2:.15g}")      # 1e50 -> 1e100, not 1.0000000000000002e100
    return Guard(name, code, sp.Float(square) - total, message)


RESULT_NOT_FINITE = "RESULT_NOT_FINITE"


def result_guard(outputs: Sequence[Output], code: int, message: str,
                 bound: float = FINITE_BOUND) -> Guard:
    """The last line of defence of a function that divides by a computed quantity (a
    pivot, a determinant) whose size no input guard can bound: valid where every output is
    finite with sqrt(sum of squares) < ``bound``.  The C backend's CSE then computes the
    outputs into temporaries before the guard and writes them only after it (one more
    multiply-add per output element and one comparison).  Put it last."""
    return finite_guard([e for o in outputs for e in o.exprs], code, message,
                        RESULT_NOT_FINITE, bound)


def range_guard(symbol: sp.Symbol, lo: float, hi: float, code: int, name: str,
                message: str) -> Guard:
    """Valid where lo < symbol < hi, in one comparison: ``(s - lo) (hi - s) > 0``, false
    for a NaN and for +-inf (the product is -inf or NaN).  Needs |lo|, |hi| <= 1e150 so
    that the product of two in-range factors cannot overflow."""
    if not (lo < hi and abs(lo) <= 1e150 and abs(hi) <= 1e150):
        raise ValueError(f"range_guard {name}: need lo < hi, |lo|, |hi| <= 1e150; "
                         f"got {lo!r}, {hi!r}")
    g = Guard(name, code, (symbol - sp.Float(float(lo))) * (sp.Float(float(hi)) - symbol),
              message)
    g.bounds = symbol      # not serialised: tells guard_parameters the symbol is checked
    return g


def params_used(function: FunctionSpec, params: Sequence[Param]) -> list[Param]:
    """The parameters that the function's outputs, locals or guards read, in spec order."""
    free: set = set()
    for o in function.outputs:
        for e in o.exprs:
            free |= sp.sympify(e).free_symbols
    for _, e in function.locals:
        free |= sp.sympify(e).free_symbols
    for g in function.guards:
        free |= sp.sympify(g.expr).free_symbols
    return [p for p in params if p.symbol in free]


def params_not_finite_message(params: Sequence[Param], bound: float) -> str:
    """The standard PARAMS_NOT_FINITE message: names every parameter and the expected form."""
    names = ", ".join(f"{p.name} [{p.unit}]" for p in params)
    return (f"a parameter is NaN, infinite or too large: the parameters ({names}) must be "
            f"finite, with sqrt of their sum of squares below {bound:g}")


def guard_parameters(functions: Sequence[FunctionSpec], params: Sequence[Param], code: int,
                     domain: Sequence[Guard] = (), bound: float = FINITE_BOUND,
                     message: str | None = None) -> list[FunctionSpec]:
    """Give every function that reads a parameter the model's parameter guards, in place:

    1. ``PARAMS_NOT_FINITE`` (status ``code``) over the parameters the function reads
       (``params_used``), via ``finite_guard(..., bound)``, except those that a
       ``range_guard`` of ``domain`` checks anyway (it refuses NaN, inf and out-of-range
       values, naming the parameter); none when that leaves no parameter;
    2. each guard of ``domain`` (the model's parameter domain, e.g. a ``range_guard`` or
       ``L1 - L2``) that reads one of the parameters the function reads.

    They go first, in this order, before the function's own guards (so that a bad model is
    named before a bad input); a guard the function already has (same name) is not added
    twice.  Functions that read no parameter are left alone.  ``message`` defaults to
    ``params_not_finite_message(params, bound)``.  Returns ``functions``.

    Usage, at the end of a derivation's ``derive()``::

        functions = guard_parameters(functions, PARAMS, G_PARAMS_NOT_FINITE,
                                     domain=[range_guard(m, 0.0, 1e6, 12, "MASS_RANGE", "...")])
    """
    message = message or params_not_finite_message(params, bound)
    param_set = {p.symbol for p in params}
    domain_symbols = [sp.sympify(g.expr).free_symbols & param_set for g in domain]
    for f in functions:
        used_symbols = {p.symbol for p in params_used(f, params)}
        if not used_symbols:
            continue
        # a domain condition that involves a parameter read brings in its other parameters
        # (closest_point reads L1 only, but L1 - L2 > 0 is about L2 too, and so is L2 > 0)
        picked, grown = set(), True
        while grown:
            grown = False
            for i, syms in enumerate(domain_symbols):
                if i not in picked and syms & used_symbols:
                    picked.add(i)
                    grown |= not syms <= used_symbols
                    used_symbols |= syms
        have = {g.name for g in f.guards}
        new = []
        ranged = {getattr(domain[i], "bounds", None) for i in picked}
        unchecked = [p.symbol for p in params if p.symbol in used_symbols - ranged]
        if PARAMS_NOT_FINITE not in have and unchecked:
            new.append(finite_guard(unchecked, code, message, PARAMS_NOT_FINITE, bound))
        new += [g for i, g in enumerate(domain) if i in picked and g.name not in have]
        f.guards = new + list(f.guards)
    return list(functions)
