"""The scene schema: every key of a scene TOML (its table, contract key, form, unit and
bounds) and the validation that turns a parsed scene into a flat config with an error
naming the field and the form it must have (:func:`load_scene`, :func:`scene_from_dict`).
The servo contract (the executables' keys, defaults and run-size limits) is
:mod:`hapgen.runtime.servo_contract`; running a scene is :mod:`hapgen.runtime.scene`.

Units: SI throughout (m, s, N, N m, rad, Hz); each field's unit is in :data:`TABLES`.
"""
from __future__ import annotations

import json
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from hapgen.codegen import models as model_registry
from hapgen.codegen.paths import ROOT
from hapgen.runtime.scene_meanings import (  # noqa: F401  (TABLE_MEANINGS, Derived: the schema's)
    MEANINGS, RUNNER_DEFAULTS, TABLE_MEANINGS, Derived)
from hapgen.runtime.servo_contract import (  # noqa: F401  (re-exported: the scene API)
    BACKENDS, CONFIG_NAME, DEFAULTS, LOG_NAME, MAX_LOG_EVERY, MAX_LOG_ROWS, MAX_PLANT_STEPS,
    MAX_RATE, MAX_SEED)

SCENES = ROOT / "runtime" / "scenes"
DEFAULT_SCENE = SCENES / "torus.toml"
SERVO_TARGET = "hapgen_servo"
SERVO_MODELS = ("puma560", "torus")      # the models hapgen_servo links

# Physically legal but suspicious: a warning, not an error.
HEAVY_MASS = 1e4                        # kg: a display heavier than this does not move


# [display].pattern: the H pattern's gate and channel half-widths and travel, rad.
PATTERNS = {
    "wide": {"shift.gate": 0.25, "shift.channel": 0.06, "shift.travel": 0.35},
    "narrow": {"shift.gate": 0.15, "shift.channel": 0.03, "shift.travel": 0.35},
}


class SceneError(ValueError):
    """A scene file that cannot be run; the message names the field."""


# -- the schema ---------------------------------------------------------------

@dataclass(frozen=True)
class Field:
    """One scene key: its contract key (``flat``; None if only the runner uses it), its
    form (number, integer, vector, rows, choice, bool, text, name, models), unit and
    bounds."""
    flat: str | None
    form: str
    unit: str = ""
    gt: float | None = None         # value (or every element) must be > gt
    ge: float | None = None         # ... or >= ge
    le: float | None = None         # ... and <= le
    size: int = 0                   # vector length, or row length for rows
    choices: tuple = ()
    row: str = ""                   # what a row holds, e.g. "[theta1, theta2, t]"
    doc: str = ""                   # what the key means (filled in from MEANINGS)
    default: object = None          # keys without a contract key: what the runner uses

    def expected(self) -> str:
        bound = f" > {self.gt:g}" if self.gt is not None else (
            f" >= {self.ge:g}" if self.ge is not None else "")
        if self.le is not None:
            bound += (" and" if bound else "") + f" <= {self.le:g}"
        unit = f" ({self.unit})" if self.unit else ""
        if self.form == "number":
            return f"a number{bound}{unit}"
        if self.form == "integer":
            return f"an integer{bound}{unit}"
        if self.form == "vector":
            return f"a list of {self.size} numbers{bound}{unit}"
        if self.form == "rows":
            return f"a non-empty list of {self.row} rows{unit}, times increasing"
        if self.form == "choice":
            return "one of " + ", ".join(f'"{c}"' for c in self.choices)
        if self.form == "bool":
            return "true or false"
        if self.form == "name":
            return "a non-empty name of letters, digits, '_', '-' and '.'"
        if self.form == "models":
            return ("a list of model names from " + ", ".join(f'"{m}"' for m in
                    model_registry.MODELS) + " including " +
                    " and ".join(f'"{m}"' for m in SERVO_MODELS) + " (what hapgen_servo links)")
        return "a string"


def _num(flat, unit="", **kw):
    return Field(flat, "number", unit, **kw)


def _int(flat, unit="", **kw):
    return Field(flat, "integer", unit, **kw)


def _vec(flat, size, unit="", **kw):
    return Field(flat, "vector", unit, size=size, **kw)


def _choice(flat, *choices):
    return Field(flat, "choice", choices=choices)


FAULT_UNIT = "s; < 0: off"

TABLES: dict[str, dict[str, Field]] = {
    "scene": {
        "name": Field(None, "name"),
        "description": Field(None, "text"),
        "duration": _num("duration", "s", gt=0),
        "controller_rate": _int("controller_rate", "Hz", gt=0, le=MAX_RATE),
        "plant_rate": _int("plant_rate", "Hz", gt=0, le=MAX_RATE),
        "seed": _int("seed", ge=0, le=MAX_SEED),
        "log_every": _int("log_every", "controller ticks per log row", ge=1, le=MAX_LOG_EVERY),
        "models": Field(None, "models"),
    },
    "display": {
        "kind": _choice("display", "torus", "shift", "dumbbell"),
        "offset": _num("torus.offset", "m, along the outward normal"),
        "L1": _num("torus.L1", "m", gt=0),
        "L2": _num("torus.L2", "m", gt=0),
        "theta_start": _vec("torus.theta_start", 2, "rad"),
        "pattern": _choice(None, *PATTERNS),
        "n": _num("shift.n", "Lamé exponent", ge=2),
        "gate": _num("shift.gate", "rad", gt=0),
        "channel": _num("shift.channel", "rad", gt=0),
        "travel": _num("shift.travel", "rad", gt=0),
        "k_wall": _num("shift.k_wall", "N/m", ge=0),
        "d_wall": _num("shift.d_wall", "N s/m", ge=0),
        "detent": _num("shift.detent", "N", ge=0),
        "detent_at": _num("shift.detent_at", "rad", ge=0),
        "push": _num("shift.push", "N", ge=0),
        "push_threshold": _num("shift.push_threshold", "N", ge=0),
    },
    "gains": {
        "kp": _num("gains.kp", "N/m", gt=0),
        "kd": _num("gains.kd", "N s/m", ge=0),
        "kp_orient": _num("gains.kp_orient", "N m/rad", ge=0),
        "kd_orient": _num("gains.kd_orient", "N m s/rad", ge=0),
    },
    "robot": {
        "q0": _vec("robot.q0", 6, "rad"),
        "torque_limit": _vec("robot.torque_limit", 6, "N m", gt=0),
        "joint_lower": _vec("robot.joint_lower", 6, "rad"),
        "joint_upper": _vec("robot.joint_upper", 6, "rad"),
        "encoder_resolution": _num("robot.encoder_resolution", "rad per count", gt=0),
        "friction_comp_velocity": _num("robot.friction_comp_velocity", "rad/s", gt=0),
        "friction_comp_mode": _choice("robot.friction_comp_mode", "stick", "speed", "resolution"),
    },
    "sensor": {
        "noise_force": _num("ft.noise_force", "N", ge=0),
        "noise_torque": _num("ft.noise_torque", "N m", ge=0),
        "limit": _vec("ft.limit", 6, "N, N, N, N m, N m, N m", gt=0),
        "cutoff": _num("ft.cutoff", "Hz", gt=0),
        "velocity_cutoff": _num("velocity.cutoff", "Hz", gt=0),
    },
    "user": {
        "mode": _choice("user.mode", "none", "script", "hand", "grip"),
        "grip_path": Field("user.grip_path", "rows", "s, m, m, m", size=4,
                           row="[t, dx, dy, dz]"),
        "hand_k_rot": _num("user.hand_k_rot", "N m/rad", ge=0),
        "hand_d_rot": _num("user.hand_d_rot", "N m s/rad", ge=0),
        "hand_k": _num("user.hand_k", "N/m", ge=0),
        "hand_d": _num("user.hand_d", "N s/m", ge=0),
        "normal_push": _num("user.normal_push", "N, outward +"),
        "path": _choice("user.path", "circle", "waypoints"),
        "circle_center": _vec("user.circle_center", 2, "rad"),
        "circle_radius": _vec("user.circle_radius", 2, "rad", ge=0),
        "circle_period": _num("user.circle_period", "s", gt=0),
        "waypoints": Field("user.waypoints", "rows", "rad, rad, s", size=3,
                           row="[theta1, theta2, t]"),
        "script": Field("user.script", "rows", "s, N, N, N", size=4, row="[t, Fx, Fy, Fz]"),
        "script_moment": Field("user.script_moment", "rows", "s, N m, N m, N m", size=4,
                               row="[t, Mx, My, Mz]"),
    },
    "dumbbell": {
        "m_D": _num("dumbbell.m_D", "kg", gt=0),
        "m_w1": _num("dumbbell.m_w1", "kg", gt=0),
        "m_w2": _num("dumbbell.m_w2", "kg", gt=0),
        "r": _num("dumbbell.r", "m", gt=0),
        "R": _num("dumbbell.R", "m", gt=0),
        "L": _num("dumbbell.L", "m", gt=0),
        "g": _num("dumbbell.g", "m/s^2", ge=0),
        "surface": _choice("dumbbell.surface", "none", "frictionless", "rolling"),
        "z_s": _num("dumbbell.z_s", "m, base frame"),
        "box": _num("dumbbell.box", "m", gt=0),
        "angle_box": _num("dumbbell.angle_box", "rad", gt=0),
        "k_angle_box": _num("dumbbell.k_angle_box", "N m/rad", ge=0),
        "d_angle_box": _num("dumbbell.d_angle_box", "N m s/rad", ge=0),
        "k_box": _num("dumbbell.k_box", "N/m", ge=0),
        "d_box": _num("dumbbell.d_box", "N s/m", ge=0),
        "wheels": _choice("dumbbell.wheels", "free", "rigid", "locked"),
        "integrator": _choice("dumbbell.integrator", "rk4", "euler", "semi_implicit_euler",
                              "midpoint"),
    },
    "admittance": {
        "kp": _num("admittance.kp", "1/s^2", gt=0),
        "kv": _num("admittance.kv", "1/s", gt=0),
        "kc": _num("admittance.kc", "1/s", ge=0),
        "dls_eps": _num("admittance.dls_eps", "1", gt=0),
        "dls_lambda": _num("admittance.dls_lambda", "1", ge=0),
        "min_mass_1kHz": _num("admittance.min_mass_1kHz", "kg, x 1000/rate; 0: off", ge=0),
        "min_inertia_1kHz": _num("admittance.min_inertia_1kHz",
                                 "kg m^2, x (1000/rate)^1.25; 0: off", ge=0),
    },
    "safety": {
        "jitter_limit": _num("safety.jitter_limit", "s", gt=0),
        "watchdog": _num("safety.watchdog", "s", gt=0),
        "passivity_limit": _num("safety.passivity_limit", "J", gt=0),
        "saturation_window": _num("safety.saturation_window", "s", gt=0, le=10),
        "saturation_fraction": _num("safety.saturation_fraction", "of the window", gt=0,
                                    le=1),
        "chatter_window": _num("safety.chatter_window", "s", gt=0, le=10),
        "chatter_rate": _num("safety.chatter_rate", "reversals per second", gt=0, le=1e6),
    },
    "fault": {
        "nan_sensor_at": _num("fault.nan_sensor_at", FAULT_UNIT),
        "stall_at": _num("fault.stall_at", FAULT_UNIT),
        "ft_overrange_at": _num("fault.ft_overrange_at", FAULT_UNIT),
        "jitter_at": _num("fault.jitter_at", FAULT_UNIT),
    },
    # the accuracy the scene needs of the PUMA model (issue 7): the generator prunes H, g
    # and C qd to the scene's workspace (runtime/studies/pruning.py) and the run checks the pruned
    # model against the full one along its own trajectory
    "accuracy": {
        "tolerance": Field(None, "number", "kg m^2 for H, N m for g and C qd", ge=0),
        "relative": Field(None, "bool"),
        "workspace": _choice(None, "scene", "trajectory"),
    },
    "outputs": {
        "dir": Field(None, "text", "relative to the repository root"),
        "plots": Field(None, "bool"),
        "log_digits": _int("log_digits", "significant digits of the CSV log", ge=9, le=17),
    },
    # which implementation of each model the servo loop calls (runtime/servo/backends.hpp)
    "backends": {
        "puma560": _choice("backend.puma560", *BACKENDS),
        "torus": _choice("backend.torus", *BACKENDS),
        "dumbbell": _choice("backend.dumbbell", *BACKENDS),
        "casadi_dir": Field("backend.casadi_dir", "text",
                            "directory of the <model>_<function>_ca.casadi files, relative "
                            "to the repository root"),
    },
    # read only by `hapgen run --realtime` (the link to the robot process, runtime/README.md)
    "realtime": {
        "sample_timeout": _num("realtime.sample_timeout", "s", gt=0, le=10),
        "max_lost": _int("realtime.max_lost", "samples in a row", ge=0, le=1000),
        "peer_timeout": _num("realtime.peer_timeout", "s", gt=0, le=60),
        "phase": _num("realtime.phase", "of a period after the sample", ge=0, le=0.95),
    },
}

def _documented(tables: dict) -> dict:
    """TABLES with each Field's meaning and runner default filled in."""
    from dataclasses import replace
    return {t: {k: replace(f, doc=MEANINGS.get(t, {}).get(k, f.doc),
                           default=RUNNER_DEFAULTS.get((t, k), f.default))
                for k, f in keys.items()} for t, keys in tables.items()}


TABLES = _documented(TABLES)

SHIFT_ONLY = ("pattern", "n", "gate", "channel", "travel", "k_wall", "d_wall", "detent",
              "detent_at", "push", "push_threshold")
PATTERN_KEYS = ("gate", "channel", "travel")
TIME_COLUMN = {"waypoints": 2, "script": 0, "script_moment": 0, "grip_path": 0}
ADMITTANCE_TARGET = "hapgen_admittance"   # display = "dumbbell"


@dataclass
class Scene:
    """A validated scene: ``config`` holds every contract key (flat) with its value."""
    path: Path
    name: str
    description: str
    models: list[str]
    config: dict
    out_dir: Path | None        # [outputs].dir, resolved against the repository root
    plots: bool
    accuracy: dict | None = None  # [accuracy]: tolerance, relative, workspace
    warnings: list = None         # physically legal but suspicious settings, one line each


# -- validation ---------------------------------------------------------------

def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _shown(v) -> str:
    try:
        return json.dumps(v)
    except (TypeError, ValueError):
        return repr(v)


def _bounded(f: Field, x) -> bool:
    return ((f.gt is None or x > f.gt) and (f.ge is None or x >= f.ge)
            and (f.le is None or x <= f.le))


def _valid(f: Field, v) -> bool:
    if f.form == "number":
        return _is_number(v) and _bounded(f, v)
    if f.form == "integer":
        return isinstance(v, int) and not isinstance(v, bool) and _bounded(f, v)
    if f.form == "vector":
        return (isinstance(v, list) and len(v) == f.size
                and all(_is_number(x) and _bounded(f, x) for x in v))
    if f.form == "rows":
        return (isinstance(v, list) and len(v) > 0
                and all(isinstance(r, list) and len(r) == f.size and all(map(_is_number, r))
                        for r in v))
    if f.form == "choice":
        return v in f.choices
    if f.form == "bool":
        return isinstance(v, bool)
    if f.form == "name":
        return isinstance(v, str) and re.fullmatch(r"[A-Za-z0-9_.-]+", v) is not None \
            and v not in (".", "..")
    if f.form == "models":
        return (isinstance(v, list) and all(isinstance(m, str) and m in model_registry.MODELS
                                            for m in v)
                and len(set(v)) == len(v) and set(SERVO_MODELS) <= set(v))
    return isinstance(v, str) and v != ""


def scene_from_dict(doc: dict, label: str = "scene", path: Path | None = None) -> Scene:
    """Validate a parsed scene document and flatten it; ``label`` prefixes every error
    (e.g. ``"scene torus.toml"``).  Raises :class:`SceneError`."""
    def fail(msg):
        raise SceneError(f"{label}: {msg}")

    tables = ", ".join(f"[{t}]" for t in TABLES)
    for tname, table in doc.items():
        if not isinstance(table, dict):
            homes = [f"[{t}].{tname}" for t, keys in TABLES.items() if tname in keys]
            hint = f" (did you mean {' or '.join(homes)}?)" if homes else ""
            fail(f"top-level key {tname} = {_shown(table)}: every key belongs in one of the "
                 f"tables {tables}{hint}")
        if tname not in TABLES:
            fail(f"unknown table [{tname}]; a scene has the tables {tables}")
        for key, value in table.items():
            if key not in TABLES[tname]:
                fail(f"unknown key [{tname}].{key}; [{tname}] has the keys "
                     + ", ".join(TABLES[tname]))
            f = TABLES[tname][key]
            if not _valid(f, value):
                fail(f"[{tname}].{key} must be {f.expected()}, got {_shown(value)}")
    if "scene" not in doc:
        fail("missing table [scene] (keys: " + ", ".join(TABLES["scene"]) + ")")

    def get(tname, key, default=None):
        return doc.get(tname, {}).get(key, default)

    # -- checks across fields ----------------------------------------------
    cfg = dict(DEFAULTS)
    for tname, table in doc.items():
        for key, value in table.items():
            flat = TABLES[tname][key].flat
            if flat is None:
                continue
            if TABLES[tname][key].form == "rows":
                value = [float(x) for r in value for x in r]
            elif TABLES[tname][key].form == "vector":
                value = [float(x) for x in value]
            elif TABLES[tname][key].form == "number":
                value = float(value)
            cfg[flat] = value

    duration, rc, rp = cfg["duration"], cfg["controller_rate"], cfg["plant_rate"]
    if duration * rc < 1:
        fail(f"[scene].duration ({duration:g} s) must be at least one controller period "
             f"(1/controller_rate = {1 / rc:g} s)")
    if duration * rp > MAX_PLANT_STEPS:
        fail(f"[scene].duration x [scene].plant_rate = {duration * rp:.3g} plant steps, more "
             f"than the {MAX_PLANT_STEPS:g} a run may take (here at most "
             f"{MAX_PLANT_STEPS / rp:g} s at {rp} Hz): shorten the duration or lower the rate")
    if duration * rc / cfg["log_every"] > MAX_LOG_ROWS:
        fail(f"the log would have {duration * rc / cfg['log_every']:.3g} rows ([scene].duration "
             f"x controller_rate / log_every), more than {MAX_LOG_ROWS:g}: raise "
             f"[scene].log_every to at least {math.ceil(duration * rc / MAX_LOG_ROWS)}")
    if cfg["plant_rate"] % cfg["controller_rate"]:
        fail(f"[scene].controller_rate ({cfg['controller_rate']} Hz) must divide "
             f"[scene].plant_rate ({cfg['plant_rate']} Hz): the plant runs an integer "
             "number of steps per controller tick")
    if not cfg["torus.L2"] < cfg["torus.L1"]:
        fail(f"[display].L2 (tube radius, {cfg['torus.L2']:g} m) must be smaller than "
             f"[display].L1 (major radius, {cfg['torus.L1']:g} m)")
    lower, upper, q0 = cfg["robot.joint_lower"], cfg["robot.joint_upper"], cfg["robot.q0"]
    for j in range(6):
        if not lower[j] < upper[j]:
            fail(f"[robot].joint_lower[{j}] ({lower[j]:g} rad) must be below "
                 f"[robot].joint_upper[{j}] ({upper[j]:g} rad)")
        if not lower[j] <= q0[j] <= upper[j]:
            fail(f"[robot].q0[{j}] = {q0[j]:g} rad is outside the joint range "
                 f"[{lower[j]:g}, {upper[j]:g}] rad")

    display = doc.get("display", {})
    if cfg["display"] != "shift":
        for key in SHIFT_ONLY:
            if key in display:
                fail(f"[display].{key} is only used with kind = \"shift\" (this scene has "
                     f"kind = \"{cfg['display']}\")")
    pattern = display.get("pattern")
    if pattern is not None:
        for key in PATTERN_KEYS:
            if key in display:
                fail(f"[display].pattern = \"{pattern}\" and [display].{key} both given: use "
                     f"either a pattern ({', '.join(PATTERNS)}) or explicit "
                     f"{', '.join(PATTERN_KEYS)}")
        cfg.update(PATTERNS[pattern])
    if cfg["display"] == "shift":
        if not cfg["shift.channel"] < cfg["shift.gate"]:
            fail(f"[display].channel ({cfg['shift.channel']:g} rad) must be smaller than "
                 f"[display].gate ({cfg['shift.gate']:g} rad), or the H has no middle")
        if not cfg["shift.channel"] < cfg["shift.travel"]:
            fail(f"[display].channel ({cfg['shift.channel']:g} rad) must be smaller than "
                 f"[display].travel ({cfg['shift.travel']:g} rad)")

    if cfg["display"] == "dumbbell":
        models = get("scene", "models", list(SERVO_MODELS) + ["dumbbell"])
        if "dumbbell" not in models:
            fail("[scene].models must include \"dumbbell\" for [display].kind = \"dumbbell\"")
    else:
        for tname in ("dumbbell", "admittance"):
            if tname in doc:
                fail(f"[{tname}] is only used with [display].kind = \"dumbbell\" (this scene "
                     f"has kind = \"{cfg['display']}\")")
    if "accuracy" in doc and duration * rc / cfg["log_every"] < 2:
        fail(f"[accuracy] checks the model along the run's log, which needs at least 2 rows: "
             f"[scene].duration ({duration:g} s) must be at least 2 x log_every / "
             f"controller_rate = {2 * cfg['log_every'] / rc:g} s")
    nyquist = rc / 2
    for key, flat in (("cutoff", "ft.cutoff"), ("velocity_cutoff", "velocity.cutoff")):
        if not cfg[flat] < nyquist:
            fail(f"[sensor].{key} ({cfg[flat]:g} Hz) must be below the Nyquist frequency "
                 f"controller_rate / 2 = {nyquist:g} Hz: the discrete filter does not "
                 "filter above it")
    warnings = []
    if cfg["display"] == "dumbbell":
        if "accuracy" in doc:
            fail("[accuracy] applies to the PUMA model of the torus and shift displays, not "
                 "to [display].kind = \"dumbbell\" (remove [accuracy])")
        r, R, L = cfg["dumbbell.r"], cfg["dumbbell.R"], cfg["dumbbell.L"]
        if not r < R:
            fail(f"[dumbbell].r (axle radius, {r:g} m) must be smaller than [dumbbell].R "
                 f"(wheel radius, {R:g} m): the wheels, not the axle, touch the plane")
        if not L >= R:
            fail(f"[dumbbell].L (axle length, wheel to wheel, {L:g} m) must be at least "
                 f"[dumbbell].R (wheel radius, {R:g} m): shorter, the wheels overlap")
        for key in ("m_D", "m_w1", "m_w2"):
            if cfg[f"dumbbell.{key}"] > HEAVY_MASS:
                warnings.append(
                    f"[dumbbell].{key} = {cfg[f'dumbbell.{key}']:g} kg is above "
                    f"{HEAVY_MASS:g} kg: the display renders an object the hand cannot move")
    for key in ("waypoints", "script", "script_moment", "grip_path"):
        rows = get("user", key)
        if rows is None:
            continue
        times = [r[TIME_COLUMN[key]] for r in rows]
        if times[0] < 0 or any(b <= a for a, b in zip(times, times[1:])):
            fail(f"[user].{key} must be {TABLES['user'][key].expected()}; got the times "
                 f"{_shown(times)} s")
    if cfg["user.mode"] == "script" and get("user", "script") is None:
        fail("[user].mode = \"script\" needs [user].script, "
             f"{TABLES['user']['script'].expected()}")
    if cfg["user.mode"] == "hand" and cfg["user.path"] == "waypoints" \
            and get("user", "waypoints") is None:
        fail("[user].path = \"waypoints\" needs [user].waypoints, "
             f"{TABLES['user']['waypoints'].expected()}")

    if cfg["backend.casadi_dir"]:
        cfg["backend.casadi_dir"] = str((ROOT / cfg["backend.casadi_dir"]).resolve())
    default_name = path.stem if path is not None else None
    name = get("scene", "name", default_name)
    if name is None:
        fail("[scene].name is missing: it must be " + TABLES["scene"]["name"].expected())
    out_dir = get("outputs", "dir")
    default_models = list(SERVO_MODELS) + (["dumbbell"] if cfg["display"] == "dumbbell" else [])
    return Scene(path=path, name=name, description=get("scene", "description", ""),
                 models=list(get("scene", "models", default_models)), config=cfg,
                 out_dir=(ROOT / out_dir) if out_dir is not None else None,
                 plots=get("outputs", "plots", True),
                 accuracy=({k: get("accuracy", k) for k in ("tolerance", "relative", "workspace")
                            if get("accuracy", k) is not None} if "accuracy" in doc else None),
                 warnings=warnings)


def load_scene(path) -> Scene:
    """Read, validate and flatten a scene file.  Raises :class:`SceneError`."""
    path = Path(path)
    label = f"scene {path.name}"
    if path.is_dir():
        raise SceneError(f"{label}: {path} is a directory; expected a scene TOML file "
                         f"(e.g. {SCENES.relative_to(ROOT)}/torus.toml)")
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SceneError(f"{label}: no such file {path}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError(f"{label}: cannot read {path}: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"{label}: not valid TOML: {err}") from None
    return scene_from_dict(doc, label, path)
