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
  also catches NaN inputs because ``NaN > 0`` is false.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Sequence

import sympy as sp
from sympy.printing.repr import ReprPrinter

SPEC_FORMAT = 1
# Expressions are stored as srepr text; unordered printing is ~6x faster than sorting the
# terms and still deterministic (sympy keeps the arguments of Add and Mul in a canonical
# order; tests/test_generation.py checks byte-identical output across hash seeds).
_REPR = ReprPrinter({"order": "none"})


def _srepr(expr) -> str:
    return _REPR.doprint(expr)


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
        """sha256 of the canonical JSON.  A spec read by ``codegen.generate.load_spec``
        carries the hash of the text it was read from (``_hash``), saving a re-print."""
        cached = getattr(self, "_hash", None)
        return cached if cached is not None else sha256_text(self.to_json())


_NAMESPACE = {name: getattr(sp, name) for name in dir(sp) if not name.startswith("_")}


def _parse_expr(text: str) -> sp.Expr:
    # srepr output is a Python expression over sympy constructors only.
    return eval(text, {"__builtins__": {}}, _NAMESPACE)  # noqa: S307 - our own files


def canonical_json(obj) -> str:
    return json.dumps(obj, sort_keys=True, indent=1, ensure_ascii=True) + "\n"


def sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def input_symbols(function: FunctionSpec) -> list[sp.Symbol]:
    return [s for a in function.inputs for s in a.symbols]


def param_symbols(params: Sequence[Param]) -> list[sp.Symbol]:
    return [p.symbol for p in params]
