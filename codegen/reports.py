"""Writing a report: the Markdown, CSV, JSON and PNG files every study and benchmark emits.

One place for what each report used to repeat: JSON without NaN (non-finite floats become
null, so the file is valid JSON for any reader), CSV from rows of dicts with a fixed column
order (None as an empty cell), Markdown tables, the machine a figure was measured on, and
matplotlib without a display.
"""
from __future__ import annotations

import csv
import json
import math
import os
import platform
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float (NaN, ±inf) replaced by None, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def write_json(path: Path, document: Any, *, indent: int = 1, sort_keys: bool = False) -> Path:
    """``document`` as JSON (non-finite floats as null), with a final newline."""
    path = Path(path)
    path.write_text(json.dumps(json_safe(document), indent=indent, sort_keys=sort_keys,
                               allow_nan=False) + "\n")
    return path


def write_csv(path: Path, rows: Iterable[Mapping[str, Any]], columns: Sequence[str]) -> Path:
    """One row per mapping, the ``columns`` in order; None (and a missing key) as ''."""
    path = Path(path)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, list(columns), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r[k]) for k in columns})
    return path


def write_markdown(path: Path, lines: str | Iterable[str]) -> Path:
    """Markdown text (a string, or lines joined with newlines), with a final newline."""
    path = Path(path)
    text = lines if isinstance(lines, str) else "\n".join(lines)
    path.write_text(text if text.endswith("\n") else text + "\n")
    return path


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]],
                   align: str | None = None) -> str:
    """A pipe table; ``align`` is one character per column, 'l' or 'r' (default all 'l')."""
    header = [str(h) for h in header]
    align = align or "l" * len(header)
    if len(align) != len(header):
        raise ValueError(f"align must have one character per column ({len(header)}), "
                         f"got {align!r}")
    rule = "|" + "".join("---:|" if a == "r" else "---|" for a in align)
    out = ["| " + " | ".join(header) + " |", rule]
    for r in rows:
        cells = [str(c) for c in r]
        if len(cells) != len(header):
            raise ValueError(f"a table row must have {len(header)} cells (the header's), "
                             f"got {len(cells)}: {cells}")
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def machine() -> dict:
    """What a timing was measured on: platform, CPU count and Python version."""
    return {"machine": platform.platform(), "cpus": os.cpu_count(),
            "python": sys.version.split()[0]}


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save_figure(fig, path: Path, dpi: int = 110) -> Path:
    """Save ``fig`` as PNG; a pyplot figure is closed too (a study draws many, and pyplot
    keeps every open one).  pyplot is not imported here: a bare
    ``matplotlib.figure.Figure`` is saved without a backend switch or global state."""
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:        # (closing a figure pyplot does not manage is a no-op)
        plt.close(fig)
    return path
