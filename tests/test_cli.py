"""The ``hapgen`` command line (issue 13, part 4): a bad argument, file or address ends in
one line naming it and a failing exit, never a traceback or a false pass; ``build`` and
``run`` refuse a stale generated/ unless --allow-stale."""
import json
import os
import subprocess
import sys

import pytest

from hapgen.codegen import cli, generate
from hapgen.runtime import scene
from hapgen.codegen.paths import ROOT


def hapgen(*argv, timeout=120, cwd=ROOT):
    """The CLI in a fresh interpreter (as a user runs it), at the default verbosity unless
    -q/-v is given."""
    env = {k: v for k, v in os.environ.items() if k not in ("HAPGEN_VERBOSITY", "HAPGEN_ROOT")}
    return subprocess.run([sys.executable, "-m", "hapgen.codegen.cli", *argv], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, env=env)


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


def test_a_failed_build_is_one_error_line_not_a_traceback(monkeypatch, capsys):
    """A compiler or CMake failure (here: CMake's build step exiting 1) ends with exit 2 and
    one line naming the command, after CMake's own output."""
    import subprocess
    import hapgen.codegen.handle
    monkeypatch.setattr(generate, "check", lambda deep=False: [])

    def failing_build(**kw):
        raise subprocess.CalledProcessError(1, ["cmake", "--build", str(ROOT / "build")])
    monkeypatch.setattr(hapgen.codegen.handle, "build", failing_build)
    assert cli.main(["build"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert f"hapgen build: error: `cmake --build {ROOT / 'build'}` failed with exit status 1" in err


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


# -- verbosity and the checkout -----------------------------------------------------------

def test_quiet_default_verbose_on_a_quick_command():
    """-q: nothing on stderr; default: the checkout line; -v: more than that; the same
    stdout (the result) at every level, with the option before or after the command."""
    quiet, quiet_after = hapgen("-q", "check"), hapgen("check", "--quiet")
    default, verbose = hapgen("check"), hapgen("check", "-v")
    for p in (quiet, quiet_after, default, verbose):
        assert p.returncode == 0, p.stderr[-500:]
    assert quiet.stderr == "" and quiet_after.stderr == ""
    assert default.stderr.splitlines()[0].startswith(f"hapgen: checkout {ROOT}")
    assert len(verbose.stderr.splitlines()) > len(default.stderr.splitlines())
    assert default.stderr.splitlines()[0] in verbose.stderr
    assert quiet.stdout == quiet_after.stdout == default.stdout == verbose.stdout != ""


def test_quiet_and_verbose_together_is_an_error():
    p = hapgen("-q", "check", "-v")
    assert p.returncode == 2
    assert_one_line_error(p, "-q/--quiet", "-v/--verbose")


def test_outside_a_checkout_exits_2_naming_the_directory(tmp_path):
    p = hapgen("check", cwd=tmp_path)
    assert p.returncode == 2
    assert_one_line_error(p, str(tmp_path), "not inside a hapgen checkout")
    assert p.stdout == ""


def test_from_a_subdirectory_it_finds_the_checkout():
    p = hapgen("check", cwd=ROOT / "runtime" / "scenes")
    assert p.returncode == 0, p.stderr[-500:]
    assert f"hapgen: checkout {ROOT}" in p.stderr


def test_progress_levels_of_a_step(capsys, monkeypatch):
    """A step's line: with -v always (start and end), by default only when it was slow,
    never with -q; a sub-step only with -v."""
    from hapgen.codegen import progress
    monkeypatch.setattr(progress, "SLOW", 0.0)      # every step counts as slow
    seen = {}
    for name, lvl in (("quiet", progress.QUIET), ("normal", progress.NORMAL),
                      ("verbose", progress.VERBOSE)):
        with progress.level_set(lvl):
            with progress.step("outer") as st:
                st.note = "3 things"
                with progress.step("inner", sub=True):
                    pass
        seen[name] = capsys.readouterr().err.splitlines()
    assert seen["quiet"] == []
    assert len(seen["normal"]) == 1 and seen["normal"][0].startswith("hapgen: outer (3 things): ")
    assert [ln for ln in seen["verbose"] if ln.endswith("...")] == ["hapgen: outer ...",
                                                                    "hapgen: inner ..."]
    assert any(ln.startswith("hapgen: inner: ") for ln in seen["verbose"])
    monkeypatch.setattr(progress, "SLOW", 1e9)      # nothing is slow: no line by default
    with progress.level_set(progress.NORMAL), progress.step("fast"):
        pass
    assert capsys.readouterr().err == ""


def test_build_output_counts_compile_steps():
    """Ninja's and Make's progress lines, as CMake prints them."""
    from hapgen.codegen.handle import compile_steps
    ninja = ["[1/3] Building C object CMakeFiles/a.dir/a.c.o", "warning: x",
             "[2/3] Building C object CMakeFiles/b.dir/b.c.o", "[3/3] Linking C shared library liba.so"]
    make = ["[ 50%] Building C object CMakeFiles/a.dir/a.c.o", "[100%] Linking C shared library liba.so",
            "[100%] Built target a"]
    assert compile_steps(ninja) == 3 and compile_steps(make) == 2
    assert compile_steps(["ninja: no work to do."]) == 0


def test_runtime_commands_are_registered_by_the_runtime():
    """codegen/cli.py assembles runtime/cli.py's commands; each keeps its options."""
    import argparse

    from hapgen.runtime import cli as runtime_cli
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command")
    runtime_cli.add_commands(sub)
    assert {"run", "drift", "stability", "wall-map", "integrators", "prune"} <= set(sub.choices)
    args = p.parse_args(["drift", "--duration", "0.5", "--mode", "free"])
    assert args.fn is runtime_cli.cmd_drift and args.validate(args) is None
    assert args.step == list(runtime_cli.DRIFT_STEPS)


def test_ci_runs_the_readme_commands():
    """.ci/run runs the README's two commands (the main job and the tests) verbatim."""
    import re
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## The two commands"):]
    blocks = re.findall(r"```sh\n(.*?)\n```", section, re.S)[:2]
    assert len(blocks) == 2 and all("python3 -m venv .venv" in b for b in blocks)
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    for block in blocks:
        assert block.strip() in ci, block
    assert "python3 -m pytest" in blocks[1] and blocks[0].endswith("hapgen run")
