"""The runtime's ``hapgen`` commands: running scenes (``run``) and the studies that run
the servo loop, the hybrid dumbbell or the pruned model (``drift``, ``stability``,
``wall-map``, ``integrators``, ``prune``).  :func:`add_commands` registers them on the
subparsers of ``hapgen`` (assembled by :func:`hapgen.codegen.cli.main`)."""
from __future__ import annotations

import importlib
import sys

from hapgen.codegen import progress
from hapgen.codegen.cli_args import positive_float

# The studies: command, module (with add_arguments(parser) and run_args(args)), help.
# A study module that moves is a change of its name here.
STUDIES = (
    ("stability", "hapgen.runtime.studies.stability",
     "smallest stable virtual mass and inertia of the admittance display against sample "
     "rate and integrator (7.1)"),
    ("wall-map", "hapgen.runtime.studies.wall_map",
     "largest stable virtual-wall stiffness against sample rate and virtual damping; "
     "writes wall_map.{csv,json,md,png}"),
    ("integrators", "hapgen.runtime.studies.integrators",
     "integrators (Euler, semi-implicit Euler, midpoint, RK4, implicit midpoint) for every "
     "dumbbell mode and the PUMA plant: cost per simulated second against error, energy "
     "and constraint drift, largest stable step; writes integrators.{md,csv,json}"),
    ("prune", "hapgen.runtime.studies.pruning",
     "prune the PUMA 560's H, g and C qd to a scene's workspace by accuracy; writes "
     "prune.{md,csv,json,png}"),
)
DRIFT_STEPS = (1e-3, 1e-4)     # s, the RK4 steps of `hapgen drift` without --step


def cmd_run(args) -> int:
    """Run a scene on the servo loop (build/hapgen_servo): validate, build, run with a
    progress bar, then write plots and summary.{json,md}; exit 3 on a safety stop.
    --list and --reference only print."""
    from hapgen.runtime import scene, scene_reference
    if args.list:
        print(scene_reference.scene_list())
        return 0
    if args.reference:
        print(scene_reference.render(), end="")
        return 0
    from hapgen.codegen.gate import stale_gate
    try:
        if args.backends or args.cvodes:      # one scene on every model backend
            if args.realtime:
                raise scene.SceneError("--backends/--cvodes compare runs in simulated time; "
                                       "give them without --realtime")
            from hapgen.runtime import backend_compare
            return backend_compare.run(args.scene, args.backends or "c", out=args.out,
                                       cvodes=args.cvodes, gate=lambda: stale_gate(
                                           args.allow_stale, "hapgen run"))
        return scene.run(args.scene, out=args.out, plots=not args.no_plots,
                         gate=lambda: stale_gate(args.allow_stale, "hapgen run"),
                         realtime=args.realtime)
    except (scene.SceneError, scene.RunError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


def validate_drift(args) -> str | None:
    """The check across drift's options, run by main() before anything else: fills in the
    default steps; the error message for a step longer than the run."""
    args.step = args.step or list(DRIFT_STEPS)
    if any(h > args.duration for h in args.step):
        return (f"argument --step: every step must be at most --duration "
                f"({args.duration:g} s), got {max(args.step):g}")
    return None


def cmd_drift(args) -> int:
    """Energy, momentum and constraint drift of every dumbbell mode, run as a model of its
    own (contacts bilateral) by the hybrid C module with RK4."""
    steps = args.step
    from hapgen.codegen import handle
    from hapgen.runtime import dumbbell_hybrid

    handle.build()
    rows = []
    for mode in args.mode or dumbbell_hybrid.MODE_NAMES:
        with progress.step(f"drift {mode}"):
            rows += [dumbbell_hybrid.drift(mode, args.duration, h, correct)
                     for h in steps for correct in (True, False)]
    print(f"No applied load, {args.duration:g} s per run; free flight without gravity, "
          "contact modes with gravity (E = T + V).\n")
    print(dumbbell_hybrid.drift_table(rows))
    return 0


def _study(command: str, run_args):
    """The study's run_args as one timed step (its own output is its result)."""
    def run(args) -> int:
        with progress.step(command):
            return run_args(args)
    return run


def add_commands(sub) -> None:
    """Register the runtime's commands on ``sub`` (argparse subparsers).  Every parser is
    made with ``sub.add_parser``, so the options ``hapgen`` gives every command (-q, -v)
    apply to these too."""
    rn = sub.add_parser("run", help="run a scene (runtime/scenes/*.toml) on the servo loop "
                        "build/hapgen_servo; write plots and a summary")
    rn.add_argument("scene", nargs="?", help="scene TOML file (default: "
                    "runtime/scenes/torus.toml)")
    rn.add_argument("--out", help="output directory (default: [outputs].dir of the scene, "
                    "else out/<scene name>/)")
    rn.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    rn.add_argument("--allow-stale", action="store_true",
                    help="run on a stale or hand-edited generated/ anyway (with a warning)")
    rn.add_argument("--realtime", action="store_true",
                    help="run on the wall clock: the controller in a real-time thread "
                    "against the robot process hapgen_robot_sim (UDP on loopback); adds the "
                    "jitter, latency and CPU figures and realtime.png")
    from hapgen.runtime import backend_compare
    backend_compare.add_arguments(rn)
    rn.add_argument("--list", action="store_true",
                    help="list the bundled scenes (runtime/scenes/*.toml) and exit")
    rn.add_argument("--reference", action="store_true",
                    help="print the scene reference (every table and key, as in "
                         "runtime/scenes/REFERENCE.md) and exit")
    rn.set_defaults(fn=cmd_run)

    from hapgen.runtime.dumbbell_hybrid import MODE_NAMES
    d = sub.add_parser("drift", help="energy, momentum and constraint drift of every "
                       "dumbbell mode (hybrid C module, RK4)")
    d.add_argument("--duration", type=positive_float, default=2.0,
                   help="seconds per run (default 2)")
    d.add_argument("--step", type=positive_float, action="append",
                   help="RK4 step in s (repeatable; default 1e-3 and 1e-4)")
    d.add_argument("--mode", action="append", choices=MODE_NAMES,
                   help="only this mode (repeatable)")
    d.set_defaults(fn=cmd_drift, validate=validate_drift)

    for command, module, text in STUDIES:
        study = importlib.import_module(module)
        p = sub.add_parser(command, help=text)
        study.add_arguments(p)
        p.set_defaults(fn=_study(command, study.run_args))
