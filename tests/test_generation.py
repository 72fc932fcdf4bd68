"""Regeneration is deterministic and matches the committed generated/ (golden files);
`hapgen check` detects every kind of staleness and passes again after regeneration."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import sympy as sp

from hapgen.codegen import casadi_archive, generate
from hapgen.codegen.paths import GENERATED, ROOT
from hapgen.derivations.spec import ModelSpec, _parse_expr, _srepr


def _copy_project(dest: Path) -> Path:
    """A second checkout: the sources and generated/, and a pyproject.toml so that hapgen,
    run in it, finds it (as git finds its repository)."""
    for d in ("derivations", "codegen", "runtime", "generated"):
        shutil.copytree(ROOT / d, dest / d, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", dest / "pyproject.toml")
    return dest


def python_env(tree: Path, **extra) -> dict:
    """The environment under which ``import hapgen.…`` loads the code of ``tree`` (not the
    installed checkout's): a package ``hapgen`` on PYTHONPATH whose subpackages are links
    to the tree's folders; PYTHONPATH comes before the installed package's finder."""
    shim = tree / ".pyshim" / "hapgen"
    if not shim.exists():
        shim.mkdir(parents=True)
        (shim / "__init__.py").write_text("")
        for d in ("derivations", "codegen", "runtime"):
            (shim / d).symlink_to(tree / d, target_is_directory=True)
    return {**os.environ, "PYTHONPATH": str(shim.parent), **extra}


def _hapgen(cwd: Path, *args, seed="0"):
    env = python_env(cwd, PYTHONHASHSEED=seed)
    return subprocess.run([sys.executable, "-m", "hapgen.codegen.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True)


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    return _copy_project(tmp_path_factory.mktemp("project"))


def _tree(d: Path) -> dict:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


# one model of each derivation path (closed form, Kane, DH recursion, URDF recursion),
# regenerated under a fixed hash seed below; the others by the golden check
SEED_MODELS = ["torus", "dumbbell", "puma560", "ur5"]


def _differing(fresh: Path, committed: Path, models) -> list[str]:
    """Files of ``models`` that differ between two generated/ trees (a CasADi archive by
    its members: gzip's bytes depend on the zlib build)."""
    files = sorted({str(p.relative_to(d)) for d in (fresh, committed)
                    for m in models for p in (d / m).rglob("*") if p.is_file()})
    return [f for f in files if not generate._same_content(fresh / f, committed / f)]


def test_committed_generated_code_is_a_fresh_regeneration(tmp_path):
    """Drake-style golden check: regenerating gives the committed bytes.  Every model is
    regenerated, the SEED_MODELS under a fixed hash seed by the test below, the others
    here; the fast check covers the manifest and every file's hash."""
    manifest = json.loads((GENERATED / "MANIFEST.json").read_text())
    where = (f"(toolchain when committed: {manifest['toolchain']}, now: "
             f"{generate.toolchain_versions()})")
    assert not generate.check(), where
    others = [m for m in manifest["models"] if m not in SEED_MODELS]
    generate.regenerate(others, target=tmp_path / "generated", verify=False)
    differing = _differing(tmp_path / "generated", GENERATED, others)
    assert not differing, f"differ from a fresh regeneration {where}: {differing}"


@pytest.mark.parametrize("model", ["torus", "dumbbell", "puma560"])
def test_spec_text_reads_back_to_the_tree_it_was_printed_from(model):
    """The spec's compact expression text (format 2) is exact: read back and printed again,
    every committed spec gives its own text, byte for byte (so the tree the backends render
    from is the tree the derivation wrote)."""
    doc = json.loads((GENERATED / model / f"{model}.spec.json").read_text())
    assert ModelSpec.from_dict(doc["spec"]).to_dict() == doc["spec"]


def test_spec_expression_text_is_exact_on_the_awkward_cases():
    x, y = sp.Symbol("q_0", real=True), sp.Symbol("m_1", real=True)
    cases = [sp.Integer(0), sp.Integer(-3), sp.Rational(-2, 7), sp.Float(0.1) + sp.Float(0.2) * x,
             sp.Float(1e300) - x**2, sp.Float(5e-324) * y, sp.Float("0.1", 30) * x,
             -sp.cos(x) * sp.Abs(y) / 3, sp.Max(x, y) - sp.Min(x, 2), sp.tanh(x / y) ** -2]
    for e in cases:
        text = _srepr(e)
        back = _parse_expr(text)
        assert sp.srepr(back) == sp.srepr(e), (e, text)
    # a double's Float is written as its shortest repr: the same 53 bits come back
    assert _parse_expr(_srepr(sp.Float(0.1) + sp.Float(0.2) * x)).args[0] == sp.Float(0.1)
    for bad in (sp.Symbol("beta", real=True), sp.Symbol("M", real=True), sp.Symbol("z")):
        with pytest.raises(ValueError, match="spec symbol"):
            _srepr(bad + 1)


def test_regeneration_is_deterministic_across_hash_seeds(project, tmp_path):
    """A regeneration under a fixed hash seed gives the committed bytes, which were made
    under another (random) seed; the golden check above regenerates the other models."""
    out = tmp_path / "seed12345"
    code = ("import sys; from pathlib import Path; from hapgen.codegen import generate; "
            f"generate.regenerate({SEED_MODELS!r}, target=Path({str(out)!r}), verify=False)")
    env = python_env(project, PYTHONHASHSEED="12345")
    subprocess.run([sys.executable, "-c", code], cwd=project, env=env, check=True)
    fresh = {f: b for f, b in _tree(out).items() if f.split("/")[0] in SEED_MODELS}
    committed = {f: b for f, b in _tree(project / "generated").items()
                 if f.split("/")[0] in SEED_MODELS}
    # per model: spec, C and header, bench, the archive of CasADi's C and Functions
    assert fresh.keys() == committed.keys() and len(fresh) == 5 * len(SEED_MODELS)
    assert not _differing(out, project / "generated", SEED_MODELS)


def test_every_generated_file_carries_provenance():
    manifest = json.loads((GENERATED / "MANIFEST.json").read_text())
    spec_hash = manifest["models"]["torus"]["spec_sha256"]
    for f in manifest["models"]["torus"]["files"]:
        path = GENERATED / f
        if path.suffix in (".c", ".h"):
            head = path.read_text()[:400]
            assert "GENERATED FILE - DO NOT EDIT" in head and spec_hash in head, f
            assert "hapgen 0.1.0" in head, f
        elif path.suffix == ".json":
            doc = json.loads(path.read_text())
            assert doc["spec_sha256"] == spec_hash and "GENERATED" in doc["note"]
        else:  # CasADi's archive: its C carries the header, its Functions the manifest's
            assert path.name == "torus_functions.casadi.tar.gz", f
            members = casadi_archive.read_members(path)
            for name in ("torus_casadi.c", "torus_casadi.h"):
                head = members[name].decode()[:400]
                assert "GENERATED FILE - DO NOT EDIT" in head and spec_hash in head, name
    assert "GENERATED FILE" in (GENERATED / "models.cmake").read_text()


def test_archive_holds_one_function_per_spec_function_as_the_manifest_records():
    """The archive's members are the spec's functions (one saved Function each, named
    <model>_<f>_ca.casadi) and CasADi's C of them, and hash to what the manifest records;
    no loose .casadi or CasADi C left."""
    import hashlib
    import tarfile
    manifest = json.loads((GENERATED / "MANIFEST.json").read_text())
    for model, m in manifest["models"].items():
        spec = json.loads((GENERATED / model / f"{model}.spec.json").read_text())["spec"]
        archive = GENERATED / model / "casadi" / f"{model}_functions.casadi.tar.gz"
        with tarfile.open(archive, "r:gz") as tar:
            members = {i.name: tar.extractfile(i).read() for i in tar.getmembers()}
            assert all(i.uid == i.gid == 0 and i.mtime == 0 and not i.uname and not i.gname
                       for i in tar.getmembers())
        assert sorted(members) == sorted([f"{model}_{f['name']}_ca.casadi"
                                          for f in spec["functions"]]
                                         + [f"{model}_casadi.c", f"{model}_casadi.h"])
        assert {n: hashlib.sha256(b).hexdigest() for n, b in members.items()} == \
            m["casadi_archive_members"]
        assert not list((GENERATED / model).rglob("*.casadi"))
        assert not list((GENERATED / model).rglob("*_casadi.[ch]"))


def test_archive_bytes_depend_only_on_the_members(tmp_path):
    """Written twice, members given in different orders, at different times: the same
    bytes; the gzip header carries no time (bytes 4-7) and no file name (flag bit 3)."""
    import time
    from hapgen.codegen import casadi_archive
    members = {"b_ca.casadi": b"bbbb" * 100, "a_ca.casadi": b"a" * 7}
    casadi_archive.write_archive(tmp_path / "one.tar.gz", members)
    time.sleep(1.1)
    casadi_archive.write_archive(tmp_path / "two.tar.gz", dict(reversed(members.items())))
    one = (tmp_path / "one.tar.gz").read_bytes()
    assert one == (tmp_path / "two.tar.gz").read_bytes()
    assert one[4:8] == b"\0\0\0\0" and not one[3] & 0x08
    assert casadi_archive.read_members(tmp_path / "one.tar.gz") == members
    with pytest.raises(ValueError, match="plain file name"):
        casadi_archive.write_archive(tmp_path / "bad.tar.gz", {"../x.casadi": b""})


def test_regenerating_twice_gives_the_same_archive(tmp_path):
    """Two regenerations of the torus into fresh trees: byte-identical archives, with the
    committed archive's members (its compressed bytes may come from another zlib)."""
    from hapgen.codegen import casadi_archive
    archives = []
    for run in ("first", "second"):
        generate.regenerate(["torus"], target=tmp_path / run, verify=False)
        archives.append(casadi_archive.archive_path("torus", tmp_path / run))
    assert archives[0].read_bytes() == archives[1].read_bytes()
    assert casadi_archive.read_members(archives[0]) == \
        casadi_archive.read_members(casadi_archive.archive_path("torus"))


def test_an_archive_compressed_by_another_zlib_is_kept_and_passes_the_deep_check(tmp_path):
    """gzip output depends on the zlib build (zlib-ng differs from zlib): an archive with the
    same members but other compressed bytes (here: level 1 instead of 9) is left as it is by
    a forced regeneration, and the deep check compares members, not bytes."""
    import gzip
    import io
    import tarfile

    from hapgen.codegen import casadi_archive
    target = tmp_path / "generated"
    generate.regenerate(["torus"], target=target, verify=False)
    archive = casadi_archive.archive_path("torus", target)
    members = casadi_archive.read_members(archive)
    raw = io.BytesIO()
    with tarfile.open(fileobj=raw, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for name in sorted(members):
            info = tarfile.TarInfo(name)
            info.size = len(members[name])
            tar.addfile(info, io.BytesIO(members[name]))
    other = gzip.compress(raw.getvalue(), compresslevel=1, mtime=0)
    assert other != archive.read_bytes()
    archive.write_bytes(other)
    manifest = json.loads((target / "MANIFEST.json").read_text())
    manifest["models"]["torus"]["files"]["torus/casadi/torus_functions.casadi.tar.gz"] = \
        generate.sha256_file(archive)          # as if committed from that machine
    (target / "MANIFEST.json").write_text(generate.canonical_json(manifest))
    generate.regenerate(["torus"], target=target, verify=False, force=True)
    assert archive.read_bytes() == other
    # (the tree holds the torus only: the other models are "missing", nothing else)
    assert [p for p in generate.check(target) if "model missing" not in p.reason] == []
    # the deep check's comparison: equal members pass, a changed member does not
    fresh = tmp_path / "fresh"
    generate.regenerate(["torus"], target=fresh, verify=False)
    assert generate._same_content(casadi_archive.archive_path("torus", fresh), archive)
    members["torus_frame_ca.casadi"] += b"\n"
    casadi_archive.write_archive(archive, members)
    assert not generate._same_content(casadi_archive.archive_path("torus", fresh), archive)


def _rewrite_archive(path: Path, edit) -> None:
    from hapgen.codegen import casadi_archive
    members = casadi_archive.read_members(path)
    edit(members)
    casadi_archive.write_archive(path, members)


ARCHIVE_EDITS = {
    "member missing": (lambda m: m.pop("torus_frame_ca.casadi"),
                       "torus_functions.casadi.tar.gz:torus_frame_ca.casadi: missing from "
                       "the archive"),
    "member edited": (lambda m: m.update({"torus_position_ca.casadi":
                                          m["torus_position_ca.casadi"] + b"\n"}),
                      "torus_functions.casadi.tar.gz:torus_position_ca.casadi: differs"),
    "member added": (lambda m: m.update({"torus_mine_ca.casadi": b"x"}),
                     "torus_functions.casadi.tar.gz:torus_mine_ca.casadi: in the archive "
                     "but not produced"),
}


@pytest.mark.parametrize("kind", list(ARCHIVE_EDITS))
def test_check_names_a_hand_edited_archive_and_its_member(project, kind):
    archive = project / "generated" / "torus" / "casadi" / "torus_functions.casadi.tar.gz"
    original = archive.read_bytes()
    edit, named = ARCHIVE_EDITS[kind]
    try:
        _rewrite_archive(archive, edit)
        r = _hapgen(project, "check")
        assert r.returncode != 0
        assert "generated/torus/casadi/torus_functions.casadi.tar.gz: differs" in r.stderr
        assert named in r.stderr
    finally:
        archive.write_bytes(original)
    assert _hapgen(project, "check").returncode == 0


def test_check_names_a_stale_or_unreadable_archive(project):
    """A truncated archive is named as unreadable (a stale one, of an earlier generation,
    differs as a hand-edited one does, above); loose .casadi files beside it, as the
    generator wrote them before the archive, are not the generator's any more."""
    cadir = project / "generated" / "torus" / "casadi"
    archive = cadir / "torus_functions.casadi.tar.gz"
    original = archive.read_bytes()
    try:
        archive.write_bytes(original[: len(original) // 2])
        r = _hapgen(project, "check")
        assert r.returncode != 0 and "torus_functions.casadi.tar.gz: not a readable" in r.stderr
        archive.write_bytes(original)
        (cadir / "torus_frame_ca.casadi").write_text("loose")
        r = _hapgen(project, "check")
        assert r.returncode != 0
        assert "generated/torus/casadi/torus_frame_ca.casadi: not produced" in r.stderr
    finally:
        archive.write_bytes(original)
        (cadir / "torus_frame_ca.casadi").unlink(missing_ok=True)
    assert _hapgen(project, "check").returncode == 0


EDITS = {
    "derivation": ("derivations/torus.py", "derivations/torus.py"),
    "template": ("codegen/templates/model.c.j2", "codegen/templates/model.c.j2"),
    "backend": ("codegen/c_backend.py", "codegen/c_backend.py"),
    "hand edit of generated C": ("generated/torus/torus.c", "generated/torus/torus.c"),
}


@pytest.mark.parametrize("kind", list(EDITS))
def test_check_names_the_stale_file_and_regenerate_fixes_it(project, kind):
    """Every kind of edit is named by `hapgen check`.  Regeneration after the edit is run
    for the derivation (one model, seconds); an edit of a template or backend makes every
    model stale, and regenerating all of them twice here would take minutes, so for those
    the test undoes the edit and checks that `check` passes again (the hashes are of the
    contents), which the regeneration paths above already cover."""
    edited, named = EDITS[kind]
    assert _hapgen(project, "check").returncode == 0
    path = project / edited
    original = path.read_text()
    regenerated = False
    try:
        path.write_text(original + ("\n# edited\n" if path.suffix == ".py" else
                                    "\n/* edited */\n" if path.suffix == ".c" else
                                    "\n{# edited #}\n"))
        r = _hapgen(project, "check")
        assert r.returncode != 0
        assert named in r.stderr
        if kind == "derivation":
            regenerated = True
            assert _hapgen(project, "regenerate", "--model", "torus").returncode == 0
            assert _hapgen(project, "check").returncode == 0, _hapgen(project, "check").stderr
    finally:
        path.write_text(original)
        if regenerated:
            assert _hapgen(project, "regenerate", "--model", "torus").returncode == 0
    assert _hapgen(project, "check").returncode == 0, _hapgen(project, "check").stderr


def test_check_reports_generator_version_and_stray_files(project):
    stray = project / "generated" / "torus" / "notes.txt"
    stray.write_text("hand-made")
    r = _hapgen(project, "check")
    stray.unlink()
    assert r.returncode != 0 and "generated/torus/notes.txt" in r.stderr
    init = project / "codegen" / "__init__.py"
    original = init.read_text()
    init.write_text(original.replace('__version__ = "0.1.0"', '__version__ = "0.1.1"'))
    try:
        r = _hapgen(project, "check")
        assert r.returncode != 0 and "generator version" in r.stderr
    finally:
        init.write_text(original)
    assert _hapgen(project, "check").returncode == 0


def test_regenerate_refuses_a_model_that_fails_its_identities(project):
    torus_py = project / "derivations" / "torus.py"
    original = torus_py.read_text()
    broken = original.replace("return (sp.eye(jv.rows) - jv * gram.inv() * jv.T)",
                              "return (sp.eye(jv.rows) - jv * jv.T)")
    assert broken != original
    torus_py.write_text(broken)
    try:
        before = _tree(project / "generated")
        r = _hapgen(project, "regenerate")
        assert r.returncode != 0 and "identity checks failed" in r.stderr
        assert _tree(project / "generated") == before
    finally:
        torus_py.write_text(original)
