"""The pruned model as a ModelSpec, so that the generator emits it like any derived model.

Each kept polynomial of :mod:`hapgen.derivations.reduction` becomes a sympy expression
over monomials that are locals, each one variable times a shorter monomial (so the C
computes each product once), with the basis variables (sin, cos of each joint) as locals.
"""
from __future__ import annotations

import sympy as sp

from hapgen.derivations.joint_workspace import NJ
from hapgen.derivations.spec import FunctionSpec, ModelSpec, Output, Param
from hapgen.derivations.trig_polynomials import NVARS, exponents, float_poly, monomial_plan, var

_PREFIX = {"inertia": "h", "gravity": "g", "coriolis_vector": "c"}


def _function_spec(pm, pf) -> FunctionSpec:
    """One pruned function (a PrunedFunction of ``pm``, a PrunedModel) as a FunctionSpec:
    its kept polynomials over shared monomials, each built from its parent."""
    b, ws = pm.basis, pm.workspace
    pre = _PREFIX.get(pf.name, pf.name[:2])
    q = [sp.Symbol(f"q_{i}", real=True) for i in range(NJ)]
    qd = [sp.Symbol(f"qd_{i}", real=True) for i in range(NJ)]
    polys = [float_poly(e.kept) for e in pf.elements]
    used = sorted({m for p in polys for m in p})
    need = [False] * NVARS
    for m in used:
        for v, e in enumerate(exponents(m)):
            need[v] = need[v] or e > 0
    locals_: list = []
    var_sym: dict[int, sp.Expr] = {}
    for i in range(NJ):
        if not (need[i] or need[NJ + i]):
            continue
        if b.kind == "centred":
            d = sp.Symbol(f"{pre}d{i}", real=True)
            locals_.append((d, q[i] - sp.Float(b.centre(i), 17)))
            xs, ys = sp.sin(d), 1 - sp.cos(d)
        else:
            s, c = sp.sin(q[i]), sp.cos(q[i])
            small_s = b.kind == "angles" and b.small[i] == "s"
            xs, ys = (c, s) if small_s else (s, c)
        for v, e in ((i, xs), (NJ + i, ys)):
            if need[v]:
                sym = sp.Symbol(f"{pre}{'xy'[v // NJ]}{i}", real=True)
                locals_.append((sym, e))
                var_sym[v] = sym
    for i in range(NJ):
        var_sym[2 * NJ + i] = qd[i]
    mono_sym: dict[int, sp.Expr] = {0: sp.Integer(1)}
    for v, sym in var_sym.items():
        mono_sym[var(v)] = sym
    k = 0
    for m, parent, v in monomial_plan(used):
        if m in mono_sym:
            continue
        sym = sp.Symbol(f"{pre}m{k}", real=True)
        k += 1
        locals_.append((sym, mono_sym[parent] * var_sym[v]))
        mono_sym[m] = sym
    exprs, seen = [], {}
    for j, p in enumerate(polys):
        key = tuple(sorted(p.items()))
        if not p:
            exprs.append(sp.Integer(0))
            continue
        if key in seen:                      # H is symmetric: emit each entry once
            exprs.append(seen[key])
            continue
        e = sp.Add(*[sp.Float(c, 17) * mono_sym[m] for m, c in sorted(p.items())])
        if isinstance(e, sp.Symbol) or e.is_Number:
            exprs.append(e)
            continue
        sym = sp.Symbol(f"{pre}e{j}", real=True)
        locals_.append((sym, e))
        seen[key] = sym
        exprs.append(sym)
    o = pf.output
    tol_txt = f"{pf.tol:.3g} {o.unit}" if pf.tol > 0 else "0 (every term kept)"
    doc = (f"{pf.full.doc} Pruned: terms whose summed bound over the workspace is <= "
           f"{tol_txt} dropped ({pf.n_kept} of {pf.n_terms} terms kept); default "
           "parameters baked in.")
    return FunctionSpec(pf.name, doc, pf.full.equations, list(pf.full.inputs),
                        [Output(o.name, o.shape, o.unit, o.doc + f"; |error| <= {tol_txt} "
                                "over the workspace", exprs)],
                        [], locals_)


def pruned_spec(pm) -> ModelSpec:
    """The pruned functions as a ModelSpec (``puma560_pruned``): same names, inputs and
    outputs as the full spec; every parameter baked in (the struct holds one informational
    field, ``tol``, that the functions do not read)."""
    ws = pm.workspace
    box = "; ".join(f"q{i + 1} in [{ws.lo[i]:.4g}, {ws.hi[i]:.4g}]" for i in range(NJ))
    qd = ", ".join(f"{v:g}" for v in ws.qd_max)
    tol = pm.tol if not isinstance(pm.tol, dict) else max(pm.tol.values())
    kind = "relative to each output's max over the workspace" if pm.relative else \
        "absolute, in each output's units"
    doc = (f"PUMA 560 dynamics pruned to a workspace by accuracy: {box} rad; |qd_i| <= "
           f"[{qd}] rad/s. Valid for the DEFAULT parameters of {pm.full_spec.name} only; "
           f"within the box |pruned - full| <= tol ({kind}) for every output element; "
           f"outside it nothing is claimed. Basis: {pm.basis.describe()}.")
    source = (f"{pm.full_spec.name} spec {pm.full_spec.hash()[:12]} pruned by "
              "derivations/reduction.py")
    params = [Param("tol", "output units" if not pm.relative else "1",
                    "tolerance this model was pruned to (informational: the functions do "
                    "not read it)", float(tol))]
    return ModelSpec(pm.name, doc, source, params,
                     [_function_spec(pm, pm.functions[fn]) for fn in pm.functions])
