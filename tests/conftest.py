"""Shared fixtures: the generated code is built once per session with CMake (by the first
parallel worker that needs it; the others wait on the build directory's lock, then find it
built).  Tests marked ``real_clock`` run alone on the machine, see below."""
import fcntl
import tempfile
from pathlib import Path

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


# With parallel workers (pytest-xdist, `-n`) every test shares the machine, and a test marked
# real_clock (tests/test_realtime.py: a 1 kHz loop judged on its own deadlines) has it to
# itself: it waits for the running tests to end and no other test starts until it has.  A
# readers-writer lock of two files: the gate is held shared only while a test enters, so an
# exclusive holder of the gate lets the tests already running finish and keeps new ones out.
@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    worker = getattr(item.config, "workerinput", None)
    if worker is None:                          # one process: nothing runs beside the test
        return (yield)
    # the run's temporary root (the workers' basetemps are popen-gwN in it; pytest keeps
    # the last three), else a name of this run's own in the system's temporary folder
    basetemp = item.config.option.basetemp
    stem = (Path(basetemp).parent / "machine" if basetemp else
            Path(tempfile.gettempdir()) / f"hapgen-tests-{worker['testrunuid']}")
    alone = item.get_closest_marker("real_clock") is not None
    with open(f"{stem}.gate", "a") as gate, open(f"{stem}.machine", "a") as machine:
        fcntl.flock(gate, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
        fcntl.flock(machine, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
        if not alone:
            fcntl.flock(gate, fcntl.LOCK_UN)
        return (yield)                          # both released when the files close
