"""The study's fixed choices: systems, integrators, tolerances, the plant's start, the run
settings (full and --quick) and the fields of a result row."""
from __future__ import annotations

from dataclasses import dataclass

MODES = ("free", "rigid", "locked", "sliding_w1", "sliding_w2", "sliding_both",
         "rolling_w1", "rolling_w2", "rolling_both")      # = dumbbell_hybrid.MODE_NAMES
PLANT = "puma560"
SYSTEMS = tuple(f"dumbbell/{m}" for m in MODES) + (PLANT,)
INTEGRATORS = ("euler", "semi_implicit_euler", "midpoint", "rk4")
PLANT_INTEGRATORS = INTEGRATORS + ("implicit_midpoint",)
RHS_PER_STEP = {"dumbbell": {"euler": 1, "semi_implicit_euler": 2, "midpoint": 2, "rk4": 4},
                "plant": {"euler": 1, "semi_implicit_euler": 1, "midpoint": 2, "rk4": 4}}
ORDER = {"euler": 1, "semi_implicit_euler": 1, "midpoint": 2, "rk4": 4,
         "implicit_midpoint": 2}
COLOURS = {"euler": "tab:red", "semi_implicit_euler": "tab:orange", "midpoint": "tab:green",
           "rk4": "tab:blue", "implicit_midpoint": "tab:purple"}
TOLERANCES = (1e-6, 1e-3)
G_CONTACT = 9.81                       # m/s^2, as drift()
DRIFT_SEED = 3                         # drift()'s default seed
PLANT_Q0 = (0.3, -0.6, 0.9, 0.4, -0.7, 0.5)            # rad
PLANT_QD0 = (0.5, -0.3, 0.4, 1.0, -0.8, 1.2)           # rad/s
FRICTION_PREFIXES = ("B_pos_", "B_neg_", "Tc_pos_", "Tc_neg_")
PLANT_FUNCTIONS = ("forward_dynamics", "inertia_dot", "inverse_dynamics")
IMID_TOL, IMID_MAX_ITER = 1e-13, 60


@dataclass(frozen=True)
class Settings:
    dumbbell_T: float = 1.0            # s simulated per dumbbell run
    plant_T: float = 0.5               # s simulated per PUMA run
    steps: tuple = (5e-2, 2e-2, 1e-2, 5e-3, 2e-3, 1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5, 1e-5)
    samples: int = 250                 # energy / constraint samples per run (about)
    stable_T: float = 1.0              # s simulated per stability probe (both systems)
    long_T: float = 16.0               # s, the PUMA's long energy runs
    long_steps: tuple = (5e-2, 2e-2, 1e-2, 5e-3)
    ref_h0: float = 1e-4               # s, first reference step (halved until converged)
    ref_tol: float = 1e-10             # |ref(h_ref) - ref(h_ref/2)| accepted
    ref_h_min: float = 1e-6            # s, smallest reference step tried
    stable_energy: float = 0.1         # energy drift / max T of a stable run
    stable_h0: float = 1e-3            # s, start of the stability search
    stable_h_min: float = 1e-5         # s
    bisections: int = 5
    c_timed_steps: int = 5000          # steps per C-loop timing repeat (at most)
    py_timed_steps: int = 300          # steps per Python-loop timing repeat (at most)
    repeats: int = 3


FULL = Settings()
QUICK = Settings(dumbbell_T=0.2, plant_T=0.1, stable_T=0.5, long_T=4.0, long_steps=(5e-2, 2e-2),
                 steps=(5e-2, 2e-2, 1e-2, 5e-3, 2e-3, 1e-3, 5e-4, 2e-4, 1e-4), samples=100,
                 c_timed_steps=1000, py_timed_steps=100)

RESULT_FIELDS = ["system", "integrator", "h", "T", "steps", "status", "err", "err_q", "err_v",
                 "at_ref_floor", "energy_drift", "energy_drift_half", "max_T", "gap",
                 "vel_residual", "rhs_per_s", "iterations_mean", "iterations_max", "c_calls"]
TIMING_FIELDS = ["c_s_per_s", "c_source", "c_ns_per_step", "py_s_per_s", "py_ns_per_step"]
FIELDS = RESULT_FIELDS + TIMING_FIELDS


def kind_of(system: str) -> str:
    return "plant" if system == PLANT else "dumbbell"


def integrators_of(system: str) -> tuple:
    return PLANT_INTEGRATORS if system == PLANT else INTEGRATORS


def n_steps(T: float, h: float) -> int:
    """Steps of h in a run of T seconds (at least one)."""
    return max(1, int(round(T / h)))
