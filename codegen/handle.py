"""Build the generated C with CMake and load it into Python.

    >>> from hapgen.codegen import handle
    >>> torus = handle.load("torus")              # builds if needed
    >>> theta, = torus.call("closest_point", [0.1, 0.03, 0.25])

``load`` returns a :class:`hapgen.codegen.evaluate.CEvaluator` on the compiled shared
library, which refuses a library built from a different spec than the one in
``generated/``.
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from hapgen.codegen.evaluate import CasadiEvaluator, CEvaluator, SympyEvaluator
from hapgen.codegen.generate import load_spec
from hapgen.codegen.paths import BUILD, GENERATED, ROOT


def build(build_dir: Path = BUILD, build_type: str = "Release", quiet: bool = True,
          targets: list[str] | None = None) -> Path:
    """Configure and build the CMake project (incremental; only ``targets`` if given, e.g.
    ["hapgen_ur5", "hapgen_ur5_casadi"]); return the build directory."""
    build_dir = Path(build_dir)
    generator = ["-G", "Ninja"] if shutil.which("ninja") else []
    if not shutil.which("cmake"):
        raise SystemExit("cmake is not on PATH: install CMake >= 3.16 to build the generated C")
    out = subprocess.DEVNULL if quiet else None
    if not (build_dir / "CMakeCache.txt").exists():
        subprocess.run(["cmake", "-S", str(ROOT), "-B", str(build_dir), *generator,
                        f"-DCMAKE_BUILD_TYPE={build_type}"], check=True, stdout=out)
    only = ["--target", *targets] if targets else []
    subprocess.run(["cmake", "--build", str(build_dir), *only], check=True, stdout=out)
    return build_dir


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
    casadi_dir = GENERATED / model / "casadi"
    return [
        SympyEvaluator(s),
        CEvaluator(s, library(model, "", build_dir)),
        CasadiEvaluator(s, casadi_dir, "load"),
        CasadiEvaluator(s, casadi_dir, "c", library(model, "_casadi", build_dir)),
    ]
