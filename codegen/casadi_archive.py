"""CasADi's artefacts of a model: one archive in generated/, expanded by the build.

``Function.save`` writes CasADi's serialisation (hex-nibble text that gzip compresses
9-12x), and CasADi's C generator writes C of the same Functions (5-8x); CasADi renders both
from the spec, which is reviewed as the spec file and our own C.  So
``generated/<model>/casadi/`` holds one deterministic ``<model>_functions.casadi.tar.gz``
with every ``<model>_<f>_ca.casadi`` and ``<model>_casadi.c`` / ``<model>_casadi.h``
(with their provenance header).  CMake's configure step expands the archive into
``<build>/casadi/<model>/`` and writes the archive's sha256 there (``archive.sha256``); the
build compiles CasADi's C from there, and the servo loop's "casadi" backend reads the
Functions there.  Python reads them too when the stamp matches the archive, and otherwise
the archive itself (each member extracted to a temporary file for
``casadi.Function.load``, which reads only files: ``Function.deserialize`` does not read
the file format).
"""
from __future__ import annotations

import gzip
import hashlib
import io
import tarfile
import tempfile
from pathlib import Path

from hapgen.codegen.paths import BUILD, GENERATED

ARCHIVE_SUFFIX = "_functions.casadi.tar.gz"
STAMP = "archive.sha256"        # written by CMakeLists.txt beside the expanded files


class ArchiveError(RuntimeError):
    """An archive that is missing, unreadable, or lacks the member asked for."""

    def __init__(self, path: Path, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = Path(path), reason


def member_name(model: str, function: str) -> str:
    """The file name of a saved Function: ``<model>_<function>_ca.casadi``."""
    return f"{model}_{function}_ca.casadi"


def archive_path(model: str, generated: Path = GENERATED) -> Path:
    return Path(generated) / model / "casadi" / f"{model}{ARCHIVE_SUFFIX}"


def expanded_dir(model: str, build_dir: Path = BUILD) -> Path:
    """Where the build expands ``model``'s archive."""
    return Path(build_dir) / "casadi" / model


def write_archive(path: Path, members: dict[str, bytes]) -> None:
    """Write ``members`` (file name -> bytes) as a gzip tar that depends on nothing but
    them: sorted members, mtime 0, uid/gid 0, no user or group names, no file name or
    time in the gzip header, so that regenerating gives the same bytes."""
    tar_bytes = io.BytesIO()
    with tarfile.open(fileobj=tar_bytes, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for name in sorted(members):
            if "/" in name or name in ("", ".", ".."):
                raise ValueError(f"archive member {name!r}: expected a plain file name")
            info = tarfile.TarInfo(name)
            info.size, info.mtime, info.mode = len(members[name]), 0, 0o644
            info.uid = info.gid = 0
            info.uname = info.gname = ""
            tar.addfile(info, io.BytesIO(members[name]))
    with open(path, "wb") as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw,
                                                compresslevel=9, mtime=0) as gz:
        gz.write(tar_bytes.getvalue())


def read_members(path: Path) -> dict[str, bytes]:
    """Every member of an archive (file name -> bytes); ArchiveError naming the file if it
    is missing or not a gzip tar of plain files."""
    path = Path(path)
    if not path.is_file():
        raise ArchiveError(path, "missing (run `hapgen regenerate`)")
    try:
        with tarfile.open(path, mode="r:gz") as tar:
            out = {}
            for info in tar.getmembers():
                if not info.isfile() or "/" in info.name:
                    raise ArchiveError(path, f"member {info.name!r} is not a plain file")
                out[info.name] = tar.extractfile(info).read()
            return out
    except (tarfile.TarError, OSError, EOFError) as err:
        raise ArchiveError(path, f"not a readable gzip tar archive ({err})") from None


def current_expansion(model: str, build_dir: Path = BUILD,
                      generated: Path = GENERATED) -> Path | None:
    """The build's expansion of ``model``'s archive if it was made from the archive that is
    in ``generated`` now (its stamp holds the archive's sha256), else None."""
    stamp = expanded_dir(model, build_dir) / STAMP
    archive = archive_path(model, generated)
    if not (stamp.is_file() and archive.is_file()):
        return None
    digest = hashlib.sha256(archive.read_bytes()).hexdigest()
    return stamp.parent if stamp.read_text().strip() == digest else None


def load_functions(model: str, functions: list[str], build_dir: Path = BUILD,
                   generated: Path = GENERATED) -> dict:
    """``{function: casadi.Function}`` of ``model``: from the build's expansion if it is
    current, else from the archive in ``generated``."""
    import casadi as ca

    names = {f: member_name(model, f) for f in functions}
    expanded = current_expansion(model, build_dir, generated)
    if expanded is not None and all((expanded / n).is_file() for n in names.values()):
        return {f: ca.Function.load(str(expanded / n)) for f, n in names.items()}
    archive = archive_path(model, generated)
    members = read_members(archive)
    missing = sorted(n for n in names.values() if n not in members)
    if missing:
        raise ArchiveError(archive, f"no member {', '.join(missing)}")
    with tempfile.TemporaryDirectory(prefix="hapgen_casadi_") as tmp:
        out = {}
        for f, n in names.items():
            (Path(tmp) / n).write_bytes(members[n])
            out[f] = ca.Function.load(str(Path(tmp) / n))
        return out


def load_function(model: str, function: str, build_dir: Path = BUILD,
                  generated: Path = GENERATED):
    """One saved Function of ``model`` (``casadi.Function``), as :func:`load_functions`."""
    return load_functions(model, [function], build_dir, generated)[function]


def extract(model: str, dest: Path, generated: Path = GENERATED) -> list[Path]:
    """Write every member of ``model``'s archive into ``dest`` as loose files (the
    ``.casadi`` Functions, e.g. to start a ``backend.casadi_dir`` of one's own, and
    CasADi's C); return their paths."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, data in sorted(read_members(archive_path(model, generated)).items()):
        (dest / name).write_bytes(data)
        paths.append(dest / name)
    return paths
