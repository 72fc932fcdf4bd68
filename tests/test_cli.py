"""The ``hapgen`` command line (issue 13, part 4): a bad argument, file or address ends in
one line naming it and a failing exit, never a traceback or a false pass; ``build`` and
``run`` refuse a stale generated/ unless --allow-stale."""
import json
import subprocess
import sys

import pytest

from hapgen.codegen import cli, generate
from hapgen.runtime import scene
from hapgen.codegen.paths import ROOT


def hapgen(*argv, timeout=120):
    """The CLI in a fresh interpreter (as a user runs it)."""
    return subprocess.run([sys.executable, "-m", "hapgen.codegen.cli", *argv], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def assert_one_line_error(p, *words):
    """Failing exit, no traceback, the last stderr line an error naming every word."""
    assert p.returncode != 0, p.stdout[-300:]
    assert "Traceback" not in p.stderr, p.stderr[-800:]
    last = p.stderr.strip().splitlines()[-1]
    assert "error" in last, last
    for w in words:
        assert w in last, (w, last)


# argparse-level range checks: refused before any work is done
@pytest.mark.parametrize("argv, words", [
    (["drift", "--mode", "nope"], ["--mode", "nope"]),
    (["drift", "--step", "0"], ["--step", "> 0"]),
    (["drift", "--duration", "-1"], ["--duration", "> 0"]),
    (["drift", "--duration", "nan"], ["--duration", "finite"]),
    (["drift", "--duration", "0.01", "--step", "0.1"], ["--step", "--duration"]),
    (["bench", "--reps", "0"], ["--reps", ">= 1"]),
    (["stability", "--rate", "0"], ["--rate", ">= 1"]),
    (["verify", "--backend", "nope"], ["--backend", "nope"]),
    (["verify", "--points", "0"], ["--points", ">= 1"]),
    (["prune", "--tol", "-1"], ["--tol", ">= 0"]),
    (["prune", "--points", "0"], ["--points"]),
])
def test_bad_option_is_one_line_naming_it(argv, words):
    p = hapgen(*argv)
    assert p.returncode == 2
    assert_one_line_error(p, *words)


def test_run_on_a_directory_or_unwritable_out(tmp_path):
    p = hapgen("run", "runtime/scenes")
    assert_one_line_error(p, "is a directory")
    p = hapgen("run", "--out", "/proc/x")
    assert_one_line_error(p, "/proc/x", "cannot be written")


def test_prune_with_a_missing_scene():
    p = hapgen("prune", "--scene", "missing.toml")
    assert_one_line_error(p, "missing.toml")


def test_unreachable_scheduler_is_one_line(tmp_path):
    p = hapgen("wall-map", "--scheduler", "nope://x", "--out", str(tmp_path))
    assert_one_line_error(p, "Dask scheduler", "nope://x")


# -- generated/: a corrupt manifest and the staleness gate ------------------------------------

@pytest.fixture
def fake_generated(tmp_path, monkeypatch):
    """generated/ pointed at a temporary directory (the real one is never touched)."""
    monkeypatch.setattr(generate, "GENERATED", tmp_path)
    return tmp_path


@pytest.mark.parametrize("text", ['{"models": {"torus": {"sour', "[]", '{"models": 3}',
                                  '{"models": {"torus": {}}}', "\xff\xfe"])
def test_corrupt_manifest_is_one_problem_naming_it(fake_generated, text, capsys):
    (fake_generated / generate.MANIFEST).write_bytes(text.encode("latin-1"))
    problems = cli.check_generated()
    assert len(problems) == 1 and problems[0].file == "generated/MANIFEST.json"
    assert "hapgen regenerate" in problems[0].reason
    assert cli.main(["check"]) == 1
    assert "MANIFEST.json" in capsys.readouterr().err


STALE = [generate.Problem("generated/torus/torus.c", "differs from what was generated "
                          "(edited by hand?)")]


def test_build_refuses_a_stale_generated_naming_the_file(monkeypatch, capsys):
    monkeypatch.setattr(generate, "check", lambda deep=False: STALE)
    built = []
    import hapgen.codegen.handle
    monkeypatch.setattr(hapgen.codegen.handle, "build", lambda **kw: built.append(kw) or ROOT)
    assert cli.main(["build"]) == 2
    err = capsys.readouterr().err
    assert "generated/torus/torus.c" in err and "--allow-stale" in err and not built
    assert cli.main(["build", "--allow-stale"]) == 0
    assert "warning" in capsys.readouterr().err and built


def short_scene(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text('[scene]\nname = "short"\nduration = 0.05\n[outputs]\nplots = false\n')
    return path


def test_run_refuses_a_stale_generated_after_regenerating_missing_models(
        monkeypatch, tmp_path, capsys):
    """The gate runs after the missing models are regenerated (a fresh clone without
    generated/ still runs) and before anything is built."""
    order = []
    monkeypatch.setattr(scene, "ensure_models", lambda names: order.append("ensure"))
    monkeypatch.setattr(generate, "check", lambda deep=False: order.append("check") or STALE)
    monkeypatch.setattr(scene, "build_servo", lambda **kw: order.append("build"))
    assert cli.main(["run", str(short_scene(tmp_path)), "--out", str(tmp_path / "o")]) == 2
    assert order == ["ensure", "check"]
    err = capsys.readouterr().err
    assert "generated/torus/torus.c" in err and "--allow-stale" in err


def test_run_with_allow_stale_warns_and_runs(monkeypatch, tmp_path, capsys, build_dir):
    monkeypatch.setattr(generate, "check", lambda deep=False: STALE)
    code = cli.main(["run", str(short_scene(tmp_path)), "--out", str(tmp_path / "o"),
                     "--allow-stale"])
    assert code == 0
    assert "warning: generated/ is stale" in capsys.readouterr().err
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["status"] == "ok"


def test_verify_with_nothing_to_check_is_not_a_pass(monkeypatch, capsys):
    """0 checks (every backend filtered out) is an error, not '0 hold, 0 do not'."""
    import hapgen.codegen.handle
    monkeypatch.setattr(generate, "check", lambda deep=False: [])
    monkeypatch.setattr(hapgen.codegen.handle, "build", lambda **kw: ROOT)
    monkeypatch.setattr(hapgen.codegen.handle, "evaluators", lambda model, rebuild=False: [])
    assert cli.main(["verify", "--no-symbolic", "--model", "torus"]) == 2
    assert "no identity checks ran" in capsys.readouterr().err
