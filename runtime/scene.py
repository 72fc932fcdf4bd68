"""Scenes: TOML descriptions of a run of the haptic servo loop, and ``hapgen run``.

A scene (``runtime/scenes/*.toml``) names the display (the torus of 7.2 or the H-pattern
stick shift of 7.3), the gains, the simulated PUMA 560, its F/T sensor, the simulated
user, the safety limits and any injected fault.  :func:`load_scene` (the schema and the
validation are in :mod:`hapgen.runtime.scene_schema`, re-exported here) validates it, with
an error that names the field and the form it must have, and flattens it into the
``key = value`` config of ``build/hapgen_servo`` (the keys of the DEFAULTS table of
runtime/servo/servo.cpp, all written out, so that the run does not depend on the
executable's defaults; every scene key is in runtime/scenes/REFERENCE.md).  :func:`run` builds the executable if needed, runs it
with a progress bar, and writes plots and a summary of the figures of merit
(:mod:`hapgen.runtime.plots`).

Units: SI throughout (m, s, N, N m, rad, Hz); each field's unit is in :data:`TABLES`.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import threading
from pathlib import Path

from hapgen.runtime import plots as plotting
from hapgen.runtime import plots_dumbbell
from hapgen.codegen import progress
from hapgen.codegen.handle import build_lock, compile_steps
from hapgen.runtime import plots_realtime
from hapgen.codegen.paths import BUILD, GENERATED, ROOT
from hapgen.codegen.reports import write_json, write_markdown
from hapgen.runtime.scene_schema import (  # noqa: F401  (re-exported: the scene API)
    SCENES, DEFAULT_SCENE, SERVO_TARGET, SERVO_MODELS, CONFIG_NAME, LOG_NAME, DEFAULTS,
    MAX_RATE, MAX_PLANT_STEPS, MAX_LOG_ROWS, MAX_LOG_EVERY, MAX_SEED, HEAVY_MASS,
    PATTERNS, SceneError, Field, FAULT_UNIT, TABLES, SHIFT_ONLY, PATTERN_KEYS,
    TIME_COLUMN, ADMITTANCE_TARGET, Scene, scene_from_dict, load_scene)


class RunError(RuntimeError):
    """Building or starting the servo executable failed."""


# -- the flat config -----------------------------------------------------------

def _format(value) -> str:
    if isinstance(value, list):
        return " ".join(_format(v) for v in value)
    if isinstance(value, float):
        return repr(value)
    return str(value)


def config_text(config: dict, header: str = "") -> str:
    """The servo config file: ``key = value`` lines, vectors space-separated."""
    lines = [f"# {h}" for h in header.splitlines()]
    lines += [f"{key} = {_format(value)}" for key, value in config.items()]
    return "\n".join(lines) + "\n"


def write_config(scene: Scene, out_dir: Path) -> Path:
    path = Path(out_dir) / CONFIG_NAME
    header = (f"hapgen_servo config written by `hapgen run` from {scene.path or scene.name}\n"
              f"scene {scene.name}: {scene.description}")
    path.write_text(config_text(scene.config, header))
    return path


# -- build and run -------------------------------------------------------------

def missing_models(names) -> list[str]:
    """The models among ``names`` without generated/<name>/<name>.spec.json."""
    return [n for n in names if not (GENERATED / n / f"{n}.spec.json").exists()]


def ensure_models(names) -> list[str]:
    """Regenerate the models among ``names`` that are missing from generated/."""
    missing = missing_models(names)
    if missing:
        from hapgen.codegen import generate
        progress.info(f"regenerating {', '.join(missing)} (missing from generated/)")
        generate.regenerate(names=missing)
    return missing


def build_servo(build_dir: Path = BUILD, build_type: str = "Release",
                target: str = SERVO_TARGET) -> Path:
    """Configure the CMake project if needed (as :func:`hapgen.codegen.handle.build` does) and
    build only ``target`` (hapgen_servo, or hapgen_admittance for the dumbbell); return
    the executable."""
    build_dir = Path(build_dir)
    if not shutil.which("cmake"):
        raise RunError("cmake is not on PATH: install CMake >= 3.18 to build hapgen_servo")
    generator = ["-G", "Ninja"] if shutil.which("ninja") else []
    with build_lock(build_dir), progress.step(f"build {target}") as st:
        steps = []
        if not (build_dir / "CMakeCache.txt").exists():
            steps.append(["cmake", "-S", str(ROOT), "-B", str(build_dir), *generator,
                          f"-DCMAKE_BUILD_TYPE={build_type}"])
        steps.append(["cmake", "--build", str(build_dir), "--target", target])
        for cmd in steps:
            r = subprocess.run(cmd, capture_output=True, text=True)
            progress.detail(r.stdout + r.stderr)        # CMake's output with -v
            if r.returncode:
                tail = "\n".join((r.stdout + r.stderr).strip().splitlines()[-25:])
                raise RunError(f"`{' '.join(cmd)}` failed (exit {r.returncode}):\n{tail}")
        st.note = f"{compile_steps(r.stdout.splitlines())} build steps"
    exe = build_dir / target
    if not exe.exists():
        raise RunError(f"the build succeeded but {exe} does not exist")
    return exe


class ProgressBar:
    """``[#####.....]  50%`` on a text stream, redrawn in place with \\r."""

    def __init__(self, stream=sys.stderr, width: int = 40):
        self.stream, self.width, self.percent, self.shown = stream, width, -1, False
        # not a terminal (a log file, CI): redraw every 10 % only
        self.step = 1 if getattr(stream, "isatty", lambda: False)() else 10

    def _line(self) -> str:
        filled = round(self.width * self.percent / 100)
        return f"[{'#' * filled}{'.' * (self.width - filled)}] {self.percent:3d}%"

    def update(self, fraction: float):
        if progress.level() < progress.NORMAL:      # hapgen -q: no bar
            return
        percent = max(0, min(100, int(fraction * 100 + 1e-9)))
        if percent // self.step != self.percent // self.step or self.percent < 0:
            self.percent, self.shown = percent, True
            self.stream.write("\r" + self._line())
            self.stream.flush()

    def message(self, text: str):
        """Print a line above the bar."""
        if self.shown:
            self.stream.write("\r" + " " * (self.width + 7) + "\r")
        self.stream.write(text.rstrip("\n") + "\n")
        if self.shown:
            self.stream.write(self._line())
        self.stream.flush()

    def close(self):
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
        self.shown = False


def run_servo(exe: Path, config: Path, cwd: Path, stream=sys.stderr,
              args=()) -> tuple[int, dict | None]:
    """Run the executable on ``config`` in ``cwd`` (with ``args``, e.g. ``--realtime``);
    draw its ``progress`` lines as a bar, pass its other stderr lines through; return
    (exit code, the stdout JSON or None)."""
    name = Path(exe).name
    proc = subprocess.Popen([str(exe), str(config), *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    out: list[str] = []
    reader = threading.Thread(target=lambda: out.append(proc.stdout.read()))
    reader.start()
    bar = ProgressBar(stream)
    for line in proc.stderr:
        parts = line.split()
        if len(parts) == 2 and parts[0] == "progress":
            try:
                bar.update(float(parts[1]))
                continue
            except ValueError:
                pass
        bar.message(f"{name}: {line.rstrip()}")
    code = proc.wait()
    reader.join()
    bar.close()
    result = None
    for line in reversed("".join(out).splitlines()):
        try:
            doc = json.loads(line)
        except ValueError:
            continue
        if isinstance(doc, dict) and "status" in doc:
            result = doc
            break
    return code, result


def output_dir(scene: Scene, out=None) -> Path:
    """``--out`` if given, else [outputs].dir, else out/<scene name>/ in the repository."""
    if out is not None:
        return Path(out)
    return scene.out_dir or ROOT / "out" / scene.name


def check_accuracy(scene: Scene, out_dir: Path, stream=sys.stderr) -> dict:
    """[accuracy]: prune the PUMA model to the scene's tolerance and workspace and check it
    along the run's own log; writes accuracy.{json,md}."""
    from hapgen.runtime.studies import pruning_check
    if scene.config["display"] == "dumbbell":
        raise SceneError("[accuracy] applies to the PUMA model of the torus and shift displays")
    acc = scene.accuracy
    res = pruning_check.check_scene_log(
        out_dir / LOG_NAME, tol=acc.get("tolerance", 1e-3), scene=scene.config,
        relative=acc.get("relative", False),
        workspace="trajectory" if acc.get("workspace") == "trajectory" else None)
    res = json.loads(json.dumps(res, default=lambda o: o.item() if hasattr(o, "item") else str(o)))
    write_json(out_dir / "accuracy.json", res)
    met = all(r["ok"] for r in res["functions"].values())
    print(f"[accuracy] tolerance {acc.get('tolerance', 1e-3):g}: "
          f"{'met' if met else 'NOT met'} along the run by the pruned PUMA model "
          f"({', '.join(f'{k} {v[0]}/{v[1]} terms' for k, v in res.get('terms', {}).items())})",
          file=stream)
    write_markdown(out_dir / "accuracy.md", pruning_check.trajectory_markdown(res))
    progress.info(f"wrote {out_dir / 'accuracy.md'}", stream)
    return res


def run(scene_path=None, out=None, plots: bool = True, stream=sys.stderr, gate=None,
        realtime: bool = False) -> int:
    """``hapgen run``: validate, regenerate missing models, ``gate()`` (the CLI's staleness
    check), build hapgen_servo, run it, plot and summarise.  ``realtime``: on the wall
    clock against the robot process (``--realtime``), with the real-time figures in the
    summary and realtime.png.  Returns the executable's exit code (3: safety stop)."""
    scene = load_scene(scene_path or DEFAULT_SCENE)
    out_dir = output_dir(scene, out)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / ".hapgen-write-test").touch()
        (out_dir / ".hapgen-write-test").unlink()
    except OSError as err:
        raise RunError(f"output directory {out_dir} cannot be written: "
                       f"{err.strerror or err}") from None
    ensure_models(scene.models)
    if gate is not None:
        gate()
    dumbbell = scene.config["display"] == "dumbbell"
    plot_module = plots_dumbbell if dumbbell else plotting
    exe = build_servo(target=ADMITTANCE_TARGET if dumbbell else SERVO_TARGET)
    for stale in (LOG_NAME, "summary.json", "summary.md", *plotting.PLOT_FILES,
                  *plots_dumbbell.PLOT_FILES, plots_realtime.PLOT_FILE,
                  plots_realtime.TIMING_FILE):
        (out_dir / stale).unlink(missing_ok=True)
    config = write_config(scene, out_dir)
    progress.info(f"scene {scene.name}: {scene.config['duration']:g} s on {exe.name}"
                  f"{' in real time' if realtime else ''}, output in {out_dir}", stream)
    for w in scene.warnings or []:
        print(f"warning: {w}", file=stream)
    code, result = run_servo(exe, config.resolve(), out_dir, stream,
                             args=("--realtime",) if realtime else ())
    if code == 2:
        print(f"{exe.name} rejected the config {config} (exit 2): see the message above",
              file=stream)
        return 2
    if result is None or code not in (0, 3):
        print(f"{exe.name} failed (exit code {code}) without a result line", file=stream)
        return code if code > 0 else 1

    log = plot_module.read_log(out_dir / LOG_NAME)
    summary = plot_module.summarize(log, scene.config, result, scene.name)
    if scene.accuracy is not None:
        summary["accuracy"] = check_accuracy(scene, out_dir, stream)
    if plots and scene.plots:
        for p in plot_module.write_plots(log, scene.config, out_dir, title=scene.name,
                                         result=result):
            progress.info(f"wrote {p}", stream)
    timing = out_dir / plots_realtime.TIMING_FILE
    if realtime and timing.exists():
        summary["realtime"] = plots_realtime.summarize(timing, result)
        if plots and scene.plots:
            progress.info(f"wrote {plots_realtime.write_plot(timing, summary['realtime'], out_dir, scene.name)}",
                          stream)
    text = plot_module.write_summary(summary, out_dir)
    if "realtime" in summary:
        text += "\n" + plots_realtime.markdown(summary["realtime"])
        (out_dir / "summary.md").write_text(text)
    print(text)
    if code == 3 or result.get("status") == "stopped":
        print(f"SAFETY STOP at t = {result.get('t_end', float('nan')):.4f} s: "
              f"{result.get('reason') or '(no reason given)'} (exit 3)", file=stream)
    return code

