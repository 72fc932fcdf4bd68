"""The scene reference (runtime/scenes/REFERENCE.md) and ``hapgen run --list``: the
committed reference is the rendering of the validator's own schema, it covers every key
with a meaning, and the defaults it states are those the servo executable and the
runner really use (read from servo.cpp and from a validated scene, not from the
renderer)."""
import re
import subprocess
import sys
import tomllib

import pytest

from hapgen.codegen.paths import ROOT
from hapgen.runtime import scene_reference, scene_schema
from hapgen.runtime.scene_schema import TABLES


def test_committed_reference_is_the_current_rendering():
    committed = scene_reference.REFERENCE.read_text()
    assert committed == scene_reference.render(), (
        "runtime/scenes/REFERENCE.md is not the rendering of the scene schema: run "
        f"`{scene_reference.COMMAND}` and commit it")


def test_every_table_and_key_has_a_meaning():
    assert set(scene_schema.TABLE_MEANINGS) == set(TABLES)
    missing = [f"[{t}].{k}" for t, keys in TABLES.items() for k, f in keys.items()
               if not f.doc.strip()]
    assert not missing, f"no meaning in runtime/scene_meanings.py for {missing}"
    # a meaning for a key that does not exist is a stale entry
    stale = [f"[{t}].{k}" for t, keys in scene_schema.MEANINGS.items() for k in keys
             if k not in TABLES.get(t, {})]
    assert not stale, stale
    runner_only = {(t, k) for t, keys in TABLES.items() for k, f in keys.items()
                   if f.flat is None}
    assert set(scene_schema.RUNNER_DEFAULTS) == runner_only


def reference_rows() -> dict:
    """{(table, key): (type, unit, default, bounds, meaning)} parsed from REFERENCE.md."""
    rows, table = {}, None
    for line in scene_reference.REFERENCE.read_text().splitlines():
        if m := re.fullmatch(r"## \[(\w+)\]", line):
            table = m.group(1)
        elif (m := re.match(r"\| `(\w+)` \| ", line)) and table:
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            rows[(table, m.group(1))] = tuple(cells[1:])
    return rows


def test_reference_lists_every_key_of_the_validator():
    rows = reference_rows()
    assert set(rows) == {(t, k) for t, keys in TABLES.items() for k in keys}
    # every key of the servo contract a scene can set is in it (log, plant_trace: files the
    # runner names itself)
    flat = {f.flat for keys in TABLES.values() for f in keys.values()}
    assert set(scene_schema.DEFAULTS) - flat == {"log", "plant_trace"}


def _cpp_defaults() -> dict:
    cpp = (ROOT / "runtime" / "servo" / "servo.cpp").read_text()
    block = cpp[cpp.index("DEFAULTS = {"):cpp.index("};", cpp.index("DEFAULTS = {"))]
    return dict(re.findall(r'\{"([\w.]+)", "([^"]*)"\}', block))


def test_stated_defaults_are_the_executables():
    """The default column, read back as TOML, against servo.cpp's own defaults table."""
    cpp, rows = _cpp_defaults(), reference_rows()
    checked = 0
    for tname, keys in TABLES.items():
        for key, f in keys.items():
            if f.flat is None:
                continue
            cell = rows[(tname, key)][2]
            assert cell.startswith("`") and cell.endswith("`"), (tname, key, cell)
            stated = tomllib.loads(f"v = {cell[1:-1]}")["v"]
            exe = cpp[f.flat]
            if f.form in ("choice", "text"):
                assert stated == exe, (f.flat, stated, exe)
                checked += 1
                continue
            flat = [x for r in stated for x in r] if f.form == "rows" else (
                stated if isinstance(stated, list) else [stated])
            if f.form == "rows" and exe == "":
                # no rows in the executable; the runner writes one row of zeros, which
                # the executable's profiles read as zero force / displacement / target
                assert flat == [0.0] * f.size, (f.flat, stated)
            else:
                assert flat == [float(x) for x in exe.split()], (f.flat, stated, exe)
            checked += 1
    assert checked == sum(f.flat is not None for keys in TABLES.values()
                          for f in keys.values())


def test_stated_runner_defaults_are_what_a_scene_gets(tmp_path):
    path = tmp_path / "bare.toml"
    path.write_text("[scene]\nduration = 0.1\n")
    sc = scene_schema.load_scene(path)
    d = scene_schema.RUNNER_DEFAULTS
    assert sc.name == "bare" and "file's name" in d[("scene", "name")]
    assert sc.description == d[("scene", "description")]
    assert sc.plots is d[("outputs", "plots")]
    assert all(f'"{m}"' in d[("scene", "models")] for m in sc.models)
    from hapgen.runtime.scene import output_dir
    assert output_dir(sc) == ROOT / "out" / "bare" and d[("outputs", "dir")] == "out/<scene name>"
    db = tmp_path / "db.toml"
    db.write_text('[scene]\nduration = 0.1\n[display]\nkind = "dumbbell"\n')
    assert "dumbbell" in scene_schema.load_scene(db).models


def test_bounds_in_the_reference_are_enforced():
    """For each number key with a strict lower bound, the bound itself is refused by the
    validator, naming the key (field checks come before any check across tables)."""
    rows, tried = reference_rows(), 0
    for tname, keys in TABLES.items():
        for key, f in keys.items():
            bounds = rows[(tname, key)][3]
            if f.form != "number" or not bounds.startswith("> "):
                continue
            bad = float(bounds[2:].split(",")[0])
            with pytest.raises(scene_schema.SceneError, match=rf"\[{tname}\]\.{key}"):
                scene_schema.scene_from_dict({"scene": {"name": "x"}, tname: {key: bad}})
            tried += 1
    assert tried >= 30


def test_run_list_shows_every_bundled_scene():
    p = subprocess.run([sys.executable, "-m", "hapgen.codegen.cli", "-q", "run", "--list"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stderr == "", p.stderr
    lines = p.stdout.splitlines()
    files = sorted((ROOT / "runtime" / "scenes").glob("*.toml"))
    assert files
    for path in files:
        doc = tomllib.loads(path.read_text())       # read here, not by the validator
        line = next(ln for ln in lines if ln.startswith(path.name + " "))
        assert doc["scene"]["name"] in line
        assert doc.get("display", {}).get("kind", "torus") in line.split()
        assert line.rstrip().endswith(doc["scene"].get("description", "").strip())


def test_run_list_describes_a_scene_without_description_by_its_comment(tmp_path):
    (tmp_path / "a.toml").write_text("# pushes the handle\n[scene]\nname = \"a\"\n"
                                     "duration = 1.0\n")
    (tmp_path / "b.toml").write_text("[scene]\nduration = -1.0\n")
    text = scene_reference.scene_list(tmp_path)
    a = next(ln for ln in text.splitlines() if ln.startswith("a.toml"))
    assert a.split()[1:3] == ["a", "torus"] and a.endswith("pushes the handle")
    b = next(ln for ln in text.splitlines() if ln.startswith("b.toml"))
    assert "invalid" in b and "[scene].duration" in b
