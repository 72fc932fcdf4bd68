"""Shared fixtures: the generated code is built once per session with CMake."""
import numpy as np
import pytest

from hapgen.codegen import handle
from hapgen.derivations import identities


@pytest.fixture(scope="session")
def build_dir():
    return handle.build()


@pytest.fixture(scope="session")
def spec():
    return handle.spec("torus")


@pytest.fixture(scope="session")
def backends(build_dir):
    """sympy->numpy, generated C, CasADi Function.load, CasADi generated C."""
    return {ev.name: ev for ev in handle.evaluators("torus", build_dir, rebuild=False)}


@pytest.fixture(scope="session")
def c_torus(backends):
    return backends["generated C"]


@pytest.fixture(scope="session")
def samples():
    return identities.torus_samples(1000, seed=7)


def rel_err(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)
