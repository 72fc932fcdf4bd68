"""Call a model's functions through any backend, with one interface.

``ev.call(function, *inputs, params=None)`` returns a list of numpy arrays with
the spec's output shapes and raises :class:`DomainError` where a guard fails.
Backends:

* ``SympyEvaluator``   - the spec's expressions through ``sympy.lambdify`` (numpy);
* ``ReferenceEvaluator`` - the spec's expressions in mpmath at 50 digits (slow, the
  high-precision reference);
* ``CEvaluator``       - our compiled generated C, through ctypes;
* ``CasadiEvaluator``  - the saved CasADi Functions (``Function.load``, from the model's
  archive or the build's expansion of it, ``casadi_archive``) or CasADi's
  generated C compiled into a shared library (``casadi.external``).
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import sympy as sp

from hapgen.codegen import casadi_archive
from hapgen.codegen.paths import BUILD
from hapgen.derivations.spec import ModelSpec, input_symbols, param_symbols
# the spec's own numeric evaluation is in derivations/ (its identity checks use it);
# re-exported here with the compiled backends, which extend its base class
from hapgen.derivations.spec_evaluator import (DomainError, SpecEvaluator,  # noqa: F401
                                               SympyEvaluator)

_Base = SpecEvaluator     # the base class under its former name (codegen/bench/report.py)


class ReferenceEvaluator(_Base):
    """The spec's expressions evaluated by mpmath with ``digits`` significant digits."""
    name = "mpmath"

    def __init__(self, spec: ModelSpec, digits: int = 50):
        super().__init__(spec)
        self.digits = digits

    def call(self, function: str, *inputs, params=None):
        f = self.spec.function(function)
        values = dict(zip(input_symbols(f), np.concatenate(self._inputs(f, inputs))))
        values.update(zip(param_symbols(self.spec.params), self.param_vector(params)))
        # the exact binary value of each double (a decimal repr can be half an ulp off,
        # which near a singularity is amplified far above the reference's accuracy)
        subs = {s: sp.Float(float(v), self.digits + 10) for s, v in values.items()}

        def ev(e):
            return sp.sympify(e).evalf(self.digits, subs=subs)
        for name, e in f.locals:
            subs[name] = ev(e)
        self._raise_guard(f, [ev(g.expr) for g in f.guards])
        return [np.array([float(ev(e)) for e in o.exprs]).reshape(o.shape) for o in f.outputs]


class CEvaluator(_Base):
    """Our generated C, compiled into lib<hapgen_model>.so, called through ctypes."""
    name = "generated C"

    def __init__(self, spec: ModelSpec, library: Path):
        super().__init__(spec)
        self.lib = ctypes.CDLL(str(library))
        getattr(self.lib, f"{spec.name}_spec_sha256").restype = ctypes.c_char_p
        built = getattr(self.lib, f"{spec.name}_spec_sha256")().decode()
        if built != spec.hash():
            raise RuntimeError(f"{library} was built from spec {built[:12]}..., but the spec "
                               f"is {spec.hash()[:12]}...: rebuild with `hapgen build`")
        getattr(self.lib, f"{spec.name}_status_message").restype = ctypes.c_char_p
        self._Params = type(f"{spec.name}_params", (ctypes.Structure,),
                            {"_fields_": [(p.name, ctypes.c_double) for p in spec.params]})
        self._fns = {}
        dp = ctypes.POINTER(ctypes.c_double)
        for f in spec.functions:
            fn = getattr(self.lib, f"{spec.name}_{f.name}")
            fn.restype = ctypes.c_int
            fn.argtypes = [ctypes.POINTER(self._Params)] + [dp] * (len(f.inputs) + len(f.outputs))
            self._fns[f.name] = fn

    def params_struct(self, params=None):
        return self._Params(*self.param_vector(params))

    def call(self, function: str, *inputs, params=None):
        f = self.spec.function(function)
        ins = [np.ascontiguousarray(x) for x in self._inputs(f, inputs)]
        outs = [np.full(len(o.exprs), np.nan) for o in f.outputs]
        dp = ctypes.POINTER(ctypes.c_double)
        status = self._fns[function](ctypes.byref(self.params_struct(params)),
                                     *[a.ctypes.data_as(dp) for a in ins + outs])
        if status != 0:
            message = getattr(self.lib, f"{self.spec.name}_status_message")(status).decode()
            raise DomainError(f.name, status, message)
        return [x.reshape(o.shape) for x, o in zip(outs, f.outputs)]


class CasadiEvaluator(_Base):
    """CasADi Functions: ``route='load'`` reads the saved Functions, from ``casadi_dir`` (a
    directory of loose ``<model>_<f>_ca.casadi`` files) if given, else the model's archive
    as :mod:`hapgen.codegen.casadi_archive` finds it (the expansion in ``build_dir``, or
    ``generated/``); ``route='c'`` calls CasADi's generated C compiled into ``library``
    via ``casadi.external``."""

    def __init__(self, spec: ModelSpec, casadi_dir: Path | None = None, route: str = "load",
                 library: Path | None = None, build_dir: Path = BUILD):
        import casadi as ca

        super().__init__(spec)
        self.name = "CasADi Function.load" if route == "load" else "CasADi generated C"
        names = [f.name for f in spec.functions]
        if route == "load" and casadi_dir is None:
            self._fns = casadi_archive.load_functions(spec.name, names, build_dir)
        elif route == "load":
            self._fns = {f: ca.Function.load(str(Path(casadi_dir) /
                                                 casadi_archive.member_name(spec.name, f)))
                         for f in names}
        elif route == "c":
            if library is None:
                raise ValueError("route='c' needs the compiled CasADi library path")
            self._fns = {f: ca.external(f"{spec.name}_{f}_ca", str(library)) for f in names}
        else:
            raise ValueError(f"route must be 'load' or 'c', got {route!r}")

    def call(self, function: str, *inputs, params=None):
        f = self.spec.function(function)
        res = self._fns[function](*self._inputs(f, inputs), self.param_vector(params))
        res = res if isinstance(res, (list, tuple)) else [res]
        res = [np.array(r.full()) for r in res]
        if f.guards:
            self._raise_guard(f, res[-1].reshape(-1))
            res = res[:-1]
        return [r.reshape(o.shape) for r, o in zip(res, f.outputs)]
