"""Where things live: the hapgen checkout that the current directory is in.

As git finds its repository, ``hapgen`` walks up from the current directory to the first
directory that holds a ``pyproject.toml`` of the project ``hapgen`` beside ``derivations/``,
``codegen/`` and ``runtime/``. ``HAPGEN_ROOT`` overrides the search. Outside a checkout
the library still imports (``ROOT`` is then the checkout the code was installed from, if
it was installed from one); the CLI refuses to work (``require_checkout``).
"""
from __future__ import annotations

import os
import tomllib
from pathlib import Path

PACKAGE_SOURCE = Path(__file__).resolve().parents[1]   # the tree this code is installed from
TEMPLATES = Path(__file__).resolve().parent / "templates"


class NotACheckout(RuntimeError):
    """Raised by require_checkout() outside a hapgen checkout."""


def is_checkout(path: Path) -> bool:
    """True if ``path`` is the top of a hapgen checkout."""
    project = path / "pyproject.toml"
    if not (project.is_file() and all((path / d).is_dir()
                                      for d in ("derivations", "codegen", "runtime"))):
        return False
    try:
        return tomllib.loads(project.read_text()).get("project", {}).get("name") == "hapgen"
    except (OSError, tomllib.TOMLDecodeError):
        return False


def find_checkout(start: Path | None = None) -> Path | None:
    """The checkout ``start`` (default: the current directory) is in, or None."""
    if os.environ.get("HAPGEN_ROOT"):
        root = Path(os.environ["HAPGEN_ROOT"]).resolve()
        return root if is_checkout(root) else None
    here = Path.cwd() if start is None else Path(start)
    for d in (here.resolve(), *here.resolve().parents):
        if is_checkout(d):
            return d
    return None


def require_checkout() -> Path:
    """The checkout of the current directory; NotACheckout, saying what was looked for."""
    root = find_checkout()
    if root is None:
        where = (f"HAPGEN_ROOT={os.environ['HAPGEN_ROOT']} is not" if os.environ.get("HAPGEN_ROOT")
                 else f"{Path.cwd()} is not inside")
        raise NotACheckout(
            f"{where} a hapgen checkout (a directory with the pyproject.toml of project "
            "'hapgen' beside derivations/, codegen/ and runtime/); cd into one, or set "
            "HAPGEN_ROOT to its path")
    return root


ROOT = find_checkout() or PACKAGE_SOURCE
GENERATED = ROOT / "generated"
BUILD = ROOT / "build"
