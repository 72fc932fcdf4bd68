"""The study's command line: ``hapgen integrators`` and
``python3 -m hapgen.runtime.studies.integrators`` (same options)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from hapgen.codegen.paths import BUILD

from .report import PLOTS, summary_table, write_report


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``python3 -m hapgen.runtime.studies.integrators`` (``hapgen integrators``)."""
    ap.add_argument("--out", default="out/integrators", help="output directory")
    ap.add_argument("--build-dir", type=Path, default=BUILD,
                    help=f"CMake build directory (default {BUILD})")
    ap.add_argument("--quick", action="store_true",
                    help="short runs and a coarser step grid (about 20 s)")
    ap.add_argument("--scheduler", help="Dask scheduler address (default: local processes)")


def run_args(args: argparse.Namespace) -> int:
    path = write_report(args.out, build_dir=args.build_dir, quick=args.quick,
                        scheduler=args.scheduler)
    doc = json.loads((path.parent / "integrators.json").read_text())
    print(summary_table(doc["summary"]))
    print(f"\n{doc['meta']['tasks']} tasks, {doc['meta']['seconds']:.1f} s wall; wrote "
          f"{path} (+ integrators.csv, integrators.json, "
          f"{', '.join(name for name, _ in PLOTS.values())})")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m hapgen.runtime.studies.integrators",
                                 description="speed against error of the integrators: "
                                             "dumbbell modes and the PUMA 560 plant")
    add_arguments(ap)
    return run_args(ap.parse_args(argv))

