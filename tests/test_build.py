"""The generated C builds cleanly as a CMake package that another project can
find_package; it is pure (no globals, no allocation) and usable from C and C++."""
import re
import subprocess

import numpy as np
import pytest

from hapgen.codegen.paths import GENERATED, ROOT

TORUS_C = GENERATED / "torus" / "torus.c"


@pytest.fixture(scope="module")
def installed(tmp_path_factory, build_dir):
    """`cmake --install` of the session's build into a fresh prefix."""
    prefix = tmp_path_factory.mktemp("install") / "prefix"
    subprocess.run(["cmake", "--install", str(build_dir), "--prefix", str(prefix)], check=True,
                   capture_output=True)
    return prefix


def test_installed_package_has_headers_libraries_and_config(installed):
    assert (installed / "include" / "hapgen" / "torus.h").exists()
    assert (installed / "include" / "hapgen" / "torus_casadi.h").exists()
    libs = {p.name for p in installed.rglob("libhapgen_*")}
    assert {"libhapgen_torus.so", "libhapgen_torus_casadi.so"} <= libs
    assert list(installed.rglob("hapgenConfig.cmake"))


def test_downstream_project_links_with_find_package(installed, tmp_path, c_torus):
    build = tmp_path / "build"
    subprocess.run(["cmake", "-S", str(ROOT / "tests" / "downstream"), "-B", str(build),
                    f"-DCMAKE_PREFIX_PATH={installed}", f"-DEXAMPLES={ROOT / 'runtime' / 'examples'}"],
                   check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True)
    env = {"LD_LIBRARY_PATH": str(installed / "lib")}
    out_c = subprocess.run([str(build / "demo_c")], check=True, capture_output=True, text=True,
                           env=env).stdout
    out_cpp = subprocess.run([str(build / "demo_cpp")], check=True, capture_output=True,
                             text=True, env=env).stdout
    # the programs print the nearest point of x_r = (0.10, 0.03, 0.25) m on the default torus
    theta = c_torus.call("closest_point", [0.10, 0.03, 0.25])[0]
    expected = np.array([np.arctan2(0.10, 0.25), np.arctan2(-0.03, np.hypot(0.10, 0.25) - 0.20)])
    assert np.allclose(theta, expected, atol=1e-15)
    for out in (out_c, out_cpp):
        printed = [float(v) for v in re.findall(r"theta = (\S+) (\S+) rad", out)[0]]
        assert np.allclose(printed, expected, atol=1e-6)
    assert "status 1" in out_cpp


@pytest.mark.parametrize("compiler,flags", [
    ("gcc", ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wshadow", "-Wconversion", "-Werror"]),
    ("g++", ["-x", "c++", "-std=c++17", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]),
])
def test_generated_c_compiles_without_warnings(tmp_path, compiler, flags):
    subprocess.run([compiler, *flags, "-O2", "-c", str(TORUS_C), "-o", str(tmp_path / "t.o")],
                   check=True)


def test_generated_code_has_no_globals_and_allocates_nothing(tmp_path):
    obj = tmp_path / "torus.o"
    subprocess.run(["gcc", "-O2", "-c", str(TORUS_C), "-o", str(obj)], check=True)
    symbols = subprocess.run(["nm", str(obj)], check=True, capture_output=True, text=True).stdout
    defined = [line.split() for line in symbols.splitlines() if len(line.split()) == 3]
    data = [s for s in defined if s[1] in "BbDdCcGgSs"]   # writable data or bss
    assert not data, f"mutable globals in generated code: {data}"
    undefined = {line.split()[-1] for line in symbols.splitlines() if line.split()[0] == "U"}
    assert undefined <= {"sin", "cos", "sincos", "atan2", "sqrt"}, undefined


def test_readme_c_example_is_the_built_example():
    readme = (ROOT / "README.md").read_text()
    example = (ROOT / "runtime" / "examples" / "torus_demo.c").read_text()
    assert example.strip() in readme
    assert len(example.strip().splitlines()) <= 16
