"""``hapgen prune``: the PUMA 560's H, g and C qd pruned to a scene's workspace by accuracy.

The study of model reduction (the method: :mod:`hapgen.derivations.reduction`): for a
range of tolerances, the terms kept, operations and ns per call of each pruned model
against the error measured against the full model, written as a report.  Its parts:

- :mod:`hapgen.runtime.studies.pruning_build`: emit and compile a pruned model, call and
  time generated C on many points;
- :mod:`hapgen.runtime.studies.pruning_check`: check a pruned model along a logged
  trajectory (``hapgen run`` with ``[accuracy]``);
- :mod:`hapgen.runtime.studies.pruning_measure`: the measurements of the report;
- :mod:`hapgen.runtime.studies.pruning_report`: prune.md, prune.csv, prune.json, prune.png;
- this module: the workspace of a scene file, and the command line.

    python3 -m hapgen.runtime.studies.pruning --out out/prune          # the torus scene's workspace
    python3 -m hapgen.runtime.studies.pruning --scene runtime/scenes/shift_wide.toml --tol 1e-3 --tol 0
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hapgen.derivations.joint_workspace import (DEFAULT_HALF_WIDTH, DEFAULT_QD_MAX, NJ,
                                                Workspace)
from hapgen.derivations.reduction import DEFAULT_TOLERANCES, FUNCTIONS
from hapgen.derivations.trig_polynomials import BASES, DEFAULT_BASIS
from hapgen.runtime import scene as scenes
from hapgen.runtime.studies.pruning_check import load_log
from hapgen.runtime.studies.pruning_report import report_table, write_report


def scene_workspace(scene=None, half_width=DEFAULT_HALF_WIDTH,
                    qd_max=DEFAULT_QD_MAX) -> Workspace:
    """The scene's robot.q0 +- half_width (rad) clipped to its joint limits, |qd| <= qd_max
    (rad/s).  ``scene``: a path to a scene TOML, a :class:`hapgen.runtime.scene.Scene`, a
    flat config dict, or None (the default scene, runtime/scenes/torus.toml)."""
    if scene is None or isinstance(scene, (str, Path)):
        scene = scenes.load_scene(scene or scenes.DEFAULT_SCENE)
    return Workspace.from_scene(scene, half_width, qd_max)


def add_arguments(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    from hapgen.codegen.cli_args import nonnegative_float, positive_float, positive_int
    ap.add_argument("--out", default="out/prune", help="output directory (default out/prune)")
    ap.add_argument("--tol", type=nonnegative_float, action="append",
                    help="tolerance (repeatable; default 1e-1 1e-2 1e-3 1e-4 1e-6 0): absolute "
                         "in the output's units, or relative with --relative")
    ap.add_argument("--relative", action="store_true",
                    help="tolerances relative to each output's max over the workspace")
    ap.add_argument("--function", action="append", choices=FUNCTIONS,
                    help="only this function (repeatable; default all three)")
    ap.add_argument("--scene", help="scene TOML whose robot.q0 and joint limits give the box "
                    "(default runtime/scenes/torus.toml)")
    ap.add_argument("--half-width", type=positive_float, default=DEFAULT_HALF_WIDTH,
                    help=f"box half-width round q0, rad (default {DEFAULT_HALF_WIDTH})")
    ap.add_argument("--qd-max", type=positive_float, default=DEFAULT_QD_MAX,
                    help=f"joint-rate bound, rad/s (default {DEFAULT_QD_MAX})")
    ap.add_argument("--box", type=float, nargs=2 * NJ, metavar="Q",
                    help="explicit box instead of a scene: lo1 hi1 lo2 hi2 ... lo6 hi6 (rad)")
    ap.add_argument("--from-log", metavar="CSV", help="box: the hull of this servo log's "
                    "trajectory (+0.05 rad, |qd| + 0.1 rad/s)")
    ap.add_argument("--basis", choices=BASES, default=DEFAULT_BASIS,
                    help=f"expansion basis (default {DEFAULT_BASIS})")
    ap.add_argument("--points", type=positive_int, default=2000,
                    help="seeded random points for the measured error (default 2000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reps", type=positive_int, default=2000, help="calls per timing batch")
    ap.add_argument("--build-dir", type=Path, help="where to compile (default "
                    "out/prune/build, a cache named by spec hash)")
    ap.add_argument("--check-log", metavar="CSV",
                    help="also check every pruned model along this servo log")
    ap.add_argument("--sympy-expand", action="store_true",
                    help="also time sympy.expand on each function (subprocess, --sympy-limit)")
    ap.add_argument("--sympy-limit", type=float, default=120.0)
    ap.add_argument("--no-compare-bases", action="store_true",
                    help="skip counting the terms the other bases keep")
    ap.add_argument("--no-folded", action="store_true",
                    help="skip compiling and timing puma560_folded as a reference")
    return ap


def workspace_from_args(args) -> Workspace:
    if args.box:
        lo, hi = args.box[0::2], args.box[1::2]
        return Workspace(tuple(lo), tuple(hi), (args.qd_max,) * NJ,
                         f"explicit box, |qd| <= {args.qd_max:g} rad/s")
    if args.from_log:
        _, q, qd = load_log(args.from_log)
        return Workspace.from_trajectory(q, qd)
    return scene_workspace(args.scene, args.half_width, args.qd_max)


def run_args(args) -> int:
    ws = workspace_from_args(args)
    path = write_report(args.out, tuple(args.tol) if args.tol else DEFAULT_TOLERANCES, ws,
                        tuple(args.function) if args.function else FUNCTIONS, args.basis,
                        args.relative, args.points, args.seed, args.reps, args.build_dir,
                        sympy_expand=args.sympy_expand, sympy_limit=args.sympy_limit,
                        trajectory=args.check_log,
                        compare_bases=not args.no_compare_bases,
                        compare_folded=not args.no_folded)
    rows = json.loads((path.parent / "prune.json").read_text())["rows"]
    print(report_table(rows))
    return 0 if all(r["ok"] is not False for r in rows) else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m hapgen.runtime.studies.pruning", description=(
        "prune the PUMA 560's H, g and C qd to a scene's workspace by accuracy; emit, "
        "compile and measure the pruned models"))
    add_arguments(ap)
    return run_args(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
