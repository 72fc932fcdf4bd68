"""hapgen.codegen.reports against independent readers: the strict JSON parser, csv.DictReader,
a count of a Markdown table's cells, PNG signatures, and pyplot's own figure registry."""
from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from hapgen.codegen import reports


def strict_loads(text: str):
    """json.loads that refuses NaN and ±Infinity (Python's parser accepts them by default)."""
    def refuse(name):
        raise ValueError(f"not JSON: {name}")
    return json.loads(text, parse_constant=refuse)


def test_json_non_finite_becomes_null_and_parses_strictly(tmp_path):
    doc = {"a": math.nan, "b": [1.0, math.inf, (-math.inf, 2)], "c": {"d": np.float64("nan"),
           "e": np.float64(0.1), "f": None, "g": "NaN"}, "h": 1e-300, "i": -0.0, "j": 3}
    before = repr(doc)
    path = reports.write_json(tmp_path / "x.json", doc)
    text = path.read_text()
    assert text.endswith("}\n") and not text.endswith("\n\n")
    got = strict_loads(text)
    # written by hand: every non-finite float is None, tuples are lists, the rest unchanged
    assert got == {"a": None, "b": [1.0, None, [None, 2]], "c": {"d": None, "e": 0.1,
                   "f": None, "g": "NaN"}, "h": 1e-300, "i": -0.0, "j": 3}
    assert math.copysign(1.0, got["i"]) == -1.0        # -0.0 keeps its sign
    assert repr(doc) == before                          # the input is not modified


def test_json_keeps_the_key_order_and_the_indent(tmp_path):
    doc = {"z": 1, "a": [1, 2]}
    text = reports.write_json(tmp_path / "x.json", doc, indent=2).read_text()
    assert text == json.dumps(doc, indent=2) + "\n"
    text = reports.write_json(tmp_path / "y.json", doc, sort_keys=True).read_text()
    assert list(strict_loads(text)) == ["a", "z"]


def test_csv_round_trips_through_dictreader(tmp_path):
    columns = ["name", "value", "note", "missing"]
    rows = [{"name": "plain", "value": 0.1, "note": None},
            {"name": 'quote " and, comma', "value": 1e-300, "note": "line\nbreak",
             "extra": "not a column"},
            {"name": "inf", "value": math.inf, "note": "", "missing": 7}]
    path = reports.write_csv(tmp_path / "x.csv", rows, columns)
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        assert reader.fieldnames == columns
        back = list(reader)
    assert len(back) == len(rows)
    for r, b in zip(rows, back):
        assert set(b) == set(columns)                   # extra keys are not written
        assert b["name"] == r["name"]
        assert float(b["value"]) == r["value"]           # repr of a float reads back exactly
        assert b["note"] == ("" if r["note"] is None else r["note"])
        assert b["missing"] == str(r.get("missing", ""))


def _cells(line: str) -> list[str]:
    assert line.startswith("|") and line.endswith("|"), line
    return line[1:-1].split("|")


def test_markdown_table_rows_have_the_header_cell_count():
    header = ["a", "b (N)", "c"]
    rows = [[1, "x", 2.5], ("", "y", None), [math.nan, "-", "z"]]
    lines = reports.markdown_table(header, rows, align="lrr").split("\n")
    assert len(lines) == 2 + len(rows)
    assert all(len(_cells(line)) == len(header) for line in lines)
    assert [c.strip() for c in _cells(lines[0])] == header
    assert _cells(lines[1]) == ["---", "---:", "---:"]
    assert [c.strip() for c in _cells(lines[3])] == ["", "y", "None"]


def test_markdown_table_refuses_a_row_of_the_wrong_length():
    with pytest.raises(ValueError, match="3 cells .*got 2"):
        reports.markdown_table(["a", "b", "c"], [[1, 2]])
    with pytest.raises(ValueError, match="one character per column"):
        reports.markdown_table(["a", "b"], [], align="l")


def test_markdown_ends_with_one_newline(tmp_path):
    a = reports.write_markdown(tmp_path / "a.md", ["# t", "", "x", ""]).read_text()
    b = reports.write_markdown(tmp_path / "b.md", ["# t", "", "x"]).read_text()
    c = reports.write_markdown(tmp_path / "c.md", "# t\n\nx\n").read_text()
    assert a == b == c == "# t\n\nx\n"


def test_machine_names_what_a_timing_ran_on():
    m = reports.machine()
    assert set(m) == {"machine", "cpus", "python"}
    assert m["python"] == ".".join(map(str, sys.version_info[:3]))


PNG = b"\x89PNG\r\n\x1a\n"


def test_bare_figure_is_saved_without_pyplot(tmp_path):
    """In a fresh interpreter: saving a matplotlib.figure.Figure does not import pyplot."""
    code = ("import sys\nfrom matplotlib.figure import Figure\n"
            "from hapgen.codegen.reports import save_figure\n"
            "fig = Figure(); fig.add_subplot().plot([0, 1], [1, 0])\n"
            f"save_figure(fig, {str(tmp_path / 'bare.png')!r})\n"
            "print('matplotlib.pyplot' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout
    assert out.strip() == "False"
    assert (tmp_path / "bare.png").read_bytes()[:8] == PNG


def test_pyplot_figure_is_saved_and_closed(tmp_path):
    plt = reports.pyplot()
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    number = fig.number
    assert plt.fignum_exists(number)
    path = reports.save_figure(fig, tmp_path / "p.png", dpi=50)
    assert path.read_bytes()[:8] == PNG
    assert not plt.fignum_exists(number)
