"""The meanings of the scene keys, part of the schema of :mod:`hapgen.runtime.scene_schema`
(which fills them into its ``TABLES``): what each table and key means, and the defaults
of the keys only the runner reads (the others' defaults are the servo contract's,
``scene_schema.DEFAULTS``).  Units, forms and bounds are in ``TABLES``.

Kept apart from TABLES so that a key added there is one line, and the schema module
stays one job; tests/test_scene_reference.py requires a meaning here for every key, and
runtime/scenes/REFERENCE.md is rendered from both (``hapgen run --reference``,
:mod:`hapgen.runtime.scene_reference`).
"""
from __future__ import annotations


class Derived(str):
    """A default that depends on the scene, described in words."""


TABLE_MEANINGS = {
    "scene": "the run: its name, length, rates and the models it links",
    "display": "what the handle renders: the torus of 7.2, the H-pattern shift of 7.3 "
               "(Lamé walls in the (theta2, theta1) patch of the torus) or the dumbbell "
               "of 7.1 (admittance display)",
    "gains": "the control law (5.16) and the orientation PD (5.64) of the torus and shift "
             "displays",
    "robot": "the simulated PUMA 560: start, torque and joint limits, encoders, friction "
             "compensation",
    "sensor": "the six-axis force/torque transducer (6.3) and the velocity filter",
    "user": "the simulated hand: a spring-damper towards a moving target, a grip, or a "
            "scripted force and moment",
    "dumbbell": "the virtual dumbbell of 3.2 (display kind \"dumbbell\"): masses, sizes, "
                "the plane, the virtual boxes",
    "admittance": "the admittance controller of 4.1 (display kind \"dumbbell\"): joint PD, "
                  "inverse kinematics, the smallest displayable mass and inertia",
    "safety": "the monitors that stop the run (exit 3): timing, watchdog, passivity, "
              "torque saturation and chatter",
    "fault": "injected faults, each from a time on (for the tests of the monitors)",
    "accuracy": "the accuracy the scene needs of the PUMA model: H, g and C qd pruned to "
                "the workspace and checked along the run's log",
    "outputs": "where the log, plots and summary go",
    "backends": "which implementation of each model the loop calls (runtime/servo/backends.hpp): "
                "our generated C, CasADi's generated C, or the saved CasADi Functions",
    "realtime": "`hapgen run --realtime` only: the link between the real-time control thread "
                "and the robot process (protocol: runtime/README.md)",
}

MEANINGS = {
    "scene": {
        "name": "the scene's name, in the output directory and the plots' titles",
        "description": "one line saying what the scene shows (`hapgen run --list`)",
        "duration": "simulated time of the run; at least one controller period, and "
                    "duration x plant_rate <= 1e7 steps",
        "controller_rate": "rate of the controller (and of the log rows); must divide "
                           "plant_rate",
        "plant_rate": "rate at which the PUMA (RK4) and the hand are integrated",
        "seed": "seed of the sensor noise",
        "log_every": "one log row every this many controller ticks; the log has at most "
                     "1e6 rows",
        "models": "the generated models the executable links (regenerated if missing); "
                  "\"dumbbell\" is needed for display kind \"dumbbell\"",
    },
    "display": {
        "kind": "the display: \"torus\" (7.2), \"shift\" (7.3) or \"dumbbell\" (7.1, run by "
                "hapgen_admittance)",
        "offset": "start of the handle off the torus along its outward normal",
        "L1": "major radius of the torus (its centre circle); larger than L2",
        "L2": "tube radius of the torus",
        "theta_start": "the torus angles (theta1, theta2) of the handle's start point",
        "pattern": "a named H pattern, setting gate, channel and travel (wide: 0.25, 0.06, "
                   "0.35 rad; narrow: 0.15, 0.03, 0.35 rad); shift only",
        "n": "exponent of the Lamé walls of the shift pattern (4.26)-(4.29); shift only",
        "gate": "half-width of the H's cross gate; larger than channel; shift only",
        "channel": "half-width of the H's channels; shift only",
        "travel": "half-length of the channels; larger than channel; shift only",
        "k_wall": "stiffness of the pattern's walls; shift only",
        "d_wall": "damping of the pattern's walls; shift only",
        "detent": "peak force of the detent click; shift only",
        "detent_at": "|theta2| at which the detent clicks; shift only",
        "push": "the friction-compensating push along the user's tangential force (1.2); "
                "shift only",
        "push_threshold": "tangential force above which the push acts; shift only",
    },
    "gains": {
        "kp": "stiffness of the control law (5.16) pulling the handle to the display",
        "kd": "damping of the control law (5.16)",
        "kp_orient": "stiffness of the orientation PD (5.64)",
        "kd_orient": "damping of the orientation PD (5.64)",
    },
    "robot": {
        "q0": "joint angles at the start (within the joint range)",
        "torque_limit": "saturation of each joint's torque command",
        "joint_lower": "lower joint limits (the monitor stops the run beyond them)",
        "joint_upper": "upper joint limits, each above joint_lower",
        "encoder_resolution": "quantisation of the joint encoders",
        "friction_comp_velocity": "speed over which the compensated Coulomb friction "
                                  "steps from one sign to the other",
        "friction_comp_mode": "friction compensation: \"stick\" (the APPENDIX law on the "
                              "differentiated speed from one encoder count per period up, "
                              "below it the Coulomb level in the direction of the net "
                              "drive), \"speed\" (the APPENDIX law on the differentiated "
                              "speed: buzzes at rest) or \"resolution\" (a deadband of one "
                              "encoder count per period, then the direction of the net "
                              "drive, faded by the speed); see runtime/README.md",
    },
    "sensor": {
        "noise_force": "standard deviation of the transducer's force noise",
        "noise_torque": "standard deviation of the transducer's moment noise",
        "limit": "range of the transducer per axis (Fx, Fy, Fz, Mx, My, Mz); beyond it "
                 "the run stops",
        "cutoff": "first-order filter of the measured wrench; below controller_rate / 2",
        "velocity_cutoff": "first-order filter of the differentiated joint speeds; below "
                           "controller_rate / 2",
    },
    "user": {
        "mode": "the simulated user: \"none\", \"script\" (the scripted force only), "
                "\"hand\" (a spring-damper to a target moving on the torus) or \"grip\" "
                "(springs to the handle's start pose moved by grip_path; dumbbell)",
        "grip_path": "grip mode: the grip's displacement from the start pose at times t "
                     "(linear in between, held outside)",
        "hand_k_rot": "grip mode: rotational stiffness of the grip",
        "hand_d_rot": "grip mode: rotational damping of the grip",
        "hand_k": "stiffness of the hand's spring (hand and grip modes)",
        "hand_d": "damping of the hand (hand and grip modes)",
        "normal_push": "hand mode: force along the torus' outward normal on top of the "
                       "spring",
        "path": "hand mode: the target's path, a \"circle\" in the torus angles or "
                "\"waypoints\"",
        "circle_center": "circle path: its centre in (theta1, theta2)",
        "circle_radius": "circle path: its radii in theta1 and theta2",
        "circle_period": "circle path: time of one turn",
        "waypoints": "waypoints path: the target's torus angles at times t (linear in "
                     "between, held outside); needed for path = \"waypoints\"",
        "script": "the scripted force on the handle at times t (base frame; linear in "
                  "between, held outside): the user's force in mode \"script\" (needed "
                  "there), added to the grip's in mode \"grip\"",
        "script_moment": "the scripted moment on the handle at times t (base frame; linear "
                         "in between, held outside), in modes \"script\" and \"grip\"",
    },
    "dumbbell": {
        "m_D": "mass of the axle (warned about above 1e4 kg)",
        "m_w1": "mass of wheel 1",
        "m_w2": "mass of wheel 2",
        "r": "axle radius; smaller than R",
        "R": "wheel radius",
        "L": "axle length, wheel to wheel; at least R",
        "g": "gravity (7.1 runs without)",
        "surface": "the plane z = z_s: \"none\", \"frictionless\" (the wheels slide) or "
                   "\"rolling\" (no slip)",
        "z_s": "height of the plane in the robot's base frame",
        "box": "half-size of the virtual box round the start position",
        "angle_box": "half-size of the angular box round the start orientation (rotation "
                     "vector)",
        "k_angle_box": "stiffness of the angular box",
        "d_angle_box": "damping of the angular box",
        "k_box": "stiffness of the box's faces",
        "d_box": "damping of the box's faces",
        "wheels": "\"free\" (every contact mode), \"rigid\" or \"locked\" to the axle "
                  "(free space only)",
        "integrator": "integrator of the dumbbell's hybrid model",
    },
    "admittance": {
        "kp": "stiffness of the joint PD of (4.7)",
        "kv": "damping of the joint PD of (4.7)",
        "kc": "gain of the correction of the integrated q_d towards the dumbbell's pose",
        "dls_eps": "smallest singular value of J_r below which the damped least squares "
                   "inverse damps",
        "dls_lambda": "largest damping of the damped least squares inverse",
        "min_mass_1kHz": "lightest dumbbell displayed at 1 kHz (scaled by 1000/rate); a "
                         "lighter one is refused at start (`hapgen stability`)",
        "min_inertia_1kHz": "smallest principal inertia displayed at 1 kHz (scaled by "
                            "(1000/rate)^1.25); a smaller one is refused at start",
    },
    "safety": {
        "jitter_limit": "largest deviation of a controller period from 1/controller_rate",
        "watchdog": "the power is cut when no torque command arrives for this long (6.4)",
        "passivity_limit": "energy the display may generate (passivity observer) before "
                           "it stops",
        "saturation_window": "window of the torque-saturation monitor",
        "saturation_fraction": "the run stops when a joint sat on its torque limit for "
                               "more than this fraction of the window (1: off)",
        "chatter_window": "window of the chatter monitor",
        "chatter_rate": "the run stops when a saturated torque reversed between its "
                        "limits more than rate x window times in the window",
    },
    "fault": {
        "nan_sensor_at": "from this time the transducer reads NaN",
        "stall_at": "from this time the controller sends no torque (the watchdog trips)",
        "ft_overrange_at": "from this time the transducer reads beyond its range",
        "jitter_at": "at this time one controller period is late",
    },
    "accuracy": {
        "tolerance": "largest error allowed of the pruned H, g and C qd",
        "relative": "the tolerance is relative to the size of each function",
        "workspace": "the box the model is pruned to: the \"scene\" (its joint range and "
                     "speeds) or the run's \"trajectory\"",
    },
    "outputs": {
        "dir": "the output directory (`hapgen run --out` overrides it)",
        "plots": "write the PNG plots",
        "log_digits": "significant digits of the CSV log's numbers (17: the exact doubles, "
                      "for comparing backends)",
    },
    "backends": {
        "puma560": "the PUMA 560's functions (plant, controller, friction compensation): "
                   "\"c\" ours, \"casadi_c\" CasADi's generated C, \"casadi\" the saved "
                   "Functions through CasADi's C++ library",
        "torus": "the torus' functions (the controller's (5.19) and the simulated hand), as "
                 "for puma560",
        "dumbbell": "the dumbbell's functions (the admittance display's hybrid simulation, "
                    "runtime/hybrid: every mode's speeds, projection and right-hand side, the "
                    "contact constraints, energy, heights and quaternion kinematics), as for "
                    "puma560",
        "casadi_dir": "where the \"casadi\" backend loads <model>_<function>_ca.casadi from "
                      "(a user's own Functions); empty: the build's casadi/<model>, which "
                      "the build expands from generated/<model>/casadi/"
                      "<model>_functions.casadi.tar.gz",
    },
    "realtime": {
        "sample_timeout": "a sample older than this at its deadline (or none) stops the run "
                          "safely",
        "max_lost": "lost samples in a row tolerated; one more stops the run safely",
        "peer_timeout": "the robot process cuts power and exits after this long without a "
                        "command",
        "phase": "when in the period the controller writes its torques, after reading the "
                 "sample",
    },
}

RUNNER_DEFAULTS = {
    ("scene", "name"): Derived("the file's name without .toml"),
    ("scene", "description"): "",
    ("scene", "models"): Derived('["puma560", "torus"], and "dumbbell" for kind "dumbbell"'),
    ("display", "pattern"): Derived("none: gate, channel and travel as given"),
    ("accuracy", "tolerance"): 1e-3,
    ("accuracy", "relative"): False,
    ("accuracy", "workspace"): "scene",
    ("outputs", "dir"): Derived("out/<scene name>"),
    ("outputs", "plots"): True,
}
