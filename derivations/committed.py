"""The model specs committed in generated/: what the derivations emitted last, hash-checked.

Comparisons that need a model's expressions but not a fresh derivation (the errata: the
minutes of Kane's method or of the PUMA's recursion saved) read them here, without the
code generator.  The directory is generated/ of the checkout this code is in, beside
derivations/ (``hapgen`` itself uses the checkout of the current directory,
:mod:`hapgen.codegen.paths`; the two are the same checkout when the code runs from it).
"""
from __future__ import annotations

import json
from pathlib import Path

from hapgen.derivations.spec import ModelSpec, canonical_json, sha256_text

GENERATED = Path(__file__).resolve().parents[1] / "generated"


def spec_document(model: str, generated: Path = GENERATED) -> dict:
    """The spec of ``model`` as the dict in generated/<model>/<model>.spec.json, after
    checking it against the spec_sha256 stored with it (ValueError if it does not match)."""
    path = Path(generated) / model / f"{model}.spec.json"
    doc = json.loads(path.read_text())
    if sha256_text(canonical_json(doc["spec"])) != doc["spec_sha256"]:
        raise ValueError(f"{path}: spec_sha256 does not match the spec it holds")
    return doc["spec"]


def spec(model: str, generated: Path = GENERATED) -> ModelSpec:
    """The committed spec of ``model`` (hash-checked) as a ModelSpec."""
    return ModelSpec.from_dict(spec_document(model, generated))
