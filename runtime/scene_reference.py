"""The scene reference (runtime/scenes/REFERENCE.md) rendered from the validator's own
schema, and the list of the bundled scenes: ``hapgen run --reference`` and
``hapgen run --list``.

Everything shown comes from :mod:`hapgen.runtime.scene_schema` (forms, units, bounds,
defaults) and :mod:`hapgen.runtime.scene_meanings` (meanings): a key without a unit or a
meaning is fixed there, not here.
"""
from __future__ import annotations

from pathlib import Path

from hapgen.runtime.scene_schema import (DEFAULTS, SCENES, TABLE_MEANINGS, TABLES, Derived,
                                         Field, SceneError, load_scene)

REFERENCE = SCENES / "REFERENCE.md"
COMMAND = "hapgen run --reference > runtime/scenes/REFERENCE.md"


def toml_value(value) -> str:
    """``value`` as it would be written in a scene."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(map(toml_value, value)) + "]"
    return repr(value)


def form_of(f: Field) -> str:
    """The key's type in words."""
    if f.form == "vector":
        return f"list of {f.size} numbers"
    if f.form == "rows":
        return f"list of {f.row} rows, times increasing"
    if f.form == "choice":
        return "one of " + ", ".join(toml_value(c) for c in f.choices)
    if f.form == "bool":
        return "true or false"
    if f.form == "name":
        return "name (letters, digits, `_`, `-`, `.`)"
    if f.form == "models":
        return "list of model names"
    return {"number": "number", "integer": "integer", "text": "string"}[f.form]


def _bound(x: float) -> str:
    """A bound as a reader writes it: 10000000 as 1e7, 2**53 as 9.007e15."""
    if x == int(x) and abs(x) < 1e6:
        return str(int(x))
    return f"{x:.4g}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


def bounds_of(f: Field) -> str:
    """The range a value (every element, for a list) must be in."""
    parts = ([f"> {_bound(f.gt)}"] if f.gt is not None else []) + (
        [f">= {_bound(f.ge)}"] if f.ge is not None else []) + (
        [f"<= {_bound(f.le)}"] if f.le is not None else [])
    if not parts:
        return ""
    return ("each " if f.form == "vector" else "") + ", ".join(parts)


def default_of(f: Field) -> str:
    """What a scene without the key gets: the servo contract's default (DEFAULTS) for a
    contract key, else the runner's (Field.default)."""
    if f.flat is not None:
        value = DEFAULTS[f.flat]
        if f.form == "rows":        # the contract holds rows flattened
            value = [value[i:i + f.size] for i in range(0, len(value), f.size)]
        return f"`{toml_value(value)}`"
    if isinstance(f.default, Derived):
        return str(f.default)
    return f"`{toml_value(f.default)}`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render() -> str:
    """runtime/scenes/REFERENCE.md: every table and key with its type, unit, default,
    bounds and meaning."""
    lines = [
        "# Scene reference",
        "",
        f"<!-- Generated from runtime/scene_schema.py and runtime/scene_meanings.py by "
        f"`{COMMAND}`; do not edit by hand (tests/test_scene_reference.py checks it). -->",
        "",
        "A scene (`runtime/scenes/*.toml`, run by `hapgen run SCENE`; `hapgen run --list` "
        "lists the bundled ones) is a TOML file of the tables below. Only `[scene]` is "
        "required; every key may be left out and then has its default. Units are SI. "
        "A key or table not listed here, a value of the wrong type or out of its bounds, "
        "and the checks across keys stated in the meanings are errors naming the key, "
        "before anything is simulated.",
        "",
        "Tables: " + ", ".join(f"[`[{t}]`](#{t})" for t in TABLES) + ".",
    ]
    for tname, keys in TABLES.items():
        lines += ["", f"## [{tname}]", "", TABLE_MEANINGS[tname][0].upper()
                  + TABLE_MEANINGS[tname][1:] + ".", "",
                  "| key | type | unit | default | bounds | meaning |",
                  "|---|---|---|---|---|---|"]
        for key, f in keys.items():
            lines.append("| " + " | ".join(_cell(c) for c in (
                f"`{key}`", form_of(f), f.unit, default_of(f), bounds_of(f), f.doc)) + " |")
    return "\n".join(lines) + "\n"


def _first_comment(path: Path) -> str:
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""


def bundled_scenes(scenes_dir: Path = SCENES) -> list[tuple[str, str, str, str]]:
    """(file, name, display kind, one-line description) of every scene in ``scenes_dir``;
    the description is [scene].description, else the file's first comment.  A scene that
    does not validate is listed with the error as its description."""
    rows = []
    for path in sorted(Path(scenes_dir).glob("*.toml")):
        try:
            scene = load_scene(path)
        except SceneError as err:
            rows.append((path.name, path.stem, "?", f"(invalid: {err})"))
            continue
        rows.append((path.name, scene.name, scene.config["display"],
                     scene.description or _first_comment(path)))
    return rows


def scene_list(scenes_dir: Path = SCENES) -> str:
    """The table of ``hapgen run --list``."""
    rows = [("file", "name", "display", "description")] + bundled_scenes(scenes_dir)
    width = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r[:3], width)) + "  " + r[3] for r in rows]
    try:
        where = Path(scenes_dir).resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        where = Path(scenes_dir)
    lines += ["", f"run one: hapgen run {where}/FILE; every key: hapgen run --reference"]
    return "\n".join(lines)

