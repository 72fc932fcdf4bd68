"""Regeneration and the staleness check.

``regenerate`` derives each model, gates it on its identity checks, writes the
spec, renders C and CasADi from the spec JSON (never from live sympy objects),
and records everything in ``generated/MANIFEST.json``: the generator version,
the toolchain versions, the sha256 of every source file the model depends on,
the spec hash and the sha256 of every generated file.

``check`` compares a ``generated/`` tree with the manifest and the current
sources without re-deriving; ``check(deep=True)`` also regenerates into a
temporary directory and compares byte for byte.
"""
from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
import shutil
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from jinja2 import Environment, FileSystemLoader, StrictUndefined

from hapgen.derivations.spec import ModelSpec, canonical_json, readable_json, sha256_text

from hapgen.codegen import (GENERATOR, __version__, c_backend, casadi_archive, casadi_backend,
                            models)
from hapgen.codegen.paths import GENERATED, ROOT, TEMPLATES

MANIFEST = "MANIFEST.json"


def sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def toolchain_versions() -> dict:
    return {name: importlib.metadata.version(name) for name in ("sympy", "casadi", "jinja2")}


def _env() -> Environment:
    return Environment(loader=FileSystemLoader(str(TEMPLATES)), undefined=StrictUndefined,
                       keep_trailing_newline=True, trim_blocks=True, lstrip_blocks=True)


def provenance(spec_file: str, spec_hash: str, comment=("/*", " *", " */")) -> str:
    return _env().get_template("provenance.j2").render(
        comment_open=comment[0], comment_line=comment[1], comment_close=comment[2],
        generator=GENERATOR, version=__version__, spec_file=spec_file, spec_hash=spec_hash)


def spec_document(spec: ModelSpec) -> str:
    """The spec file: provenance fields beside the spec itself (only the latter is hashed)."""
    d = spec.to_dict()
    return readable_json({
        "generated_by": f"{GENERATOR} {__version__}",
        "note": "GENERATED FILE - DO NOT EDIT. Written by `hapgen regenerate` from the "
                "derivation; the C and CasADi code is rendered from the 'spec' field.",
        "spec_sha256": sha256_text(canonical_json(d)),
        "spec": d,
    })


def load_spec(path: Path) -> ModelSpec:
    doc = json.loads(path.read_text())
    digest = sha256_text(canonical_json(doc["spec"]))
    if digest != doc["spec_sha256"]:
        raise ValueError(f"{path}: spec_sha256 does not match the spec it holds")
    spec = ModelSpec.from_dict(doc["spec"])
    spec._hash = digest
    return spec


class GateError(Exception):
    """A model failed the identity checks that gate its emission."""


@dataclass
class ModelReport:
    name: str
    spec_hash: str
    seconds: float
    files: list[str]
    archive_members: dict[str, str]     # sha256 of each saved Function in the archive


def _emit_model(entry: models.ModelEntry, out: Path, verify: bool) -> ModelReport:
    t0 = time.perf_counter()
    spec = entry.derive()
    if verify:
        from hapgen.derivations import identities
        failures = [r for r in identities.check_model(entry.name, spec, backend="sympy",
                                                      n_points=identities.GATE_POINTS.get(
                                                          entry.name, identities.GATE_POINTS_DEFAULT))
                    if not r.passed]
        if failures:
            lines = "\n".join(f"  {r.identity}: residual {r.residual:.3e} > {r.tolerance:.1e}"
                              for r in failures)
            raise GateError(f"model {entry.name}: identity checks failed, nothing emitted:\n"
                            f"{lines}")
    mdir = out / entry.name
    mdir.mkdir(parents=True)
    spec_rel = f"generated/{entry.name}/{entry.name}.spec.json"
    spec_path = mdir / f"{entry.name}.spec.json"
    spec_path.write_text(spec_document(spec))

    # Everything below reads the spec file, not the live derivation.
    spec = load_spec(spec_path)
    h = spec.hash()
    for fname, text in c_backend.render(spec, h, spec_rel).items():
        (mdir / fname).parent.mkdir(parents=True, exist_ok=True)
        (mdir / fname).write_text(text)

    # CasADi's artefacts (the saved Functions and CasADi's C of them) go into one archive:
    # both are rendered by CasADi from the spec above, and compress 5-12x
    cadir = mdir / "casadi"
    cadir.mkdir()
    functions = casadi_backend.build_functions(spec)
    with tempfile.TemporaryDirectory() as tmp:
        saved = {}
        for fn in functions:           # Function.save writes only files
            fn.save(str(Path(tmp) / f"{fn.name()}.casadi"))
            saved[f"{fn.name()}.casadi"] = (Path(tmp) / f"{fn.name()}.casadi").read_bytes()
        base = f"{entry.name}_casadi"
        casadi_backend.generate_c(functions, base, tmp)
        for ext in ("c", "h"):
            body = (Path(tmp) / f"{base}.{ext}").read_text()
            saved[f"{base}.{ext}"] = (provenance(spec_rel, h) + body).encode()
        casadi_archive.write_archive(casadi_archive.archive_path(entry.name, out), saved)
    files = sorted(str(p.relative_to(out)) for p in mdir.rglob("*") if p.is_file())
    members = {n: hashlib.sha256(b).hexdigest() for n, b in sorted(saved.items())}
    return ModelReport(entry.name, h, time.perf_counter() - t0, files, members)


def _source_hashes(entry: models.ModelEntry) -> dict:
    return {src: sha256_file(ROOT / src) for src in entry.all_sources()}


def regenerate(names: list[str] | None = None, target: Path = GENERATED,
               verify: bool = True, force: bool = False) -> list[ModelReport]:
    """Regenerate the named models (default: all) into ``target`` and rewrite its manifest.

    A model whose sources and generated files match the manifest is skipped unless
    ``force``; the others are derived in parallel processes, one per model."""
    names = names or list(models.MODELS)
    target = Path(target)
    manifest = _read_manifest(target) or {"models": {}}
    if not force:
        names = [n for n in names if not _model_is_current(n, manifest, target)]
    reports = []
    with tempfile.TemporaryDirectory() as tmp:
        staging = Path(tmp)
        entries = [models.get(name) for name in names]
        workers = max(1, min(len(entries), os.cpu_count() or 1))
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(_emit_model, e, staging, verify) for e in entries]
            try:
                reports = [f.result() for f in futures]
            except GateError as err:
                raise SystemExit(str(err)) from None
        for entry in entries:
            _keep_equivalent_archive(entry.name, staging, target)
        for entry, report in zip(entries, reports):
            manifest["models"][entry.name] = {
                "spec_sha256": report.spec_hash,
                "sources": _source_hashes(entry),
                "files": {f: sha256_file(staging / f) for f in report.files},
                "casadi_archive_members": report.archive_members,
            }
        target.mkdir(parents=True, exist_ok=True)
        for name in names:
            shutil.rmtree(target / name, ignore_errors=True)
            shutil.copytree(staging / name, target / name)
    cmake = _env().get_template("models.cmake.j2").render(
        provenance=provenance("generated/MANIFEST.json", "(see MANIFEST.json)", ("#", "#", "#")),
        models=sorted(manifest["models"]))
    (target / "models.cmake").write_text(cmake)
    manifest.update({
        "generator": GENERATOR,
        "generator_version": __version__,
        "toolchain": toolchain_versions(),
        "note": "GENERATED FILE - DO NOT EDIT. Written by `hapgen regenerate`; read by "
                "`hapgen check`. The CasADi Functions' archives (*.casadi.tar.gz) carry "
                "their provenance here, with the sha256 of each member.",
        "files": {"models.cmake": sha256_file(target / "models.cmake")},
    })
    (target / MANIFEST).write_text(canonical_json(manifest))
    return reports


def _keep_equivalent_archive(model: str, staging: Path, target: Path) -> None:
    """If ``target`` already has ``model``'s CasADi archive with the very members just
    produced, keep its bytes: gzip output depends on the zlib build (zlib, zlib-ng), so
    another machine's archive of the same Functions may differ, and regeneration must not
    rewrite a file whose content is unchanged."""
    fresh, old = (casadi_archive.archive_path(model, d) for d in (staging, target))
    if not old.exists():
        return
    try:
        same = casadi_archive.read_members(old) == casadi_archive.read_members(fresh)
    except casadi_archive.ArchiveError:
        return
    if same:
        shutil.copyfile(old, fresh)


def _same_content(fresh: Path, committed: Path) -> bool:
    """Equal bytes; for a CasADi archive, equal members (see _keep_equivalent_archive)."""
    if not committed.exists():
        return False
    if fresh.read_bytes() == committed.read_bytes():
        return True
    if not fresh.name.endswith(casadi_archive.ARCHIVE_SUFFIX):
        return False
    try:
        return casadi_archive.read_members(fresh) == casadi_archive.read_members(committed)
    except casadi_archive.ArchiveError:
        return False


def _model_is_current(name: str, manifest: dict, target: Path) -> bool:
    m = manifest["models"].get(name)
    if m is None or manifest.get("generator_version") != __version__:
        return False
    if _source_hashes(models.get(name)) != m["sources"]:
        return False
    return all((target / f).exists() and sha256_file(target / f) == h
               for f, h in m["files"].items())


def _read_manifest(target: Path) -> dict | None:
    path = Path(target) / MANIFEST
    if not path.exists():
        return None
    return json.loads(path.read_text())


@dataclass
class Problem:
    file: str
    reason: str

    def __str__(self):
        return f"{self.file}: {self.reason}"


def check(target: Path = GENERATED, deep: bool = False) -> list[Problem]:
    """List every reason ``target`` is stale; empty means up to date."""
    target = Path(target)
    rel = _rel(target)
    manifest = _read_manifest(target)
    if manifest is None:
        return [Problem(f"{rel}/{MANIFEST}", "missing: run `hapgen regenerate`")]
    problems = []
    if manifest.get("generator_version") != __version__:
        problems.append(Problem("codegen/__init__.py",
                                f"generator version is {__version__}, generated/ was made by "
                                f"{manifest.get('generator_version')}"))
    listed = {MANIFEST} | set(manifest.get("files", {}))
    for name, entry in models.MODELS.items():
        m = manifest["models"].get(name)
        if m is None:
            problems.append(Problem(f"{rel}/{name}", "model missing from the manifest"))
            continue
        now = _source_hashes(entry)
        for src in sorted(set(now) | set(m["sources"])):
            if now.get(src) != m["sources"].get(src):
                problems.append(Problem(src, f"changed since {name} was generated"))
        listed |= set(m["files"])
    for f, digest in sorted(_all_listed_files(manifest).items()):
        path = target / f
        if not path.exists():
            problems.append(Problem(f"{rel}/{f}", "listed in the manifest but missing"))
        elif sha256_file(path) != digest:
            problems.append(Problem(f"{rel}/{f}", "differs from what was generated "
                                    "(edited by hand?)"))
    for name, m in sorted(manifest["models"].items()):
        problems += _archive_problems(target, rel, name, m)
    for path in sorted(p for p in target.rglob("*") if p.is_file()):
        f = str(path.relative_to(target))
        if f not in listed and "__pycache__" not in f:
            problems.append(Problem(f"{rel}/{f}", "not produced by the generator"))
    if deep and not problems:
        with tempfile.TemporaryDirectory() as tmp:
            fresh = Path(tmp) / "generated"
            regenerate(target=fresh, verify=False)
            for f in sorted(_all_listed_files(_read_manifest(fresh))):
                if not _same_content(fresh / f, target / f):
                    problems.append(Problem(f"{rel}/{f}", "differs from a fresh regeneration"))
    return problems


def _archive_problems(target: Path, rel: str, model: str, m: dict) -> list[Problem]:
    """Members of ``model``'s CasADi archive that are missing, changed or extra against the
    manifest (the archive's own hash is checked with the other files)."""
    expected = m.get("casadi_archive_members")
    archive = casadi_archive.archive_path(model, target)
    if expected is None or not archive.exists():
        return []                       # no record, or "listed but missing" already
    where = f"{rel}/{archive.relative_to(target)}"
    try:
        members = casadi_archive.read_members(archive)
    except casadi_archive.ArchiveError as err:
        return [Problem(where, err.reason)]
    problems = []
    for name in sorted(set(expected) | set(members)):
        if name not in members:
            problems.append(Problem(f"{where}:{name}", "missing from the archive"))
        elif name not in expected:
            problems.append(Problem(f"{where}:{name}", "in the archive but not produced by "
                                    "the generator"))
        elif hashlib.sha256(members[name]).hexdigest() != expected[name]:
            problems.append(Problem(f"{where}:{name}", "differs from what was generated "
                                    "(edited by hand?)"))
    return problems


def _all_listed_files(manifest: dict) -> dict:
    files = dict(manifest.get("files", {}))
    for m in manifest["models"].values():
        files.update(m["files"])
    return files


def _rel(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(ROOT))
    except ValueError:
        return str(path)
