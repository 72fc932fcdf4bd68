"""CasADi's archive of a model (codegen/casadi_archive.py: the saved Functions and CasADi's
C): plain CMake expands it into the build directory, and again when it changes, and builds
CasADi's C from there; Python reads the expansion when it was made from the archive in
generated/ now, the archive itself otherwise; the Functions read either way agree with our
generated C."""
import hashlib
import shutil
import subprocess

import numpy as np
import pytest

from hapgen.codegen import casadi_archive, handle, models
from hapgen.codegen.paths import ROOT

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None, reason="needs CMake")

THETA = [0.3, -1.2]      # rad: a point of the torus' parameter patch


def _torus_position(fn, c_torus):
    """``fn`` (torus_position_ca) and our C at THETA: (CasADi's x, guard, our x)."""
    x, guard = fn(THETA, c_torus.param_vector(None))
    return np.array(x.full()).ravel(), np.array(guard.full()).ravel(), \
        c_torus.call("position", THETA)[0]


def _expanded_files(d):
    """Every file of an expansion but its stamp: name -> bytes."""
    return {p.name: p.read_bytes() for p in d.iterdir() if p.name != casadi_archive.STAMP}


def test_python_reads_the_archive_without_a_build(tmp_path, c_torus):
    """An empty build directory: the Function comes out of the archive, and agrees with
    our C to round-off."""
    assert casadi_archive.current_expansion("torus", tmp_path) is None
    x, guard, ours = _torus_position(handle.casadi_function("torus", "position", tmp_path),
                                     c_torus)
    assert np.all(guard > 0)
    assert np.max(np.abs(x - ours)) <= 1e-14 * np.max(np.abs(ours))


def test_the_build_expansion_is_every_archive(build_dir):
    """After `hapgen build` every model's expansion is current (CMake's file(SHA256) stamp
    equals hashlib's digest of the archive) and holds exactly the archive's members."""
    for model in models.MODELS:
        expanded = casadi_archive.current_expansion(model, build_dir)
        assert expanded == build_dir / "casadi" / model, model
        assert _expanded_files(expanded) == casadi_archive.read_members(casadi_archive.archive_path(model)), model


def test_a_current_expansion_is_read_and_a_stale_one_is_not(tmp_path, build_dir, c_torus):
    """A copy of the build's expansion with a broken file: read (the load fails) while its
    stamp matches the archive; with another stamp the archive is read instead."""
    mine = tmp_path / "casadi" / "torus"
    shutil.copytree(build_dir / "casadi" / "torus", mine)
    (mine / "torus_position_ca.casadi").write_text("not a CasADi Function")
    with pytest.raises(RuntimeError):
        handle.casadi_function("torus", "position", tmp_path)
    (mine / casadi_archive.STAMP).write_text("0" * 64)
    x, _, ours = _torus_position(handle.casadi_function("torus", "position", tmp_path),
                                 c_torus)
    assert np.max(np.abs(x - ours)) <= 1e-14 * np.max(np.abs(ours))


def test_a_function_not_in_the_archive_is_named(tmp_path):
    archive = casadi_archive.archive_path("torus")
    with pytest.raises(casadi_archive.ArchiveError,
                       match=f"{archive}: no member torus_no_such_ca.casadi"):
        handle.casadi_function("torus", "no_such", tmp_path)
    with pytest.raises(casadi_archive.ArchiveError, match="missing .run `hapgen regenerate`"):
        casadi_archive.read_members(tmp_path / "absent.tar.gz")


def test_plain_cmake_expands_the_archive_and_again_when_it_changes(tmp_path):
    """A copy of the project configured by plain CMake has the torus' Functions in
    <build>/casadi/torus; rewriting the archive (one member dropped, one changed) makes the
    next `cmake --build` re-run the configure step and replace the expansion."""
    src = tmp_path / "src"
    for d in ("generated", "runtime"):
        shutil.copytree(ROOT / d, src / d, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "CMakeLists.txt", src / "CMakeLists.txt")
    build = tmp_path / "build"
    archive = casadi_archive.archive_path("torus", src / "generated")

    def expansion():
        d = build / "casadi" / "torus"
        return _expanded_files(d), (d / casadi_archive.STAMP).read_text()

    r = subprocess.run(["cmake", "-S", str(src), "-B", str(build), "-DCMAKE_BUILD_TYPE=Debug",
                        "-DHAPGEN_WITH_CASADI=OFF", "-DHAPGEN_BUILD_EXAMPLES=OFF"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    members = casadi_archive.read_members(archive)
    assert expansion() == (members, hashlib.sha256(archive.read_bytes()).hexdigest())
    r = subprocess.run(["cmake", "--build", str(build), "--target", "hapgen_torus_casadi"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr

    del members["torus_frame_ca.casadi"]
    members["torus_position_ca.casadi"] += b"\n"
    # CasADi's C is rebuilt from the new expansion (its members carry mtime 0, older than
    # the object built above): a C that does not compile must fail the build
    members["torus_casadi.c"] += b"\n#error built from the new expansion\n"
    casadi_archive.write_archive(archive, members)
    r = subprocess.run(["cmake", "--build", str(build), "--target", "hapgen_torus"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert expansion() == (members, hashlib.sha256(archive.read_bytes()).hexdigest())
    r = subprocess.run(["cmake", "--build", str(build), "--target", "hapgen_torus_casadi"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "built from the new expansion" in r.stdout + r.stderr
