"""The simulated PUMA's RK4 against CasADi's CVODES: the plant's reference.

The servo executable can write the inputs of every plant step (``plant_trace``: the held
torques tau and the flange wrench F_r, 12 doubles per step, exactly as its RK4 sees
them).  This module replays that trace through the CasADi forward dynamics Function of
the PUMA (``puma560_forward_dynamics_ca.casadi``, ``handle.casadi_function``), from the same
initial state, twice:

- with RK4 at the plant step, the same scheme as ``SimulatedPuma::step_rk4``, as one
  ``mapaccum`` of a CasADi step Function: it reproduces the logged state (a check that the
  replay sees what the plant saw) and gives the RK4 state at every plant step;
- with CasADi's ``integrator("plant", "cvodes", ...)`` at tight tolerances (abstol, reltol
  1e-14 by default, see DEFAULT_TOL), one plant step per integrator call (``mapaccum``), so that CVODES
  starts afresh at every input step: its BDF history never spans a discontinuity of the
  zero-order hold (over a whole grid with piecewise-constant ``u`` it fails its error
  test at 1e-12 and agrees only to ~1e-8 at 1e-11); about 3 ms per plant step.

Near rest the plant is stiff: the friction's Coulomb step is smoothed over v_s = 1e-3
rad/s, and the eigenvalues of d qdd / d qd reach -6.4e3 /s at rest (-2.8e3 at 1e-3 rad/s,
-3.6 at 1e-2; default PUMA at the scenes' q0): h lambda = -0.64 at 0.1 ms, inside RK4's
stability region but where its local error on those modes is ~1e-3 relative.  The
RK4-vs-CVODES error of a scene is dominated by the joints that sit near zero speed.

Both carry the work of the applied torques and wrench and of friction as an extra state,
W' = qd . (tau - J_r^T F_r - f(qd)), so that the energy balance residual
E(t) - E(0) - W(t), E = 1/2 qd^T H qd + P(q), measures each integrator's energy drift with
the applied work accounted for (zero for the exact solution: H qdd + C qd + f + g =
tau - J_r^T F_r and qd^T (1/2 Hdot - C) qd = 0).

Units: SI; q [rad], qd [rad/s], energies [J].
"""
from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from hapgen.codegen import handle
from hapgen.codegen.paths import GENERATED

N_INPUTS = 12          # tau (6, N m) and F_r (6, N and N m, flange frame) per plant step
# abstol = reltol.  Each plant step is a fresh CVODES start, whose local error adds up over
# the steps: on the frictionless falling arm (tests/test_backends_runtime.py) the energy
# drifts 2.6e-7 J in 2000 steps at 1e-12, 2.7e-8 at 1e-13 and 2.7e-9 at 1e-14 (RK4 at the
# plant step: 8e-14), so the reference runs at 1e-14, where it still converges.
DEFAULT_TOL = 1e-14


def _function(name: str, directory: Path | None = None) -> ca.Function:
    """The PUMA's saved Function ``name``: loose in ``directory`` if given, else ours
    (the build's expansion of the model's archive, or the archive)."""
    if directory:
        return ca.Function.load(str(Path(directory) / f"puma560_{name}_ca.casadi"))
    return handle.casadi_function("puma560", name)


def default_params() -> np.ndarray:
    """The PUMA's parameter vector p in spec order (the defaults of the generated struct)."""
    import json
    spec = json.loads((GENERATED / "puma560" / "puma560.spec.json").read_text())["spec"]
    return np.array([float(p["default"]) for p in spec["params"]])


class Plant:
    """The PUMA plant x = (q, qd, W) on CasADi Functions: the ODE, an RK4 step and the
    energy, with parameters p (default: the generated struct's defaults)."""

    def __init__(self, p=None, directory: Path | None = None):
        self.p = default_params() if p is None else np.asarray(p, float)
        fd, jac = _function("forward_dynamics", directory), _function("jacobian", directory)
        fric = _function("friction", directory)
        inertia, pot = _function("inertia", directory), _function("potential_energy", directory)
        x, u = ca.SX.sym("x", 13), ca.SX.sym("u", N_INPUTS)
        q, qd, tau, F_r = x[:6], x[6:12], u[:6], u[6:]
        qdd = fd(q, qd, tau, F_r, self.p)[0]
        # J_r row-major in the spec, CasADi's matrix is the 6x6 itself
        J = jac(q, self.p)[0]
        power = ca.dot(qd, tau - ca.mtimes(J.T, F_r) - fric(qd, self.p)[0])
        # the saved Functions are SX: calling them on SX symbols inlines them, so that
        # CVODES gets the ODE and its Jacobian as one expression graph
        self.ode = ca.Function("plant_ode", [x, u], [ca.vertcat(qd, qdd, power)])
        h = ca.SX.sym("h")
        k1 = self.ode(x, u)
        k2 = self.ode(x + 0.5 * h * k1, u)
        k3 = self.ode(x + 0.5 * h * k2, u)
        k4 = self.ode(x + h * k3, u)
        self.rk4_step = ca.Function("rk4_step", [x, u, h],
                                    [x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)])
        H = inertia(q, self.p)[0]
        self.energy = ca.Function("energy", [x], [0.5 * ca.dot(qd, ca.mtimes(H, qd))
                                                  + pot(q, self.p)[0]])
        self._x, self._u = x, u

    def rk4(self, x0, inputs: np.ndarray, h: float, substeps: int = 1) -> np.ndarray:
        """States after each input row (RK4, ``substeps`` steps of h / substeps per row);
        shape (len(inputs) + 1, 13), row 0 the initial state."""
        x, u = self._x, self._u
        step = self.rk4_step
        hs = h / substeps
        xs = x
        for _ in range(substeps):
            xs = step(xs, u, hs)
        f = ca.Function("rk4_row", [x, u], [xs]).mapaccum(len(inputs))
        traj = np.array(f(np.asarray(x0, float), np.asarray(inputs, float).T))
        return np.vstack([np.asarray(x0, float), traj.T])

    def cvodes(self, x0, inputs: np.ndarray, h: float, tol: float = DEFAULT_TOL) -> np.ndarray:
        """States at every plant-step boundary by CVODES (BDF, Newton), the inputs held
        over each step; shape (len(inputs) + 1, 13)."""
        dae = {"x": self._x, "u": self._u, "ode": self.ode(self._x, self._u)}
        opts = {"abstol": tol, "reltol": tol, "max_num_steps": 100000}
        F = ca.integrator("plant", "cvodes", dae, 0.0, h, opts)
        x, u = ca.MX.sym("x", 13), ca.MX.sym("u", N_INPUTS)
        step = ca.Function("cvodes_step", [x, u], [F(x0=x, u=u)["xf"]])
        traj = np.array(step.mapaccum(len(inputs))(np.asarray(x0, float),
                                                   np.asarray(inputs, float).T))
        return np.vstack([np.asarray(x0, float), traj.T])

    def energies(self, states: np.ndarray) -> np.ndarray:
        return np.array(self.energy.map(len(states))(states.T)).ravel()


def read_trace(path) -> np.ndarray:
    """The plant inputs the servo wrote (``plant_trace``): shape (steps, 12)."""
    raw = np.fromfile(path, dtype="<f8")
    if raw.size % N_INPUTS:
        raise ValueError(f"{path}: {raw.size} doubles is not a whole number of plant steps "
                         f"of {N_INPUTS} inputs")
    return raw.reshape(-1, N_INPUTS)


def _period_function(step: ca.Function, length: int) -> ca.Function:
    """x0 (13), the inputs of ``length`` plant steps (12 x length) -> the state after them."""
    x, U = ca.MX.sym("x", 13), ca.MX.sym("U", N_INPUTS, length)
    return ca.Function("period", [x, U], [step.mapaccum(length)(x, U)[:, -1]])


def compare(trace_path, log, q0, plant_rate: float, controller_rate: float,
            tol: float = DEFAULT_TOL, plant: Plant | None = None) -> dict:
    """RK4 (the plant's scheme) and CVODES on the run's own plant inputs, period by period.

    ``log`` is the run's CSV log (17 digits: the exact doubles) as a numpy structured array
    (columns t[s], q1..q6[rad], qd1..qd6[rad/s]).  Each log period (log_every controller
    periods) starts both integrators from the logged state at its start (the first from q0
    at rest) with the logged inputs, and compares their ends with the logged state at its
    end: replayed RK4 - log is the replay's fidelity (the same scheme on CasADi's functions:
    round-off), CVODES - log the plant's integration error per period, which is what the
    closed loop sees (one continuous open-loop replay of a whole scene is no measure: the
    open-loop arm under recorded torques amplifies any difference, 2.6e-2 rad over the 10 s
    torus scene).  The energy balance of each period, E(end) - E(start) - W, summed over
    the scene, is each integrator's energy drift with the applied work accounted for."""
    plant = plant or Plant()
    inputs = read_trace(trace_path)
    h = 1.0 / plant_rate
    x0 = np.concatenate([np.asarray(q0, float), np.zeros(6)])
    steps = np.concatenate([[0], np.rint(np.asarray(log["ts"]) * plant_rate).astype(int)])
    states = np.vstack([x0, np.column_stack([log[f"q{i}rad"] for i in range(1, 7)]
                                            + [log[f"qd{i}rads"] for i in range(1, 7)])])
    length = int(steps[1] - steps[0])
    k = np.nonzero((np.diff(steps) == length) & (steps[1:] <= len(inputs)))[0]
    if len(k) == 0:
        raise ValueError("the log has no whole period of plant inputs to compare")
    starts = np.column_stack([states[k], np.zeros(len(k))])          # W = 0 at each start
    U = np.concatenate([inputs[steps[j]:steps[j] + length] for j in k]).T
    x, u = plant._x, plant._u
    rk4_step = ca.Function("rk4", [x, u], [plant.rk4_step(x, u, h)])
    dae = {"x": x, "u": u, "ode": plant.ode(x, u)}
    F = ca.integrator("plant", "cvodes", dae, 0.0, h,
                      {"abstol": tol, "reltol": tol, "max_num_steps": 100000})
    X, V = ca.MX.sym("x", 13), ca.MX.sym("u", N_INPUTS)
    cv_step = ca.Function("cvodes", [X, V], [F(x0=X, u=V)["xf"]])
    ends = {}
    for name, step in (("rk4", rk4_step), ("cvodes", cv_step)):
        f = _period_function(step, length).map(len(k))
        ends[name] = np.array(f(starts.T, U)).T
    logged_end = states[k + 1]
    E0 = plant.energies(starts)
    balance = {n: plant.energies(e) - E0 - e[:, 12] for n, e in ends.items()}
    kinetic = plant.energies(starts) - plant.energies(
        np.column_stack([starts[:, :6], np.zeros((len(k), 7))]))
    err = np.abs(ends["cvodes"][:, :12] - logged_end)
    fid = np.abs(ends["rk4"][:, :12] - logged_end)
    return {
        "plant_steps": int(len(inputs)), "plant_step_s": h, "tolerance": tol,
        "periods": int(len(k)), "period_s": length * h,
        "replay_vs_log_q_rad": float(np.max(fid[:, :6])),
        "replay_vs_log_qd_rad_s": float(np.max(fid[:, 6:])),
        "rk4_vs_cvodes_q_rad": float(np.max(err[:, :6])),
        "rk4_vs_cvodes_qd_rad_s": float(np.max(err[:, 6:])),
        "max_kinetic_energy_J": float(np.max(kinetic)),
        "energy_drift_rk4_J": float(np.sum(balance["rk4"])),
        "energy_drift_cvodes_J": float(np.sum(balance["cvodes"])),
        "energy_balance_rk4_max_period_J": float(np.max(np.abs(balance["rk4"]))),
        "applied_work_J": float(np.sum(ends["cvodes"][:, 12])),
    }


def markdown(res: dict) -> str:
    return "\n".join([
        f"Plant RK4 at {res['plant_step_s'] * 1e3:g} ms against CVODES (abstol = reltol = "
        f"{res['tolerance']:g}) on the run's own {res['plant_steps']} plant inputs, each of "
        f"{res['periods']} periods of {res['period_s'] * 1e3:g} ms from the logged state:",
        "",
        "| quantity | value |", "|---|---|",
        f"| RK4 − CVODES at the end of a period, max over the scene, q | "
        f"{res['rk4_vs_cvodes_q_rad']:.2e} rad |",
        f"| RK4 − CVODES at the end of a period, max over the scene, q̇ | "
        f"{res['rk4_vs_cvodes_qd_rad_s']:.2e} rad/s |",
        f"| energy drift over the scene, Σ (E − E₀ − W) per period, RK4 | "
        f"{res['energy_drift_rk4_J']:.2e} J (largest period {res['energy_balance_rk4_max_period_J']:.1e} J) |",
        f"| energy drift over the scene, CVODES | {res['energy_drift_cvodes_J']:.2e} J |",
        f"| largest kinetic energy | {res['max_kinetic_energy_J']:.3g} J |",
        f"| work of tau, F_r and friction over the scene | {res['applied_work_J']:.3g} J |",
        f"| replayed RK4 − logged state (fidelity of the replay) | "
        f"{res['replay_vs_log_q_rad']:.1e} rad, {res['replay_vs_log_qd_rad_s']:.1e} rad/s |",
    ])
