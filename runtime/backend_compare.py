"""``hapgen run SCENE --backends ...``: one scene on every model backend of the servo loop.

The loop calls its models through one seam (runtime/servo/backends.hpp) with three
implementations: ``c`` (our generated C, the default), ``casadi_c`` (CasADi's generated C)
and ``casadi`` (the saved ``.casadi`` Functions through CasADi's C++ API).  This runs the
scene once per backend (every model of the loop on that backend, the log at 17
significant digits so that it holds the doubles exactly), and reports per backend the
controller and plant step costs (median ns, from the executable's own timing) and the
largest difference of the logged trajectory from the default backend's: the state
(q [rad], qd [rad/s]) absolutely, every column relative to max(1, its largest magnitude).
With ``cvodes``, the default run also writes its plant inputs and the plant's RK4 is
compared with CVODES on them (:mod:`hapgen.runtime.studies.cvodes_reference`).

Writes ``backends.{json,md}`` and one directory per backend under ``<out>/backends/``.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from hapgen.runtime import scene as scenes
from hapgen.runtime.scene_schema import BACKENDS, LOG_NAME, SceneError

DEFAULT = "c"
MODELS = ("puma560", "torus", "dumbbell")   # the models a scene's backend choice covers
TRACE_NAME = "plant_trace.bin"


def parse_backends(text: str) -> list[str]:
    """``all`` or a comma-separated list of backend names; the default backend first."""
    names = list(BACKENDS) if text == "all" else [b.strip() for b in text.split(",") if b.strip()]
    bad = [b for b in names if b not in BACKENDS]
    if bad or not names:
        raise SceneError(f"--backends must be \"all\" or a comma-separated list of "
                         f"{', '.join(BACKENDS)}; got {text!r}")
    return [DEFAULT] + [b for b in dict.fromkeys(names) if b != DEFAULT]


def read_log(path: Path) -> np.ndarray:
    return np.atleast_1d(np.genfromtxt(path, delimiter=",", names=True))   # 1 row: 0-d


def state_columns(log: np.ndarray) -> list[str]:
    """q1..q6 [rad] and, where logged, qd1..qd6 [rad/s] (genfromtxt strips the units)."""
    return [n for n in log.dtype.names if n.startswith("q") and n[1:2].isdigit()
            or n.startswith("qd") and n[2:3].isdigit()]


def differences(base: np.ndarray, other: np.ndarray) -> dict:
    """Largest differences of ``other``'s log from ``base``'s over their common rows."""
    n = min(len(base), len(other))
    a, b = base[:n], other[:n]
    if n == 0:
        return {"rows_compared": 0, "rows": len(other), "max_state_diff": 0.0,
                "max_relative_diff": 0.0, "worst_column": ""}
    state = max(float(np.max(np.abs(a[c] - b[c]))) for c in state_columns(a))
    rel, worst = 0.0, ""
    for c in a.dtype.names:
        scale = max(1.0, float(np.max(np.abs(a[c]))))
        d = float(np.max(np.abs(a[c] - b[c]))) / scale
        if d > rel:
            rel, worst = d, c
    return {"rows_compared": n, "rows": len(other), "max_state_diff": state,
            "max_relative_diff": rel, "worst_column": worst}


def run_backend(exe: Path, scene, backend: str, out_dir: Path, trace: bool, stream) -> dict:
    cfg = dict(scene.config)
    for model in MODELS:
        cfg[f"backend.{model}"] = backend
    cfg["log_digits"] = 17
    if trace:
        cfg["plant_trace"] = TRACE_NAME
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / LOG_NAME).unlink(missing_ok=True)
    config = out_dir / scenes.CONFIG_NAME
    config.write_text(scenes.config_text(cfg, f"scene {scene.name} on backend {backend}"))
    print(f"backend {backend}: {scene.config['duration']:g} s of {scene.name}", file=stream)
    code, result = scenes.run_servo(exe, config.resolve(), out_dir, stream)
    if code == 2 or result is None:
        raise scenes.RunError(f"{exe.name} on backend {backend} failed (exit {code}): see the "
                              "message above")
    return {"exit": code, **result}


def run(scene_path=None, backends=("c", "casadi_c", "casadi"), out=None, cvodes: bool = False,
        stream=sys.stderr, gate=None) -> int:
    """Run the scene on each backend; write and print the comparison.  Returns 0, or 3 if
    any backend's run ended in a safety stop."""
    scene = scenes.load_scene(scene_path or scenes.DEFAULT_SCENE)
    names = parse_backends(",".join(backends)) if not isinstance(backends, str) \
        else parse_backends(backends)
    out_dir = scenes.output_dir(scene, out) / "backends"
    scenes.ensure_models(scene.models)
    if gate is not None:
        gate()
    dumbbell = scene.config["display"] == "dumbbell"
    if cvodes and dumbbell:
        raise SceneError(f"--cvodes needs the joint speeds in the log, which the torus and "
                         f"shift displays write and the dumbbell display (scene "
                         f"{scene.name}) does not")
    exe = scenes.build_servo(target=scenes.ADMITTANCE_TARGET if dumbbell else scenes.SERVO_TARGET)
    runs, logs = {}, {}
    for b in names:
        runs[b] = run_backend(exe, scene, b, out_dir / b, cvodes and b == DEFAULT, stream)
        logs[b] = read_log(out_dir / b / LOG_NAME)
    for b in names:
        runs[b].update(differences(logs[DEFAULT], logs[b]))
    report = {"scene": scene.name, "duration_s": scene.config["duration"], "backends": runs}
    if cvodes:
        from hapgen.runtime.studies import cvodes_reference
        print("CVODES reference of the plant (about 3 ms per plant step) ...", file=stream)
        report["cvodes"] = cvodes_reference.compare(
            out_dir / DEFAULT / TRACE_NAME, logs[DEFAULT], scene.config["robot.q0"],
            scene.config["plant_rate"], scene.config["controller_rate"])
    (out_dir / "backends.json").write_text(json.dumps(report, indent=1) + "\n")
    text = markdown(report)
    (out_dir / "backends.md").write_text(text + "\n")
    print(text)
    print(f"wrote {out_dir / 'backends.md'}", file=stream)
    return 3 if any(r["exit"] == 3 or r.get("status") != "ok" for r in runs.values()) else 0


def markdown(report: dict) -> str:
    lines = [f"Scene {report['scene']} ({report['duration_s']:g} s) on each model backend; "
             f"differences from backend \"{DEFAULT}\" over the logged trajectory:", "",
             "| backend | status | controller step median / p99 (ns) | plant step median (ns) "
             "| real-time factor | max state diff (rad, rad/s) | max relative diff (column) |",
             "|---|---|---|---|---|---|---|"]
    for b, r in report["backends"].items():
        status = r["status"] + (f" ({r['reason']})" if r.get("reason") else "")
        lines.append(f"| {b} | {status} | {r['controller_ns_median']:.0f} / "
                     f"{r['controller_ns_p99']:.0f} | {r['plant_ns_median']:.0f} | "
                     f"{r['realtime_factor']:.1f} | {r['max_state_diff']:.1e} | "
                     f"{r['max_relative_diff']:.1e} ({r['worst_column'] or '-'}) |")
    if "cvodes" in report:
        from hapgen.runtime.studies import cvodes_reference
        lines += ["", cvodes_reference.markdown(report["cvodes"])]
    return "\n".join(lines)


def add_arguments(parser) -> None:
    """The options of ``hapgen run`` that belong to this comparison."""
    parser.add_argument("--backends", metavar="LIST",
                        help="run the scene on each model backend (\"all\" or a comma list of "
                        + ", ".join(BACKENDS) + ") and compare with \"c\"; writes "
                        "<out>/backends/backends.{json,md}")
    parser.add_argument("--cvodes", action="store_true",
                        help="with --backends: also compare the plant's RK4 with CasADi's "
                        "CVODES on the run's own plant inputs (about 3 ms per plant step)")
