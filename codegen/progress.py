"""Progress of hapgen's long steps, on stderr, at one of three levels.

- ``QUIET`` (``hapgen -q``): nothing but errors, warnings and the command's result;
- ``NORMAL`` (default): one line per step that took at least :data:`SLOW` seconds, with
  its elapsed time (and the run's progress bar);
- ``VERBOSE`` (``hapgen -v``): every step when it starts and ends, and the sub-steps
  (CMake's and the compiler's output, each group of identities).

The level lives in the environment (:data:`ENV`), so that the worker processes of
``hapgen regenerate`` and the library used from Python (``handle.load``) follow it.
stdout is never written here: a command's result is the same at every level.
"""
from __future__ import annotations

import contextlib
import os
import sys
import time

QUIET, NORMAL, VERBOSE = 0, 1, 2
ENV = "HAPGEN_VERBOSITY"
SLOW = 2.0      # s: a step at least this long gets its line at the default level


def level() -> int:
    """The current level (``NORMAL`` unless set, or if ``HAPGEN_VERBOSITY`` is not 0-2)."""
    value = os.environ.get(ENV, "")
    return int(value) if value in ("0", "1", "2") else NORMAL


@contextlib.contextmanager
def level_set(new: int):
    """Run the body at level ``new`` (the CLI's -q / -v), then restore the previous one."""
    old = os.environ.get(ENV)
    os.environ[ENV] = str(new)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = old


def _write(text: str, stream=None) -> None:
    stream = sys.stderr if stream is None else stream
    stream.write(text.rstrip("\n") + "\n")
    stream.flush()


def info(text: str, stream=None) -> None:
    """A line shown at the default level and above (not with -q)."""
    if level() >= NORMAL:
        _write(text, stream)


def detail(text: str, stream=None) -> None:
    """A sub-step, shown with -v only."""
    if level() >= VERBOSE:
        _write(text, stream)


class Step:
    """What :func:`step` yields: set ``note`` to add a count to the closing line."""

    def __init__(self, what: str):
        self.what, self.note, self.t0 = what, "", time.perf_counter()

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.t0


@contextlib.contextmanager
def step(what: str, stream=None, sub: bool = False):
    """Time a step: ``hapgen: WHAT (NOTE): 12.3 s`` when it ends, at the default level if
    it took at least SLOW seconds, always with -v (which also announces its start).  A
    ``sub`` step (one of many inside a step) is shown with -v only.  A step that raises
    gets no closing line: the error says what happened."""
    detail(f"hapgen: {what} ...", stream)
    s = Step(what)
    yield s
    elapsed = s.elapsed
    if level() >= VERBOSE or (not sub and level() >= NORMAL and elapsed >= SLOW):
        note = f" ({s.note})" if s.note else ""
        _write(f"hapgen: {what}{note}: {elapsed:.1f} s", stream)
