"""Speed against error of the integrators (issue 7): the dumbbell's nine constraint modes
(the hybrid C module) and the PUMA 560 plant (the generated forward dynamics).

Systems
-------
* ``dumbbell/<mode>`` for every mode of :data:`hapgen.runtime.dumbbell_hybrid.MODE_NAMES`, run as
  a model of its own the way :func:`hapgen.runtime.dumbbell_hybrid.drift` runs it: contacts
  bilateral (no impacts, no releases), no applied load, free flight (free, rigid, locked)
  without gravity, the contact modes with g = 9.81 m/s^2 (the plane does no work, so
  E = T + V is conserved), and drift()'s seeded start (seed 3: a pose on the mode's
  contact manifold, random independent speeds in [-1, 1], accepted once the mode holds
  with normal forces > 0.5 N).  ``correct_drift`` is **off**: the figures are those of the
  raw method (with it on, the module projects the pose and the speeds back after each
  step).  The integrators are the C module's own (``dbh_config.integrator``): euler,
  semi_implicit_euler (speeds first, then the pose from the new speeds), explicit
  midpoint, rk4; right-hand-side evaluations per step 1, 2, 2, 4 (the C semi-implicit
  Euler evaluates the derivative again at the new speeds for the pose rates).
* ``puma560``: the generated ``forward_dynamics`` of model puma560 through
  :class:`hapgen.codegen.evaluate.CEvaluator` (spec inputs q, qd, tau, F_r; the parameter
  struct with every friction parameter B_pos_i, B_neg_i, Tc_pos_i, Tc_neg_i = 0, so the
  arm is conservative), tau = 0, F_r = 0, gravity on: a free-swinging arm started at
  :data:`PLANT_Q0` with joint speeds :data:`PLANT_QD0`.  Energy
  E = 1/2 qd^T H(q) qd + P(q) from the generated ``inertia`` and ``potential_energy``.
  Integrators in Python (:func:`euler_step` ... :func:`implicit_midpoint_step`): explicit
  Euler, semi-implicit Euler (qd first, then q from the new qd), explicit midpoint, RK4
  (1, 1, 2, 4 forward_dynamics per step), and the implicit midpoint rule in canonical
  coordinates (below).

Implicit midpoint and the q-dependent mass matrix
-------------------------------------------------
The arm's equations in (q, qd) are not in canonical form: the symplectic structure lives
in (q, p) with p = H(q) qd, and (q, qd) -> (q, p) is a nonlinear change of coordinates.
The implicit midpoint rule is symplectic in canonical coordinates but is invariant only
under *affine* changes of coordinates, so applied to (q, qd) it would keep only its
symmetry (time reversibility, second order, A-stability) and the linear invariants, and
would not be symplectic.  It is therefore applied to Hamilton's equations

    q' = H(q)^-1 p = qd,      p' = dL/dq = 1/2 qd^T (dH/dq) qd - g(q) = Hdot qd - C qd - g,

with y = (q, p), y_{n+1} = y_n + h F((y_n + y_{n+1}) / 2).  This map is symplectic
(it preserves dq ^ dp) and symmetric; energy is not conserved exactly (it is not a
quadratic invariant), but its error stays bounded, O(h^2), without secular drift (backward
error analysis: the method conserves a modified Hamiltonian exponentially long).  One
evaluation of F costs three generated functions: qd = H^-1 p as ``forward_dynamics(q, 0,
p, 0)`` with g0 = 0 (Cholesky in C), ``inertia_dot`` (Hdot) and ``inverse_dynamics(q, qd,
0, 0)`` = C qd + g (friction is zero).  The stage equation is solved by fixed-point
iteration from the predictor y_n + h/2 F(previous midpoint), to |change| <= 1e-13 (q in
rad, p relative to max(1, |p|)), at most 60 iterations; a step that does not converge
fails the run (so its largest stable step is the iteration's convergence limit, about
h L = 2, not the method's: the method itself is A-stable).  Evaluations per step = the
iterations (reported: mean and max per run).

Figures (one row per system x integrator x step h)
--------------------------------------------------
Deterministic (:data:`RESULT_FIELDS`; the same wherever the run took place):

* ``err``: error of the final state at t = T against a reference, = max(err_q, err_v);
  ``err_q`` max abs error of the positions (dumbbell: axle centre [m], unit quaternion
  (sign-aligned), wheel angles [rad]; PUMA: q [rad]), ``err_v`` max abs error of the speeds
  divided by max |speed| of the reference (dumbbell: all eight u; PUMA: qd).  Reference: RK4
  at h_ref = 1e-4 s / 2^k, halved until two references (h_ref, h_ref / 2) differ by at most
  :attr:`Settings.ref_tol` in the same norm; the one at h_ref / 2 is the reference and
  ``ref_diff`` the difference; errors below 10 ref_diff are flagged ``at_ref_floor``;
* ``energy_drift``: max over the samples (about :attr:`Settings.samples` per run) of
  |E(t) - E(0)| / max T(t) over [0, T]; ``energy_drift_half`` the same over [0, T/2]
  (~ equal: bounded; ~ half: growing linearly);
* ``gap``: max |gap| of the touching wheels (the position constraints), ``vel_residual``
  max |A u| / max |u| (velocity constraints), contact modes only;
* ``rhs_per_s``: right-hand-side evaluations per simulated second (for the implicit
  midpoint: its mean iterations / h), and for the PUMA the generated-C calls per
  simulated second of each function (``c_calls``).

Timing (:data:`TIMING_FIELDS`; kept apart, never compared):

* ``c_s_per_s`` — seconds of C per simulated second.  Dumbbell: **measured**, a C loop
  (compiled into ``<build>/integrators/``) calling ``dbh_step`` n times between two
  clock_gettime(CLOCK_THREAD_CPUTIME_ID) (CPU time, so that other load on the machine
  does not count; caches are shared all the same), median of 3 repeats of
  min(n, :attr:`Settings.c_timed_steps`) steps; it
  includes the module's per-step work besides the right-hand sides (speed projection,
  kinetic energy, quaternion normalisation), so it is not proportional to ``rhs_per_s``.
  PUMA: **estimated**, sum over functions of calls per simulated second x the ns per call
  of ``<build>/bench_puma560`` (``ours_ns``, one fixed input, warm caches); the numpy
  arithmetic of the step is not in it;
* ``py_s_per_s`` — CPU seconds (time.thread_time) per simulated second of the step loop in
  Python (median
  of 3 repeats of min(n, :attr:`Settings.py_timed_steps`) steps): dumbbell ``Hybrid.step``
  through ctypes (the ctypes marshalling and the Python loop, several microseconds per
  step, **included**); PUMA the Python integrators calling the C functions through
  ctypes, dominated by ctypes and numpy, not by the C.

Largest stable step (per system and integrator): the largest h at which a run of
:attr:`Settings.stable_T` (1 s; 0.5 s with --quick) stays finite (no error from the C
module, no failed implicit iteration) and keeps the energy drift (as above, over the run)
below :attr:`Settings.stable_energy` (10 % of max T): from h = 1e-3 s doubled (or halved)
to the first change of the verdict, then 5 bisections in log h (resolution 2 %); this
assumes one stable interval below the limit.  Capped at stable_T / 5.

``python3 -m hapgen.runtime.studies.integrators --out out/integrators [--quick]`` writes
integrators.{md,csv,json}, integrators_rhs.png and integrators_time.png (error against
each cost figure, a panel per system); the runs go through
:func:`hapgen.runtime.studies.sweeps.run_tasks` (``--scheduler`` for Dask: the workers must see the same
checkout and build directory).

Modules, one job each
---------------------
``settings`` the fixed choices and the run settings; ``build`` the CMake targets, the C
timing loop and bench_puma560's ns per call; ``dumbbell`` the hybrid module's runs and
timings; ``methods`` the plant's integrators (explicit ones and the implicit midpoint);
``plant`` the PUMA through its generated C, its runs and timings; ``tasks`` the
independent tasks (run, reference, stability, long energy) and their list; ``results``
running them and the rows, orders and summary; ``report`` the Markdown, CSV, JSON and PNG
files; ``cli`` the command line.
"""
from __future__ import annotations

from .build import bench_ns, build, loop_library
from .cli import add_arguments, main, run_args
from .dumbbell import dumbbell_run, dumbbell_sim, dumbbell_start, dumbbell_timing
from .methods import (EXPLICIT, IterationError, euler_step, implicit_midpoint_step,
                      midpoint_step, rk4_step, semi_implicit_euler_step)
from .plant import Plant, plant, plant_run, plant_timing
from .report import (PLOTS, long_table, plot_grid, reference_table, summary_table,
                     system_table, write_files, write_report)
from .results import ORDER_WINDOW, collect, observed_orders, order_points, summarise
from .settings import (COLOURS, DRIFT_SEED, FIELDS, FRICTION_PREFIXES, FULL, G_CONTACT,
                       IMID_MAX_ITER, IMID_TOL, INTEGRATORS, MODES, ORDER, PLANT,
                       PLANT_FUNCTIONS, PLANT_INTEGRATORS, PLANT_Q0, PLANT_QD0, QUICK,
                       RESULT_FIELDS, RHS_PER_STEP, SYSTEMS, TIMING_FIELDS, TOLERANCES,
                       Settings, integrators_of, kind_of, n_steps)
from .tasks import (LONG_WINDOWS, long_energy, make_tasks, reference, run_task, stability,
                    state_error)
