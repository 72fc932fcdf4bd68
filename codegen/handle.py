"""Build the generated C with CMake and load it into Python.

    >>> from hapgen.codegen import handle
    >>> torus = handle.load("torus")              # builds if needed
    >>> theta, = torus.call("closest_point", [0.1, 0.03, 0.25])
    >>> frame = handle.casadi_function("torus", "frame")   # a casadi.Function

``load`` returns a :class:`hapgen.codegen.evaluate.CEvaluator` on the compiled shared
library, which refuses a library built from a different spec than the one in
``generated/``.
"""
from __future__ import annotations

import contextlib
import fcntl
import re
import shutil
import subprocess
import sys
from pathlib import Path

from hapgen.codegen import casadi_archive, progress

from hapgen.codegen.evaluate import CasadiEvaluator, CEvaluator, SympyEvaluator
from hapgen.codegen.generate import load_spec
from hapgen.codegen.paths import BUILD, GENERATED, ROOT


LOCK_NAME = ".hapgen-build.lock"


@contextlib.contextmanager
def build_lock(build_dir: Path):
    """Hold the build directory for one CMake run at a time: two builds in one directory
    at once (two `hapgen` commands, parallel test workers) would race on the same object
    files and CMake cache.  A second caller waits here, then finds its targets built."""
    build_dir = Path(build_dir)
    build_dir.mkdir(parents=True, exist_ok=True)
    with open(build_dir / LOCK_NAME, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)        # released when the file is closed
        yield


def build(build_dir: Path = BUILD, build_type: str = "Release", quiet: bool | None = None,
          targets: list[str] | None = None) -> Path:
    """Configure and build the CMake project (incremental; only ``targets`` if given, e.g.
    ["hapgen_ur5", "hapgen_ur5_casadi"]); return the build directory.  CMake's output goes
    to stderr with ``hapgen -v`` (or ``quiet=False``); otherwise one line per step that
    takes a while (:mod:`hapgen.codegen.progress`), and the tail of the output if it fails
    (:class:`subprocess.CalledProcessError`)."""
    build_dir = Path(build_dir)
    generator = ["-G", "Ninja"] if shutil.which("ninja") else []
    if not shutil.which("cmake"):
        raise SystemExit("cmake is not on PATH: install CMake >= 3.18 to build the generated C")
    show = progress.level() >= progress.VERBOSE if quiet is None else not quiet
    only = ["--target", *targets] if targets else []
    what = f"{len(targets)} target(s)" if targets else "all targets"
    with build_lock(build_dir):
        if not (build_dir / "CMakeCache.txt").exists():
            with progress.step(f"cmake configure {build_dir}"):
                _cmake(["cmake", "-S", str(ROOT), "-B", str(build_dir), *generator,
                        f"-DCMAKE_BUILD_TYPE={build_type}"], show)
        with progress.step(f"cmake build {what}") as st:
            lines = _cmake(["cmake", "--build", str(build_dir), *only], show)
            done = compile_steps(lines)
            st.note = f"{done} build steps" if done else "up to date"
    return build_dir


_NINJA_STEP = re.compile(r"^\[(\d+)/(\d+)\] ")                  # [12/80] Building C ...
_MAKE_STEP = re.compile(r"^\[\s*\d+%\] (Building|Linking) ")     # [ 45%] Building C ...


def compile_steps(lines: list[str]) -> int:
    """How many compile and link steps a ``cmake --build`` output shows (Ninja or Make)."""
    return sum(1 for line in lines if _NINJA_STEP.match(line) or _MAKE_STEP.match(line))


def _cmake(cmd: list[str], show: bool) -> list[str]:
    """Run a CMake command, its output (stdout and stderr) echoed to stderr if ``show``;
    return the output lines.  On failure print the last 40 lines (unless shown already)
    and raise CalledProcessError."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    for line in proc.stdout:
        lines.append(line.rstrip("\n"))
        if show:
            sys.stderr.write(line)
            sys.stderr.flush()
    if proc.wait():
        if not show:
            sys.stderr.write("\n".join(lines[-40:]) + "\n")
        raise subprocess.CalledProcessError(proc.returncode, cmd)
    return lines


def library(model: str, variant: str = "", build_dir: Path = BUILD) -> Path:
    path = Path(build_dir) / f"libhapgen_{model}{variant}.so"
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist: run `hapgen build`")
    return path


def spec(model: str, generated: Path = GENERATED):
    return load_spec(Path(generated) / model / f"{model}.spec.json")


def load(model: str, build_dir: Path = BUILD, rebuild: bool = True) -> CEvaluator:
    """The compiled generated C of ``model`` as a Python callable object."""
    if rebuild:
        build(build_dir)
    return CEvaluator(spec(model), library(model, "", build_dir))


def evaluators(model: str, build_dir: Path = BUILD, rebuild: bool = True) -> list:
    """Every backend of ``model``: sympy, our C, CasADi (loaded) and CasADi's C."""
    if rebuild:
        build(build_dir)
    s = spec(model)
    return [
        SympyEvaluator(s),
        CEvaluator(s, library(model, "", build_dir)),
        CasadiEvaluator(s, route="load", build_dir=build_dir),
        CasadiEvaluator(s, route="c", library=library(model, "_casadi", build_dir)),
    ]


def casadi_function(model: str, function: str, build_dir: Path = BUILD):
    """The saved CasADi Function ``<model>_<function>_ca`` (a ``casadi.Function``): from
    the build's expansion of ``generated/<model>/casadi/<model>_functions.casadi.tar.gz``
    if it is current, else from the archive itself; no build needed."""
    return casadi_archive.load_function(model, function, build_dir)
