"""Load and check the PUMA 560 parameters in ``puma560_params.toml``.

Sources (full citations and per-value notes are in the TOML file):

* DH tables and link inertial/drive parameters: Corke's Robotics Toolbox,
  ``petercorke/robotics-toolbox-matlab`` ``models/mdl_puma560.m``, which
  follows Corke & Armstrong-Helouvry (ICRA 1994) and Armstrong, Khatib &
  Burdick (ICRA 1986).  Modified-DH twists after Craig, *Introduction to
  Robotics*.
* Thesis lengths l1..l4 and joint-side friction: the thesis APPENDIX.

Units are SI: m, rad, kg, kg m^2 (inertia about the centre of mass, order
``[Ixx, Iyy, Izz, Ixy, Iyz, Ixz]``), N m s/rad and N m (``links.B``/``Tc_*``
on the motor side, ``friction_thesis`` on the joint side), m/s^2.
"""
from __future__ import annotations

import tomllib
from pathlib import Path

DEFAULT_PATH = Path(__file__).with_name("puma560_params.toml")
N = 6

# field -> (what each of the 6 entries is, unit, allow negative)
_VECTORS = {
    "dh_standard.a": ("numbers", "m", True),
    "dh_standard.d": ("numbers", "m", True),
    "dh_standard.alpha": ("numbers", "rad", True),
    "dh_modified.a": ("numbers", "m", True),
    "dh_modified.d": ("numbers", "m", True),
    "dh_modified.alpha": ("numbers", "rad", True),
    "links.mass": ("numbers >= 0", "kg", False),
    "links.Jm": ("numbers >= 0", "kg m^2", False),
    "links.G": ("numbers", "1", True),
    "links.B": ("numbers >= 0", "N m s/rad", False),
    "links.Tc_pos": ("numbers", "N m", True),
    "links.Tc_neg": ("numbers", "N m", True),
    "friction_thesis.viscous_pos": ("numbers", "N m s/rad", True),
    "friction_thesis.coulomb_pos": ("numbers", "N m", True),
    "friction_thesis.viscous_neg": ("numbers", "N m s/rad", True),
    "friction_thesis.coulomb_neg": ("numbers", "N m", True),
}
# field -> (entries per link, layout, unit)
_TABLES = {
    "links.r": (3, "[x, y, z]", "m"),
    "links.inertia": (6, "[Ixx, Iyy, Izz, Ixy, Iyz, Ixz]", "kg m^2"),
}


def _is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _get(params: dict, field: str):
    section, key = field.split(".")
    try:
        return params[section][key]
    except (KeyError, TypeError):
        raise ValueError(f"{field}: missing") from None


def _vector(field, value, n, what, unit, nonneg=False):
    ok = (isinstance(value, list) and len(value) == n
          and all(_is_num(v) and (not nonneg or v >= 0) for v in value))
    if not ok:
        if not isinstance(value, list):
            got = type(value).__name__
        elif len(value) != n:
            got = len(value)
        else:
            got = value
        raise ValueError(f"{field}: expected {n} {what} [{unit}], got {got}")
    return [float(v) for v in value]


def load(path=None) -> dict:
    """Read the parameter TOML (default: next to this module) and validate it.

    Returns the TOML as a dict with all numeric arrays converted to floats.
    Raises ``ValueError`` naming the offending field and the expected form.
    """
    with open(path or DEFAULT_PATH, "rb") as f:
        params = tomllib.load(f)
    for field, (what, unit, signed) in _VECTORS.items():
        section, key = field.split(".")
        params[section][key] = _vector(field, _get(params, field), N, what,
                                       unit, nonneg=not signed)
    for field, (k, layout, unit) in _TABLES.items():
        rows = _get(params, field)
        if not (isinstance(rows, list) and len(rows) == N):
            got = len(rows) if isinstance(rows, list) else type(rows).__name__
            raise ValueError(f"{field}: expected {N} rows of {k} numbers "
                             f"{layout} [{unit}], got {got}")
        section, key = field.split(".")
        params[section][key] = [
            _vector(f"{field}[{i}]", row, k, f"numbers {layout}", unit)
            for i, row in enumerate(rows)]
    for key in ("l1", "l2", "l3", "l4"):
        if not _is_num(_get(params, f"thesis.{key}")):
            raise ValueError(f"thesis.{key}: expected a number [m]")
        params["thesis"][key] = float(params["thesis"][key])
    g = _get(params, "gravity.g")
    if not (_is_num(g) and g > 0):
        raise ValueError(f"gravity.g: expected a number > 0 [m/s^2], got {g!r}")
    params["gravity"]["g"] = float(g)
    params["gravity"]["direction"] = _vector(
        "gravity.direction", _get(params, "gravity.direction"), 3,
        "numbers (unit vector, base frame)", "1")
    return params


def inertia_matrix(link_index: int, params: dict) -> list[list[float]]:
    """Symmetric 3x3 inertia tensor of link ``link_index`` (0-based, 0..5)
    about its centre of mass, from ``[Ixx, Iyy, Izz, Ixy, Iyz, Ixz]`` [kg m^2]."""
    if not 0 <= link_index < N:
        raise ValueError(f"link_index: expected 0..{N - 1}, got {link_index}")
    ixx, iyy, izz, ixy, iyz, ixz = params["links"]["inertia"][link_index]
    return [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]
