"""Python handle on the dumbbell's hybrid C module (runtime/hybrid/dumbbell_hybrid.c).

    >>> from hapgen.runtime.dumbbell_hybrid import Hybrid
    >>> sim = Hybrid(params={"g": 0.0}, surface="rolling")
    >>> s = sim.state(pos=[0, 0, 0.27], rot=np.eye(3), u=np.zeros(8))
    >>> info = sim.settle(s)                 # both wheels on the plane: rolling_both
    >>> info = sim.step(s, force=[0, 0, -5], moment=[0, 0, 0.1], h=1e-3)

The structs mirror dumbbell_hybrid.h; the parameter struct is built from the generated
spec, so it follows the model.  Errors raise :class:`HybridError` with the C status and
message (the C side has left the state at its last valid value).
"""
from __future__ import annotations

import ctypes as C
from dataclasses import dataclass

import numpy as np

from hapgen.codegen import handle
from hapgen.codegen.paths import BUILD

WHEELS = {"free": 0, "rigid": 1, "locked": 2}
SURFACES = {"none": 0, "frictionless": 1, "rolling": 2}
MODE_NAMES = ("free", "rigid", "locked", "sliding_w1", "sliding_w2", "sliding_both",
              "rolling_w1", "rolling_w2", "rolling_both")


class HybridError(RuntimeError):
    def __init__(self, status: int, message: str):
        super().__init__(f"{message} (status {status})")
        self.status, self.message = status, message


class State(C.Structure):
    _fields_ = [("pos", C.c_double * 3), ("quat", C.c_double * 4), ("phi", C.c_double * 2),
                ("u", C.c_double * 8), ("contacts", C.c_int), ("t", C.c_double)]

    def array(self, name) -> np.ndarray:
        return np.array(getattr(self, name)[:])


class Info(C.Structure):
    _fields_ = [("mode", C.c_int), ("impacts", C.c_int), ("releases", C.c_int),
                ("impact_loss", C.c_double), ("projection_loss", C.c_double),
                ("contact_force", C.c_double * 6), ("gap", C.c_double * 2)]

    @property
    def mode_name(self) -> str:
        return MODE_NAMES[self.mode]


def quaternion_of(rot) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    r = np.asarray(rot, float)
    tr = np.trace(r)
    i = int(np.argmax([tr, r[0, 0], r[1, 1], r[2, 2]]))
    if i == 0:
        w = np.sqrt(1 + tr) / 2
        q = [w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w),
             (r[1, 0] - r[0, 1]) / (4 * w)]
    elif i == 1:
        x = np.sqrt(1 + 2 * r[0, 0] - tr) / 2
        q = [(r[2, 1] - r[1, 2]) / (4 * x), x, (r[0, 1] + r[1, 0]) / (4 * x),
             (r[0, 2] + r[2, 0]) / (4 * x)]
    elif i == 2:
        y = np.sqrt(1 + 2 * r[1, 1] - tr) / 2
        q = [(r[0, 2] - r[2, 0]) / (4 * y), (r[0, 1] + r[1, 0]) / (4 * y), y,
             (r[1, 2] + r[2, 1]) / (4 * y)]
    else:
        z = np.sqrt(1 + 2 * r[2, 2] - tr) / 2
        q = [(r[1, 0] - r[0, 1]) / (4 * z), (r[0, 2] + r[2, 0]) / (4 * z),
             (r[1, 2] + r[2, 1]) / (4 * z), z]
    return np.array(q)


@dataclass
class Run:
    """A recorded simulation: arrays over the steps (row 0 is the initial state)."""
    t: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    u: np.ndarray
    mode: list
    energy: np.ndarray        # T + V, J
    contact_force: np.ndarray
    gap: np.ndarray
    impacts: int
    releases: int
    impact_loss: float
    projection_loss: float


# dbh integrator indices (DBH_RK4 = 0, ...)
INTEGRATORS = ("rk4", "euler", "semi_implicit_euler", "midpoint")


class Hybrid:
    def __init__(self, params: dict | None = None, wheels: str = "free",
                 surface: str = "rolling", gap_tol: float = 1e-9, max_events: int = 8,
                 release_force: float = 1e-9, correct_drift: bool = True,
                 bilateral: bool = False, integrator: str = "rk4", build_dir=BUILD,
                 rebuild: bool = True):
        if rebuild:
            handle.build(build_dir)
        self.spec = handle.spec("dumbbell")
        names = [p.name for p in self.spec.params]
        unknown = set(params or {}) - set(names)
        if unknown:
            raise KeyError(f"unknown dumbbell parameter(s) {sorted(unknown)}; expected {names}")
        if wheels not in WHEELS:
            raise ValueError(f"wheels must be one of {list(WHEELS)}, got {wheels!r}")
        if surface not in SURFACES:
            raise ValueError(f"surface must be one of {list(SURFACES)}, got {surface!r}")

        class Params(C.Structure):
            _fields_ = [(n, C.c_double) for n in names]

        class Config(C.Structure):
            _fields_ = [("model", Params), ("wheels", C.c_int), ("surface", C.c_int),
                        ("gap_tol", C.c_double), ("max_events", C.c_int),
                        ("release_force", C.c_double), ("correct_drift", C.c_int),
                        ("bilateral", C.c_int), ("integrator", C.c_int),
                        ("backend", C.c_void_p)]     # dbh_model *: NULL, our generated C

        self.lib = C.CDLL(str(handle.library("dumbbell", "_hybrid", build_dir)))
        lib = self.lib
        lib.dbh_status_message.restype = C.c_char_p
        lib.dbh_mode_name.restype = C.c_char_p
        self.config = Config()
        lib.dbh_config_default(C.byref(self.config))
        values = {p.name: p.default for p in self.spec.params}
        values.update(params or {})
        for n in names:
            setattr(self.config.model, n, float(values[n]))
        self.params = values
        self.config.wheels, self.config.surface = WHEELS[wheels], SURFACES[surface]
        self.config.gap_tol, self.config.max_events = gap_tol, max_events
        self.config.release_force = release_force
        self.config.correct_drift = int(correct_drift)
        self.config.bilateral = int(bilateral)
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        self.config.integrator = INTEGRATORS.index(integrator)
        field = C.c_char_p()
        st = lib.dbh_check_config(C.byref(self.config), C.byref(field))
        if st:
            raise HybridError(st, f"bad configuration field: {field.value.decode()}")

    def _check(self, status: int):
        if status:
            raise HybridError(status, self.lib.dbh_status_message(status).decode())

    def state(self, pos, u, rot=None, quat=None, phi=(0.0, 0.0), contacts: int = 0,
              t: float = 0.0) -> State:
        if (rot is None) == (quat is None):
            raise ValueError("give exactly one of rot (3x3) or quat (w, x, y, z)")
        q = quaternion_of(rot) if rot is not None else np.asarray(quat, float)
        s = State()
        s.pos[:], s.quat[:], s.phi[:], s.u[:] = list(pos), list(q), list(phi), list(u)
        s.contacts, s.t = contacts, t
        return s

    def settle(self, s: State) -> Info:
        info = Info()
        self._check(self.lib.dbh_settle(C.byref(self.config), C.byref(s), C.byref(info)))
        return info

    def step(self, s: State, force, moment, h: float) -> Info:
        info = Info()
        f = (C.c_double * 3)(*force)
        m = (C.c_double * 3)(*moment)
        self._check(self.lib.dbh_step(C.byref(self.config), C.byref(s), f, m, C.c_double(h),
                                      C.byref(info)))
        return info

    def energy(self, s: State) -> tuple[float, float]:
        t, v = C.c_double(), C.c_double()
        self._check(self.lib.dbh_energy(C.byref(self.config), C.byref(s), C.byref(t),
                                        C.byref(v)))
        return t.value, v.value

    def rotation(self, s: State) -> np.ndarray:
        r = (C.c_double * 9)()
        self._check(self.lib.dbh_rotation(C.byref(self.config), C.byref(s), r))
        return np.array(r[:]).reshape(3, 3)

    def run(self, s: State, h: float, n: int, load=None) -> Run:
        """n steps of h; ``load(t, state) -> (force, moment)`` (default none)."""
        rows = {k: [] for k in ("t", "pos", "quat", "u", "mode", "energy", "cf", "gap")}
        totals = {"impacts": 0, "releases": 0, "impact_loss": 0.0, "projection_loss": 0.0}

        def record(info):
            rows["t"].append(s.t)
            rows["pos"].append(s.array("pos"))
            rows["quat"].append(s.array("quat"))
            rows["u"].append(s.array("u"))
            rows["mode"].append(info.mode_name if info is not None else None)
            rows["energy"].append(sum(self.energy(s)))
            rows["cf"].append(np.array(info.contact_force[:]) if info else np.zeros(6))
            rows["gap"].append(np.array(info.gap[:]) if info else np.full(2, np.nan))

        record(None)
        for _ in range(n):
            force, moment = load(s.t, s) if load else ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
            info = self.step(s, force, moment, h)
            for k in totals:
                totals[k] += getattr(info, k)
            record(info)
        return Run(np.array(rows["t"]), np.array(rows["pos"]), np.array(rows["quat"]),
                   np.array(rows["u"]), rows["mode"], np.array(rows["energy"]),
                   np.array(rows["cf"]), np.array(rows["gap"]), **totals)


# -- drift figures ------------------------------------------------------------------------

SURFACE_OF_MODE = {"free": ("free", "none"), "rigid": ("rigid", "none"),
                   "locked": ("locked", "none"), "sliding_w1": ("free", "frictionless"),
                   "sliding_w2": ("free", "frictionless"),
                   "sliding_both": ("free", "frictionless"), "rolling_w1": ("free", "rolling"),
                   "rolling_w2": ("free", "rolling"), "rolling_both": ("free", "rolling")}


@dataclass
class Drift:
    mode: str
    duration: float        # s
    h: float               # s
    correct_drift: bool
    energy: float          # max |E(t) - E(0)| / max T(t)
    momentum: float        # max |P(t) - P(0)| / |P(0)| (free flight only, else nan)
    gap: float             # max |gap| of the touching wheels, m
    velocity: float        # max |A u| / max |u|, the velocity constraints
    mode_changes: int      # steps that ended in another mode (0: the mode held)
    s_min: float           # smallest |cos beta| met: near 0 the contact point runs round the rim


def drift(mode: str, duration: float = 2.0, h: float = 1e-3, correct_drift: bool = True,
          seed: int = 3, build_dir=BUILD) -> Drift:
    """Run one mode as a model of its own (contacts bilateral: no impacts, no releases)
    with no applied load for ``duration`` (RK4 step ``h``): free flight without gravity
    (energy and momentum conserved), contact modes with gravity (energy T + V conserved:
    the plane does no work), and report the worst drift of the conserved quantities and of
    the constraints."""
    from hapgen.derivations import dumbbell_identities as di
    from hapgen.derivations.dumbbell import MODES

    wheels, surface = SURFACE_OF_MODE[mode]
    contact = bool(MODES[mode].contacts)
    rng = np.random.default_rng(seed)
    params = {"g": 9.81 if contact else 0.0}
    sim = Hybrid(params=params, wheels=wheels, surface=surface, correct_drift=correct_drift,
                 bilateral=True, build_dir=build_dir, rebuild=False)
    ev = handle.load("dumbbell", build_dir, rebuild=False)
    prm = sim.params
    for _ in range(100):                 # a start whose contacts hold (no pulling wheel)
        rot, pos = di.manifold_pose(mode, prm, rng)
        v = rng.uniform(-1, 1, len(MODES[mode].speeds))
        u = ev.call(f"{mode}_speeds", rot, v, params=prm)[0]
        s = sim.state(pos=pos, rot=rot, u=u, contacts=sum(1 << (k - 1) for k in MODES[mode].contacts))
        info = sim.settle(s)
        if info.mode_name == mode and (not contact or min(info.contact_force[3 * (k - 1) + 2]
                                                  for k in MODES[mode].contacts) > 0.5):
            break
    else:
        raise RuntimeError(f"no start found in which mode {mode} holds")
    t0, v0 = sim.energy(s)
    e0 = t0 + v0
    p0 = ev.call("momentum", sim.rotation(s), s.array("u"), params=prm)[0]
    worst = {"energy": 0.0, "momentum": 0.0, "gap": 0.0, "velocity": 0.0}
    changes, t_max, s_min = 0, t0, 1.0
    for _ in range(int(round(duration / h))):
        info = sim.step(s, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), h)
        if info.mode_name != mode:
            changes += 1
        rot = sim.rotation(s)
        u = s.array("u")
        t, v_pot = sim.energy(s)
        t_max = max(t_max, t)
        s_min = min(s_min, float(np.hypot(rot[2, 1], rot[2, 2])))
        worst["energy"] = max(worst["energy"], abs(t + v_pot - e0))
        if contact:
            gap, a, res = ev.call(f"{mode}_constraints", rot, s.array("pos"), u, params=prm)
            worst["gap"] = max(worst["gap"], float(np.abs(gap).max()))
            worst["velocity"] = max(worst["velocity"], float(np.abs(res).max() / np.abs(u).max()))
        else:
            p = ev.call("momentum", rot, u, params=prm)[0]
            worst["momentum"] = max(worst["momentum"],
                                    float(np.linalg.norm(p - p0) / np.linalg.norm(p0)))
    return Drift(mode, duration, h, correct_drift, worst["energy"] / t_max,
                 worst["momentum"] if not contact else float("nan"), worst["gap"],
                 worst["velocity"], changes, s_min)


def drift_table(rows: list[Drift]) -> str:
    out = ["| mode | step (s) | drift correction | energy drift / max T | momentum drift | "
           "gap (m) | A u / max u | min abs(cos beta) |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        mom = "-" if np.isnan(r.momentum) else f"{r.momentum:.1e}"
        gap = f"{r.gap:.1e}" if MODE_NAMES.index(r.mode) >= 3 else "-"
        vel = f"{r.velocity:.1e}" if MODE_NAMES.index(r.mode) >= 3 else "-"
        out.append(f"| {r.mode} | {r.h:g} | {'on' if r.correct_drift else 'off'} | "
                   f"{r.energy:.1e} | {mom} | {gap} | {vel} | {r.s_min:.3f} |")
    return "\n".join(out)
