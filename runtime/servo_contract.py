"""The servo contract: the ``key = value`` config the executables read (hapgen_servo,
hapgen_admittance, hapgen_robot_sim), its keys and defaults as runtime/servo/servo.cpp's
DEFAULTS table has them, the model backends, and the size limits of a run that
runtime/servo/servo.hpp checks too.  tests/test_scene.py writes the key list out
independently; tests/test_scene_reference.py checks the defaults against servo.cpp.
The scene files and their validation are :mod:`hapgen.runtime.scene_schema`.
"""
from __future__ import annotations

CONFIG_NAME = "servo.cfg"
LOG_NAME = "servo.csv"

# The executable's keys and defaults (servo contract).  Vectors are lists.
DEFAULTS = {
    "duration": 10.0,                   # s
    "controller_rate": 1000,            # Hz
    "plant_rate": 10000,                # Hz
    "log": LOG_NAME,
    "log_every": 1,                     # controller ticks per log row
    "seed": 1,
    "display": "torus",
    "torus.L1": 0.2,                    # m
    "torus.L2": 0.08,                   # m
    "torus.theta_start": [0.0, 0.0],    # rad
    "gains.kp": 5000.0,                 # N/m
    "gains.kd": 100.0,                  # N s/m
    "gains.kp_orient": 50.0,            # N m/rad
    "gains.kd_orient": 2.0,             # N m s/rad
    "robot.q0": [0.0, -1.0, 0.45, 0.0, 1.1, 0.0],                       # rad
    "robot.torque_limit": [97.6, 186.4, 89.4, 24.2, 20.1, 21.3],        # N m
    "robot.joint_lower": [-2.79, -3.93, -0.79, -1.92, -1.75, -4.64],    # rad
    "robot.joint_upper": [2.79, 0.79, 3.93, 2.97, 1.75, 4.64],          # rad
    "robot.encoder_resolution": 1e-5,   # rad per count
    "ft.noise_force": 0.1,              # N
    "ft.noise_torque": 0.005,           # N m
    "ft.limit": [133.0, 133.0, 266.0, 11.3, 11.3, 11.3],                # N, N m
    "ft.cutoff": 30.0,                  # Hz
    "velocity.cutoff": 200.0,           # Hz
    "user.mode": "hand",
    "user.hand_k": 300.0,               # N/m
    "user.hand_d": 20.0,                # N s/m
    "user.normal_push": 0.0,            # N
    "user.path": "circle",
    "user.circle_center": [0.0, 0.0],   # rad
    "user.circle_radius": [0.3, 0.5],   # rad
    "user.circle_period": 5.0,          # s
    "user.waypoints": [0.0, 0.0, 0.0],  # (theta1 rad, theta2 rad, t s) triples
    "user.script": [0.0, 0.0, 0.0, 0.0],  # (t s, Fx N, Fy N, Fz N) quadruples
    "shift.n": 12.0,
    "shift.gate": 0.25,                 # rad
    "shift.channel": 0.06,              # rad
    "shift.travel": 0.35,               # rad
    "shift.k_wall": 20000.0,            # N/m
    "shift.d_wall": 100.0,              # N s/m
    "shift.detent": 8.0,                # N
    "shift.detent_at": 0.25,            # rad
    "shift.push": 2.0,                  # N
    "shift.push_threshold": 3.0,        # N
    "safety.jitter_limit": 0.0005,      # s
    "safety.watchdog": 0.005,           # s
    "fault.nan_sensor_at": -1.0,        # s (< 0: off)
    "fault.stall_at": -1.0,
    "fault.ft_overrange_at": -1.0,
    "fault.jitter_at": -1.0,
    "torus.offset": 0.0,                # m, start off the torus along its normal
    "user.script_moment": [0.0, 0.0, 0.0, 0.0],  # (t s, Mx, My, Mz N m) quadruples, base frame
    # the admittance display of the dumbbell (display = "dumbbell", hapgen_admittance)
    "dumbbell.m_D": 8.0, "dumbbell.m_w1": 1.0, "dumbbell.m_w2": 1.0,   # kg
    "dumbbell.r": 0.02, "dumbbell.R": 0.06, "dumbbell.L": 0.3,        # m
    "dumbbell.g": 0.0,                  # m/s^2 (7.1: gravity off)
    "dumbbell.surface": "none",         # none | frictionless | rolling
    "dumbbell.z_s": -0.3,               # m, the plane z = z_s in the robot's base frame
    "dumbbell.box": 0.15,               # m, half-size of the virtual box round the start
    "dumbbell.k_box": 2000.0,           # N/m
    "dumbbell.d_box": 300.0,            # N s/m
    "admittance.kp": 400.0,             # 1/s^2, joint PD of (4.7)
    "admittance.kv": 40.0,              # 1/s
    "admittance.kc": 50.0,              # 1/s, drift correction of the integrated q_d
    "admittance.dls_eps": 0.05,         # damped least squares below this singular value
    "admittance.dls_lambda": 0.05,
    "dumbbell.integrator": "rk4",       # rk4 | euler | semi_implicit_euler | midpoint
    "safety.passivity_limit": 0.5,      # J, energy the display may generate before it stops
    "user.grip_path": [0.0, 0.0, 0.0, 0.0],  # (t s, dx, dy, dz m) quadruples: the grip's motion
    "user.hand_k_rot": 2.0,             # N m/rad, the grip's rotational stiffness
    "user.hand_d_rot": 0.05,            # N m s/rad
    "dumbbell.angle_box": 1.0,          # rad, half-size of the angular box round the start
    "dumbbell.k_angle_box": 5.0,        # N m/rad
    "dumbbell.d_angle_box": 0.5,        # N m s/rad
    "dumbbell.wheels": "free",          # free | rigid | locked (rigid, locked: surface none)
    "admittance.min_mass_1kHz": 0.0076,  # kg: refused below this x 1000/rate (hapgen stability)
    "admittance.min_inertia_1kHz": 7.6e-5,  # kg m^2: ... x (1000/rate)^1.25
    "robot.friction_comp_velocity": 0.001,  # rad/s, Coulomb step of the compensation
    # sustained torque saturation and chatter stop the run (servo.hpp, TorqueMonitor)
    "safety.saturation_window": 0.2,    # s
    "safety.saturation_fraction": 0.5,  # of the window a joint may sit on its torque limit
    "safety.chatter_window": 0.5,       # s
    "safety.chatter_rate": 10.0,        # 1/s, reversals of a saturated torque between limits
    "robot.friction_comp_mode": "stick",  # stick | speed | resolution (servo.hpp, FrictionCompensator)
    # the link to the robot process, read only with --realtime (servo/robot_link.cpp)
    "realtime.sample_timeout": 0.005,   # s
    "realtime.max_lost": 2,             # samples in a row
    "realtime.peer_timeout": 0.5,       # s
    "realtime.phase": 0.25,             # of a period, after the sample
    # the model-call seam (runtime/servo/backends.hpp): which implementation of each model
    # the loop calls; "" = this build's casadi/<model> for the .casadi files (expanded by
    # CMake from generated/<model>/casadi/<model>_functions.casadi.tar.gz)
    "backend.puma560": "c",             # c | casadi_c | casadi
    "backend.torus": "c",
    "backend.dumbbell": "c",            # the hybrid module's functions (admittance display)
    "backend.casadi_dir": "",
    "log_digits": 9,                    # significant digits of the CSV log (17: exact)
    "plant_trace": "",                  # file of the plant's inputs per step ("" off)
}

BACKENDS = ("c", "casadi_c", "casadi")  # ours, CasADi's generated C, casadi::Function::load

# Size limits of a run (runtime/servo/servo.hpp checks the same): beyond them the run
# would exhaust memory or take hours.
MAX_RATE = 10_000_000                   # Hz, controller_rate and plant_rate
MAX_PLANT_STEPS = 1e7                   # duration x plant_rate
MAX_LOG_ROWS = 1e6                      # duration x controller_rate / log_every
MAX_LOG_EVERY = 10**9
MAX_SEED = 2**53                        # the executable reads numbers as doubles
