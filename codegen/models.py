"""The registry of models: which derivation module builds each, and which source
files its generated code depends on (the staleness check hashes exactly these)."""
from __future__ import annotations

import importlib
from dataclasses import dataclass

COMMON_SOURCES = [
    "derivations/spec.py",
    "codegen/__init__.py",
    "codegen/c_backend.py",
    "codegen/casadi_backend.py",
    "codegen/casadi_archive.py",
    "codegen/generate.py",
    "codegen/templates/provenance.j2",
    "codegen/templates/model.h.j2",
    "codegen/templates/model.c.j2",
    "codegen/templates/models.cmake.j2",
    "codegen/templates/bench.c.j2",
]


_ROBOT_SOURCES = ("derivations/dh_robot.py", "derivations/dh_recursive.py",
                  "derivations/dh_links.py", "derivations/graph.py", "derivations/puma560.py",
                  "derivations/puma560_params.py", "derivations/puma560_params.toml")


@dataclass(frozen=True)
class ModelEntry:
    name: str
    module: str
    sources: tuple[str, ...]
    function: str = "derive"
    args: tuple = ()

    def derive(self):
        from hapgen.codegen import progress
        with progress.step(f"derive {self.name}"):   # in a worker of `hapgen regenerate`
            return getattr(importlib.import_module(self.module), self.function)(*self.args)

    def all_sources(self) -> list[str]:
        return list(self.sources) + COMMON_SOURCES


MODELS = {
    "dumbbell": ModelEntry("dumbbell", "hapgen.derivations.dumbbell",
                           ("derivations/dumbbell.py", "derivations/kane.py",
                            "derivations/graph.py", "derivations/dumbbell_identities.py",
                            "derivations/identities.py", "derivations/identity_core.py")),
    "torus": ModelEntry("torus", "hapgen.derivations.torus", ("derivations/torus.py",)),
    "puma560": ModelEntry("puma560", "hapgen.derivations.puma560", _ROBOT_SOURCES),
    "puma560_folded": ModelEntry("puma560_folded", "hapgen.derivations.puma560", _ROBOT_SOURCES,
                                 "derive_folded"),
}


_URDF_SOURCES = ("derivations/urdf_robot.py", "derivations/urdf_model.py",
                 "derivations/dynamics_derivatives.py", "derivations/rnea_derivatives.py",
                 "derivations/dh_robot.py",
                 "derivations/dh_recursive.py", "derivations/dh_links.py", "derivations/graph.py")


def urdf_models() -> dict:
    """The models of ``derivations/urdf_models.toml`` (``hapgen add-model``): NAME and, if
    the entry says folded, NAME_folded; each depends on its copy of the URDF."""
    import functools

    from hapgen.derivations import derivative_identities, identities, urdf_model
    from hapgen.codegen.paths import ROOT
    out = {}
    for name, entry in urdf_model.registry().items():
        sources = _URDF_SOURCES + ("derivations/derivative_identities.py",
                                   str(entry["urdf"].relative_to(ROOT)))
        out[name] = ModelEntry(name, "hapgen.derivations.urdf_model", sources, "derive", (name,))
        if entry["folded"]:
            out[f"{name}_folded"] = ModelEntry(f"{name}_folded", "hapgen.derivations.urdf_model",
                                               sources, "derive", (name, True))
        # their identity checks (the gate of `hapgen regenerate`, `hapgen verify`)
        for model in ((name, f"{name}_folded") if entry["folded"] else (name,)):
            identities.CHECKS.setdefault(model, functools.partial(
                derivative_identities.checks_of, name))
    return out


MODELS.update(urdf_models())


def get(name: str) -> ModelEntry:
    try:
        return MODELS[name]
    except KeyError:
        raise SystemExit(f"unknown model {name!r}; known models: {', '.join(MODELS)}") from None
