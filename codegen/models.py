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
    "codegen/generate.py",
    "codegen/templates/provenance.j2",
    "codegen/templates/model.h.j2",
    "codegen/templates/model.c.j2",
    "codegen/templates/models.cmake.j2",
]


@dataclass(frozen=True)
class ModelEntry:
    name: str
    module: str
    sources: tuple[str, ...]

    def derive(self):
        return importlib.import_module(self.module).derive()

    def all_sources(self) -> list[str]:
        return list(self.sources) + COMMON_SOURCES


MODELS = {
    "torus": ModelEntry("torus", "derivations.torus", ("derivations/torus.py",)),
}


def get(name: str) -> ModelEntry:
    try:
        return MODELS[name]
    except KeyError:
        raise SystemExit(f"unknown model {name!r}; known models: {', '.join(MODELS)}") from None
