"""The ``hapgen`` command: :func:`main` assembles the code-generation commands registered
here (``regenerate``, ``check``, ``add-model``, ``build``, ``verify``, ``bench``,
``errata``) and the runtime's (``run``, ``drift`` and the studies: :mod:`hapgen.runtime.cli`),
with the options every command takes: ``-q/--quiet`` and ``-v/--verbose``
(:mod:`hapgen.codegen.progress`), before or after the command's name."""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from hapgen.codegen import __version__, generate, models, progress
from hapgen.codegen.cli_args import CliError, positive_int
# check_generated, stale_gate: re-exported (tests and scripts use cli.check_generated)
from hapgen.codegen.gate import check_generated, stale_gate  # noqa: F401

BACKENDS = ("generated C", "sympy->numpy", "CasADi Function.load", "CasADi generated C")


def cmd_regenerate(args) -> int:
    t0 = time.perf_counter()
    reports = generate.regenerate(args.model or None, verify=not args.no_verify,
                                  force=args.force)
    for r in reports:
        print(f"{r.name}: spec {r.spec_hash[:12]}, {len(r.files)} files, {r.seconds:.1f} s")
    print(f"regenerated {len(reports)} model(s) into generated/ in "
          f"{time.perf_counter() - t0:.1f} s")
    return 0


def cmd_check(args) -> int:
    problems = check_generated()
    if args.deep and not problems:
        problems = generate.check(deep=True)
    if problems:
        print("generated/ is stale:", file=sys.stderr)
        for p in problems:
            print(f"  {p}", file=sys.stderr)
        print("run `hapgen regenerate`", file=sys.stderr)
        return 1
    if progress.level() >= progress.VERBOSE:
        import json
        manifest = json.loads((generate.GENERATED / generate.MANIFEST).read_text())
        files = set(manifest["files"]).union(*(m["files"] for m in manifest["models"].values()))
        sources = set().union(*(m["sources"] for m in manifest["models"].values()))
        progress.detail(f"hapgen: checked {len(sources)} source files of "
                        f"{len(manifest['models'])} models and {len(files)} generated files "
                        f"against generated/{generate.MANIFEST}")
    print("generated/ is up to date" + (" (byte-identical to a fresh regeneration)"
                                        if args.deep else ""))
    return 0


def cmd_add_model(args) -> int:
    """Register a URDF robot as a model (derivations/urdf_models.toml, a copy of the URDF in
    derivations/urdf/); `hapgen regenerate --model NAME` then derives and emits it."""
    from hapgen.derivations import urdf_model, urdf_robot
    if args.name in models.MODELS and args.name not in models.urdf_models():
        print(f"add-model: {args.name!r} is a built-in model", file=sys.stderr)
        return 2
    try:
        uc = urdf_model.register(args.name, args.urdf, args.tip, folded=not args.no_folded,
                                 derivatives=not args.no_derivatives)
    except urdf_robot.URDFError as err:
        print(f"add-model: {err}", file=sys.stderr)
        return 2
    print(f"{args.name}: {uc.n} joints ({', '.join(f'{j} {k}' for j, k in zip(uc.joint_names, uc.kinds))}), "
          f"tip {uc.tip}")
    for note in uc.snapped + [f"merged {m}" for m in uc.merged] + [f"locked at 0: {j}" for j in uc.locked]:
        print(f"  {note}")
    names = [args.name] + ([] if args.no_folded else [f"{args.name}_folded"])
    print("registered in derivations/urdf_models.toml; next: "
          + " ".join(["hapgen regenerate"] + [f"--model {n}" for n in names]))
    return 0


def cmd_build(args) -> int:
    from hapgen.codegen import handle
    stale_gate(args.allow_stale, "hapgen build")
    t0 = time.perf_counter()
    d = handle.build()      # CMake's own output with -v
    print(f"built {d} in {time.perf_counter() - t0:.1f} s")
    return 0


PEER_MODELS = ("puma560", "puma560_folded")   # robot models with peers (codegen/bench/peers_bench.py)
SLOW_BACKENDS = {"sympy->numpy": 100}   # points at most, for the large robot models
MODEL_POINTS = {"dumbbell": 60,         # points at most: 75 identities x 9 modes each
                # the URDF models' derivative checks by central differences are the slowest;
                # tests/test_urdf.py checks every one of them against Pinocchio at 1000 states
                "panda": 300, "panda_folded": 200, "ur5": 300, "ur5_folded": 300}


def _symbolic_proofs() -> list:
    """The sympy proofs of ``hapgen verify`` (a task of its worker pool)."""
    from hapgen.derivations import identities, recursive_identities, robot_identities
    with progress.step("verify: symbolic proofs") as st:
        results = (identities.torus_symbolic() + robot_identities.symbolic()
                   + recursive_identities.results())
        st.note = f"{len(results)} proofs"
    return results


def _verify_model(model: str, points: int, backends: list | None) -> list:
    """One model's numeric identity checks on each backend (a task of the worker pool)."""
    from hapgen.codegen import handle
    from hapgen.derivations import identities
    results = []
    with progress.step(f"verify {model}") as st:
        for ev in handle.evaluators(model, rebuild=False):
            if backends and ev.name not in backends:
                continue
            n = points
            if model != "torus":
                n = min(n, SLOW_BACKENDS.get(ev.name, n), MODEL_POINTS.get(model, n))
            with progress.step(f"verify {model} on {ev.name}", sub=True) as group:
                checked = identities.check_model(model, ev.spec, evaluator=ev, n_points=n)
                group.note = (f"{len(checked)} identities at {n} points, "
                              f"{sum(not r.passed for r in checked)} failed")
            for r in checked:
                r.where = f"{model}: {r.where}"
                results.append(r)
        st.note = f"{len(results)} checks"
    return results


def cmd_verify(args) -> int:
    from concurrent.futures import ProcessPoolExecutor

    from hapgen.codegen import handle
    from hapgen.derivations import identities

    problems = check_generated()
    if problems:
        print("warning: generated/ is stale; checking it as it is:\n  "
              + "\n  ".join(map(str, problems)), file=sys.stderr)
    handle.build(targets=[t for m in args.model for t in (f"hapgen_{m}", f"hapgen_{m}_casadi")]
                 if args.model else None)
    tasks = [] if args.no_symbolic else [(_symbolic_proofs, ())]
    tasks += [(_verify_model, (model, args.points, args.backend))
              for model in args.model or sorted(identities.CHECKS)]   # URDF models included
    # the proofs and the models are independent: one process each, as many at once as there
    # are CPUs (the table keeps this order whichever ends first)
    workers = min(len(tasks), os.cpu_count() or 1)
    if workers <= 1:
        parts = [fn(*a) for fn, a in tasks]
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            parts = [f.result() for f in [pool.submit(fn, *a) for fn, a in tasks]]
    results = [r for part in parts for r in part]
    if not results:
        # nothing checked is not a pass
        raise CliError("no identity checks ran (check --backend, --model and --no-symbolic)")
    print(identities.format_table(results))
    failed = [r for r in results if not r.passed]
    print(f"\n{len(results) - len(failed)} identity checks hold, {len(failed)} do not")
    return 1 if failed else 0


def cmd_bench(args) -> int:
    """Our C against CasADi's C, per function: ns per call (median over 15 batches, with the
    fastest and slowest batch), operation counts, and the largest difference of the outputs.
    With --report DIR: the full speed-against-error report (codegen/bench/report.py)."""
    if args.report:
        return bench_full_report(args)
    import json
    from hapgen.codegen.reports import write_json
    import subprocess

    from hapgen.codegen import handle
    from hapgen.codegen.paths import BUILD

    # only the requested models' targets (the URDF models' builds are large)
    handle.build(targets=[t for m in args.model for t in (f"hapgen_{m}", f"hapgen_{m}_casadi",
                                                           f"bench_{m}")] if args.model else None)
    out_dir = BUILD / "bench"
    out_dir.mkdir(parents=True, exist_ok=True)
    lines = ["| model | function | ours ns/call (min-max) | CasADi C ns/call (min-max) | "
             "ours ops | CasADi instr. | max abs diff | max abs output |",
             "|---|---|---|---|---|---|---|---|"]
    ours_ops = {}
    for model in args.model or sorted(models.MODELS):
        with progress.step(f"bench {model}"):
            run = subprocess.run([str(BUILD / f"bench_{model}"), str(args.reps)], check=True,
                                 capture_output=True, text=True)
        rows = [json.loads(line) for line in run.stdout.splitlines() if line.strip()]
        ours_ops.update({(model, r["function"]): r["ours_ops"] for r in rows})
        for r in rows:
            fn = handle.casadi_function(model, r["function"], BUILD)
            r["casadi_instructions"] = int(fn.n_instructions())
            if r["status"]:
                lines.append(f"| {model} | {r['function']} | input refused by a guard (status "
                             f"{r['status']}): no figure | | | | | |")
                continue
            lines.append(f"| {model} | {r['function']} | {r['ours_ns']:.0f} ({r['ours_ns_min']:.0f}-"
                         f"{r['ours_ns_max']:.0f}) | {r['casadi_ns']:.0f} ({r['casadi_ns_min']:.0f}-"
                         f"{r['casadi_ns_max']:.0f}) | {r['ours_ops']} | {r['casadi_instructions']} | "
                         f"{r['max_abs_diff']:.1e} | {r['max_abs_output']:.1e} |")
        write_json(out_dir / f"{model}.json", rows)
    report = "\n".join(lines) + "\n"
    peer_models = [m for m in args.model or sorted(models.MODELS) if m in PEER_MODELS]
    if peer_models and not args.no_peers:
        from hapgen.codegen.bench.peers_bench import bench_rows, bench_table
        rows = [r for m in peer_models for r in bench_rows(m, BUILD, args.reps)]
        write_json(out_dir / "peers.json", rows)
        report += ("\nPeers (codegen/bench/peers.py): our C and the CasADi SX RNEA / CRBA / ABA "
                   "in one harness, interleaved; Pinocchio C++; ns per call (median of 15 "
                   "batches), one seeded domain point; ratio > 1: the peer is faster.\n\n"
                   + bench_table(rows, ours_ops) + "\n")
    urdf = [m for m in args.model or sorted(models.MODELS) if m in models.urdf_models()]
    if urdf and not args.no_peers:
        from hapgen.codegen.bench.urdf_bench import bench_rows as urdf_rows
        from hapgen.codegen.bench.urdf_bench import table as urdf_table
        rows = [r for m in urdf for r in urdf_rows(m, BUILD, args.reps)]
        write_json(out_dir / "urdf_peers.json", rows)
        report += ("\nURDF models against their peers (codegen/bench/urdf_bench.py): our C and the "
                   "CasADi SX recursion (RNEA / CRBA / ABA, derivatives by CasADi's AD) in one "
                   "harness, interleaved; Pinocchio C++ (rnea, crba, aba, computeRNEADerivatives, "
                   "computeABADerivatives); median ns of 15 batches at one seeded state; errors: "
                   "worst relative over 50 states against Pinocchio (Python) on the same URDF.\n\n"
                   + urdf_table(rows) + "\n")
    (out_dir / "report.md").write_text(report)
    print(report + f"\n(written to {out_dir}/report.md and <model>.json)")
    return 0


def bench_full_report(args) -> int:
    """`hapgen bench --report DIR`: every generated function on every backend against
    50-digit mpmath (report.md), then the integrators (integrators/) and the sampled-data
    wall map (wall_map/), linked from report.md."""
    from pathlib import Path

    from hapgen.codegen.bench import report as bench_report
    from hapgen.runtime.studies import integrators as integrators_report, wall_map
    out = Path(args.report)
    argv = ["--out", str(out), "--reps", str(args.reps), "--points", str(args.points)]
    for m in args.model or []:
        argv += ["--model", m]
    with progress.step("bench report: functions"):
        code = bench_report.main(argv)
    if code or args.functions_only:
        return code
    with progress.step("bench report: integrators"):
        ig = integrators_report.write_report(out / "integrators", quick=args.quick)
    with progress.step("bench report: wall map"):
        wm = wall_map.write_map(out / "wall_map")
    with open(out / "report.md", "a") as f:
        f.write("\n## Integrators\n\nCost per simulated second against error, energy and "
                "constraint drift, largest stable step, for every dumbbell mode and the PUMA "
                f"plant: [integrators/integrators.md](integrators/{ig.name}).\n\n")
        f.write("## Sampled-data virtual walls\n\nThe largest stable wall stiffness against "
                "sample rate and virtual damping (simulated; with the passivity bound and the "
                "exact limit): [wall_map/wall_map.md](wall_map/wall_map.md).\n\n")
        f.write(wm["markdown"] + "\n")
    print(f"report: {out / 'report.md'} (integrators/, wall_map/)")
    return 0


def cmd_errata(args) -> int:
    from hapgen.derivations import (dumbbell_errata, lame, lyapunov, puma560_errata, text_errata,
                             torus_printed)
    print(torus_printed.format_table(torus_printed.compare() + puma560_errata.compare()
                                     + lame.compare() + lyapunov.compare()
                                     + text_errata.compare()))
    print(f"\nSection 3.2, the dumbbell (stated point: {dumbbell_errata.POINT}):")
    print(dumbbell_errata.format_table(dumbbell_errata.compare()))
    print("\nThe full model's identity checks run on the thesis' explicit PUMA model "
          "(500 random states, q in [-pi, pi], qd in [-2, 2] rad/s):")
    for name, worst, typical in puma560_errata.explicit_model_checks():
        print(f"  {name:<48} worst {worst:.3g}   median {typical:.3g}")
    print("\nThe explicit model against the full model in the same (AKB) frames with the AKB "
          "parameters (300 random states):")
    for name, worst, median, rworst, rmedian in puma560_errata.explicit_vs_full():
        print(f"  {name:<12} worst {worst:.3g}   median {median:.3g}   relative worst "
              f"{rworst:.2g}   relative median {rmedian:.2g}")
    return 0


def add_verbosity_options(parser) -> None:
    """-q and -v on ``parser``.  They are given to the top-level parser and to every
    command's, so that both ``hapgen -q build`` and ``hapgen build -q`` work; SUPPRESS
    keeps a command's parser from resetting what was given before the command's name."""
    parser.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                        help="only errors, warnings and the result (no progress)")
    parser.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                        help="also the sub-steps: CMake's and the compiler's output, each "
                             "group of identities")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="hapgen", description="Derive, verify and emit the "
                                "haptic-interaction models of Zafer (2000) as C and CasADi.")
    p.add_argument("--version", action="version", version=f"hapgen {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("regenerate", help="derive, verify and emit into generated/")
    r.add_argument("--model", action="append", choices=sorted(models.MODELS),
                   help="only this model (repeatable); default: all")
    r.add_argument("--no-verify", action="store_true",
                   help="skip the identity gate before emitting")
    r.add_argument("--force", action="store_true",
                   help="regenerate models whose sources and files are unchanged too")
    r.set_defaults(fn=cmd_regenerate)

    c = sub.add_parser("check", help="exit 1, naming the file, if generated/ is stale")
    c.add_argument("--deep", action="store_true",
                   help="also regenerate in a temporary directory and compare bytes")
    c.set_defaults(fn=cmd_check)

    am = sub.add_parser("add-model", help="register a robot from its URDF as a model")
    am.add_argument("name", help="model name (lower case, e.g. ur5)")
    am.add_argument("--urdf", required=True, help="the URDF file (copied into derivations/urdf/)")
    am.add_argument("--tip", help="the flange link (default: the end of the longest chain)")
    am.add_argument("--no-folded", action="store_true", help="no NAME_folded variant")
    am.add_argument("--no-derivatives", action="store_true",
                    help="without the derivatives of the dynamics")
    am.set_defaults(fn=cmd_add_model)
    b = sub.add_parser("build", help="build the generated C with CMake into build/")
    b.add_argument("--allow-stale", action="store_true",
                   help="build a stale or hand-edited generated/ anyway (with a warning)")
    b.set_defaults(fn=cmd_build)

    v = sub.add_parser("verify", help="run the identity checks; print a table of residuals")
    v.add_argument("--points", type=positive_int, default=1000,
                   help="seeded random points per numeric identity (default 1000)")
    v.add_argument("--backend", action="append", choices=BACKENDS,
                   help="only this backend (repeatable): 'generated C', 'sympy->numpy', "
                        "'CasADi Function.load', 'CasADi generated C'")
    v.add_argument("--no-symbolic", action="store_true", help="skip the sympy proofs")
    v.add_argument("--model", action="append", choices=sorted(models.MODELS),
                   help="only this model (repeatable); default: all")
    v.set_defaults(fn=cmd_verify)

    bn = sub.add_parser("bench", help="time our generated C against CasADi's generated C")
    bn.add_argument("--reps", type=positive_int, default=2000,
                    help="calls per batch (default 2000)")
    bn.add_argument("--model", action="append", choices=sorted(models.MODELS))
    bn.add_argument("--report", metavar="DIR", help="write the speed-against-error report "
                    "(report.md, bench.csv, bench.json, <model>.png) into DIR: every backend "
                    "(our C, CasADi C, CasADi VM, numpy, numeric RNEA, PUMA peers) against mpmath")
    bn.add_argument("--points", type=positive_int, default=20,
                    help="random points per function for the error of --report (default 20)")
    bn.add_argument("--quick", action="store_true",
                    help="--report: the integrators on fewer steps and shorter runs")
    bn.add_argument("--functions-only", action="store_true",
                    help="--report: only the functions (no integrators, no wall map)")
    bn.add_argument("--no-peers", action="store_true",
                    help="without the PUMA peers (CasADi SX RNEA/CRBA/ABA, Pinocchio C++)")
    bn.set_defaults(fn=cmd_bench)

    e = sub.add_parser("errata", help="residuals of the printed formulas against the "
                       "derivation (the numbers in derivations/ERRATA.md)")
    e.set_defaults(fn=cmd_errata)

    from hapgen.runtime import cli as runtime_cli
    runtime_cli.add_commands(sub)
    for parser in (p, *sub.choices.values()):
        add_verbosity_options(parser)

    args = p.parse_args(argv)
    quiet, verbose = getattr(args, "quiet", False), getattr(args, "verbose", False)
    if quiet and verbose:
        p.error("argument -q/--quiet: not allowed with argument -v/--verbose")
    validate = getattr(args, "validate", None)   # checks across options (e.g. drift)
    if validate is not None and (message := validate(args)):
        p.error(message)
    with progress.level_set(progress.QUIET if quiet else
                            progress.VERBOSE if verbose else progress.NORMAL):
        return _run_in_checkout(args)


def _run_in_checkout(args) -> int:
    from .paths import PACKAGE_SOURCE, NotACheckout, require_checkout
    try:
        root = require_checkout()
    except NotACheckout as err:
        print(f"hapgen {args.command}: error: {err}", file=sys.stderr)
        return 2
    # which tree this run reads and writes (and, if it differs, where the code comes from)
    code = "" if root == PACKAGE_SOURCE else f" (hapgen code from {PACKAGE_SOURCE})"
    progress.info(f"hapgen: checkout {root}{code}")
    from hapgen.runtime.scene import RunError, SceneError
    try:
        return args.fn(args)
    except (CliError, SceneError, RunError, OSError) as err:
        # an expected failure (a bad file, a path that cannot be written, an unreachable
        # scheduler): one line naming it, no traceback
        print(f"hapgen {args.command}: error: {err}", file=sys.stderr)
        return 2
    except subprocess.CalledProcessError as err:
        # a compiler or CMake failure: its own output (the last lines, all with -v) is above
        cmd = " ".join(map(str, err.cmd)) if isinstance(err.cmd, (list, tuple)) else err.cmd
        print(f"hapgen {args.command}: error: `{cmd}` failed with exit status "
              f"{err.returncode} (its output is above; -v shows all of it)", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
