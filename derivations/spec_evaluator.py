"""A model spec evaluated numerically from its sympy expressions, with the spec's guards.

:class:`SympyEvaluator` prints each function of a spec (its locals in order, its guards,
its outputs) as numpy code: the numeric reference of the derivation itself, used by the
identity checks of derivations/ and, through :mod:`hapgen.codegen.evaluate` (which adds
the compiled backends on :class:`SpecEvaluator`), by everything that compares backends.
``ev.call(function, *inputs, params=None)`` returns a list of numpy arrays with the
spec's output shapes and raises :class:`DomainError` where a guard fails.
"""
from __future__ import annotations

import functools

import numpy as np

from hapgen.derivations.spec import ModelSpec, input_symbols, param_symbols


class DomainError(ValueError):
    """A guard of the function failed: the input has no (unique) answer."""

    def __init__(self, function: str, code: int, message: str):
        super().__init__(f"{function}: {message} (status {code})")
        self.function, self.code, self.message = function, code, message


class SpecEvaluator:
    """What every backend shares: the spec, the parameter vector, input checks, guards."""

    def __init__(self, spec: ModelSpec):
        self.spec = spec

    def param_vector(self, params: dict | None) -> np.ndarray:
        params = dict(params or {})
        unknown = set(params) - {p.name for p in self.spec.params}
        if unknown:
            raise KeyError(f"unknown parameter(s) {sorted(unknown)} for model "
                           f"{self.spec.name!r}; expected {[p.name for p in self.spec.params]}")
        return np.array([float(params.get(p.name, p.default)) for p in self.spec.params])

    def _inputs(self, f, inputs) -> list[np.ndarray]:
        if len(inputs) != len(f.inputs):
            raise TypeError(f"{f.name} takes {len(f.inputs)} input(s) "
                            f"({', '.join(a.name for a in f.inputs)}), got {len(inputs)}")
        out = []
        for a, x in zip(f.inputs, inputs):
            x = np.asarray(x, dtype=float).reshape(-1)
            if x.size != a.size:
                raise ValueError(f"{f.name}: input {a.name!r} must have {a.size} elements "
                                 f"(shape {a.shape}, [{a.unit}]), got {x.size}")
            out.append(x)
        return out

    def _raise_guard(self, f, guard_values):
        for g, v in zip(f.guards, guard_values):
            if not (v > 0):
                raise DomainError(f.name, g.code, g.message)


class SympyEvaluator(SpecEvaluator):
    """The spec's expressions as generated numpy code (locals evaluated in order)."""
    name = "sympy->numpy"

    def __init__(self, spec: ModelSpec):
        from sympy.printing.numpy import NumPyPrinter

        super().__init__(spec)
        printer = NumPyPrinter({"fully_qualified_modules": True, "order": "none"})
        self._fns = {}
        printed = {}     # functions share locals: print each once
        for f in spec.functions:
            args = [str(s) for s in input_symbols(f) + param_symbols(spec.params)]
            body = []
            for n, e in f.locals:
                if (n, e) not in printed:
                    printed[(n, e)] = f"    {n} = {printer.doprint(e)}"
                body.append(printed[(n, e)])
            guards = ", ".join(printer.doprint(g.expr) for g in f.guards)
            outs = ", ".join("[" + ", ".join(printer.doprint(e) for e in o.exprs) + "]"
                             for o in f.outputs)
            src = "\n".join([f"def _f({', '.join(args)}):", *body,
                             f"    return [{guards}], [{outs}]"])
            namespace = {"numpy": np, "functools": functools}
            exec(compile(src, f"<spec {spec.name}_{f.name}>", "exec"), namespace)  # noqa: S102
            self._fns[f.name] = namespace["_f"]

    def call(self, function: str, *inputs, params=None):
        f = self.spec.function(function)
        args = [*np.concatenate(self._inputs(f, inputs)), *self.param_vector(params)]
        with np.errstate(all="ignore"):
            guards, outs = self._fns[function](*args)
            self._raise_guard(f, guards)
            return [np.array(v, dtype=float).reshape(o.shape) for v, o in zip(outs, f.outputs)]
