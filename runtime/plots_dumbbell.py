"""Figures and figures of merit of an admittance run (display = dumbbell, 4.1 and 7.1),
from the CSV log of ``hapgen_admittance``.

* :func:`read_log` — the CSV as ``{column name without unit: numpy array}``;
* :func:`summarize` — tracking error of the handle against the dumbbell (the thesis
  reports below 0.005 m), orientation error, the constraint modes visited, the dumbbell's
  energy against the work of the user's force, joint torques against their limits, timing;
* :func:`write_plots` — PNGs like Figures 7.1-7.23: for each axis x, y, z the user's force,
  the dumbbell's velocity, and the dumbbell's and the handle's positions (7.1-7.3, 7.7-7.9,
  7.13-7.18, 7.20-7.22); the same for the moment, angular velocity and orientation (7.4-7.6,
  7.10-7.12, 7.19, 7.23); the tracking errors with the constraint mode and the passivity
  observer; and the path seen from above with the wheel spins (rolling, steering, lift-off).

Units: m, s, N, rad, J, as in the CSV header.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from hapgen.codegen.reports import markdown_table, save_figure, write_json, write_markdown
from hapgen.runtime import plots

COLUMNS = (["t"] + [f"q{i}" for i in range(1, 7)] + [f"tau{i}" for i in range(1, 7)]
           + ["x", "y", "z", "xd", "yd", "zd", "e_pos", "e_rot", "vd_x", "vd_y", "vd_z",
              "F_x", "F_y", "F_z", "sigma_min", "mode", "E", "W_user", "D", "M_x", "M_y", "M_z",
              "wd_x", "wd_y", "wd_z", "rd_x", "rd_y", "rd_z", "rr_x", "rr_y", "rr_z", "spin1",
              "spin2"])
MODE_NAMES = ("free", "rigid", "locked", "sliding_w1", "sliding_w2", "sliding_both",
              "rolling_w1", "rolling_w2", "rolling_both")
THESIS_TRACKING = 0.005          # m, 7.1
PLOT_FILES = ("cartesian_motion.png", "tracking.png", "angular_motion.png", "plane_view.png")


def read_log(path) -> dict[str, np.ndarray]:
    path = Path(path)
    with path.open() as fh:
        names = [re.sub(r"\[.*\]$", "", h.strip()) for h in fh.readline().strip().split(",")]
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        raise ValueError(f"{path}: the log lacks the columns {', '.join(missing)}")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(names)}


def work_of_user(log) -> np.ndarray:
    """Cumulative work of the (filtered, measured) user force on the dumbbell, J."""
    p = sum(log[f"F_{a}"] * log[f"vd_{a}"] for a in "xyz")
    return np.concatenate([[0.0], np.cumsum(np.diff(log["t"]) * 0.5 * (p[1:] + p[:-1]))])


def summarize(log: dict, config: dict, result: dict | None = None, name: str = "") -> dict:
    result = result or {}
    limits = config["robot.torque_limit"]
    taus = [{"joint": j, "max": plots._max_abs(log[f"tau{j}"]), "limit": limits[j - 1],
             "fraction_of_limit": plots._max_abs(log[f"tau{j}"]) / limits[j - 1]}
            for j in range(1, 7)]
    modes = sorted({MODE_NAMES[int(m)] for m in log["mode"]}) if len(log["mode"]) else []
    energy = log["E"] - log["E"][0] if len(log["E"]) else log["E"]
    return {
        "scene": name, "display": "dumbbell", "status": result.get("status", ""),
        "reason": result.get("reason", ""), "t_end": result.get("t_end"),
        "rows": int(len(log["t"])),
        "tracking_max": plots._max_abs(log["e_pos"]), "thesis_tracking": THESIS_TRACKING,
        "orientation_error_max": plots._max_abs(log["e_rot"]),
        "modes": modes,
        "mode_sequence": [MODE_NAMES[int(m)] for i, m in enumerate(log["mode"])
                          if i == 0 or m != log["mode"][i - 1]],
        "passivity_min": float(np.min(log["D"])) if len(log["D"]) else float("nan"),
        "angle_max": float(np.max(np.abs([log[f"rd_{a}"] for a in "xyz"]))) if len(log["t"])
        else float("nan"),
        "spin_max": float(np.max(np.abs([log["spin1"], log["spin2"]]))) if len(log["t"])
        else float("nan"),
        "energy_change": float(energy[-1]) if len(energy) else float("nan"),
        "work_of_user": float(work_of_user(log)[-1]) if len(energy) else float("nan"),
        "sigma_min": float(np.min(log["sigma_min"])) if len(energy) else float("nan"),
        "tau": taus,
        **{k: result.get(k) for k in ("controller_ns_median", "controller_ns_p99",
                                      "plant_ns_median", "wall_s", "realtime_factor", "steps")},
    }


def summary_markdown(s: dict) -> str:
    g = plots._g
    status = (s["status"] or "n/a") + (f" ({s['reason']})" if s["reason"] else "")
    lines = [f"# Scene {s['scene']}: summary", "",
             f"display: dumbbell (admittance); status: {status}; t_end = {g(s['t_end'])} s; "
             f"{s['rows']} log rows", "",
             markdown_table(["figure of merit", "value"], [
                 ("max tracking error abs(x_d - x_r)", f"{g(s['tracking_max'])} m (thesis "
                  f"7.1: below {s['thesis_tracking']:g} m)"),
                 ("max orientation error", f"{g(s['orientation_error_max'])} rad"),
                 ("constraint modes visited", ", ".join(s["modes"])),
                 ("mode sequence", " > ".join(s["mode_sequence"][:12])),
                 ("passivity observer, smallest D (< 0: energy generated)",
                  f"{g(s['passivity_min'])} J"),
                 ("largest rotation from the start / wheel spin",
                  f"{g(s['angle_max'])} rad / {g(s['spin_max'])} rad/s"),
                 ("dumbbell energy change / work of the user's force",
                  f"{g(s['energy_change'])} / {g(s['work_of_user'])} J"),
                 ("smallest singular value of J_r", g(s["sigma_min"])),
                 ("controller: median / p99", f"{g(s['controller_ns_median'], '.0f')} / "
                  f"{g(s['controller_ns_p99'], '.0f')} ns"),
                 ("plant step: median", f"{g(s['plant_ns_median'], '.0f')} ns"),
                 ("real-time factor", g(s["realtime_factor"], ".3g"))]),
             "", plots.tau_table(s["tau"])]
    return "\n".join(lines) + "\n"


def write_summary(summary: dict, out_dir) -> str:
    """Write summary.json (a missing figure, NaN, as null) and summary.md into ``out_dir``;
    return the markdown."""
    out_dir = Path(out_dir)
    write_json(out_dir / "summary.json", summary)
    text = summary_markdown(summary)
    write_markdown(out_dir / "summary.md", text)
    return text


def write_plots(log: dict, config: dict, out_dir, title: str = "", result=None) -> list[Path]:
    from matplotlib.figure import Figure

    out_dir = Path(out_dir)
    t = log["t"]
    fig = Figure(figsize=(13, 9), constrained_layout=True)
    axes = fig.subplots(3, 3, sharex=True)
    for row, a in enumerate("xyz"):
        axes[row, 0].plot(t, log[f"F_{a}"])
        axes[row, 0].set_ylabel(f"F_{a} [N]")
        axes[row, 1].plot(t, log[f"vd_{a}"])
        axes[row, 1].set_ylabel(f"v_{a} [m/s]")
        axes[row, 2].plot(t, log[f"{a}d"], label="dumbbell")
        axes[row, 2].plot(t, log[a], "--", label="handle")
        axes[row, 2].set_ylabel(f"{a} [m]")
    axes[0, 0].set_title("(a) user's force (filtered)")
    axes[0, 1].set_title("(b) dumbbell velocity")
    axes[0, 2].set_title("(c) position: dumbbell and handle")
    axes[0, 2].legend()
    for ax in axes[2]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"{title}: Cartesian motion (cf. Figures 7.1-7.3, 7.13-7.15, 7.20-7.22)")
    p1 = out_dir / PLOT_FILES[0]
    save_figure(fig, p1, dpi=110)

    fig = Figure(figsize=(11, 6), constrained_layout=True)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(t, 1000 * log["e_pos"], label="position error [mm]")
    ax1.plot(t, 1000 * log["e_rot"], label="orientation error [mrad]")
    ax1.axhline(1000 * THESIS_TRACKING, color="k", ls=":", label="thesis bound 5 mm")
    ax1.legend()
    ax1.set_ylabel("tracking error")
    ax1b = ax1.twinx()
    ax1b.plot(t, log["D"], color="tab:red", lw=0.8)
    ax1b.set_ylabel("passivity observer D [J]", color="tab:red")
    ax2.step(t, log["mode"], where="post")
    ax2.set_yticks(range(len(MODE_NAMES)), MODE_NAMES)
    ax2.set_ylabel("constraint mode")
    ax2.set_xlabel("t [s]")
    fig.suptitle(f"{title}: handle against dumbbell, and the dumbbell's constraint mode")
    p2 = out_dir / PLOT_FILES[1]
    save_figure(fig, p2, dpi=110)

    fig = Figure(figsize=(13, 9), constrained_layout=True)
    axes = fig.subplots(3, 3, sharex=True)
    for row, a in enumerate("xyz"):
        axes[row, 0].plot(t, log[f"M_{a}"])
        axes[row, 0].set_ylabel(f"M_{a} [N m]")
        axes[row, 1].plot(t, log[f"wd_{a}"])
        axes[row, 1].set_ylabel(f"omega_{a} [rad/s]")
        axes[row, 2].plot(t, log[f"rd_{a}"], label="dumbbell")
        axes[row, 2].plot(t, log[f"rr_{a}"], "--", label="handle")
        axes[row, 2].set_ylabel(f"rotation about {a} [rad]")
    axes[0, 0].set_title("(a) user's moment (filtered, + angular box)")
    axes[0, 1].set_title("(b) dumbbell angular velocity")
    axes[0, 2].set_title("(c) orientation from the start: dumbbell and handle")
    axes[0, 2].legend()
    for ax in axes[2]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"{title}: angular motion (cf. Figures 7.4-7.6, 7.10-7.12, 7.19, 7.23)")
    p3 = out_dir / PLOT_FILES[2]
    save_figure(fig, p3, dpi=110)

    fig = Figure(figsize=(12, 5), constrained_layout=True)
    ax1, ax2 = fig.subplots(1, 2)
    ax1.plot(log["xd"], log["yd"], label="dumbbell centre")
    ax1.plot(log["x"], log["y"], "--", label="handle")
    ax1.set_xlabel("x [m]")
    ax1.set_ylabel("y [m]")
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.legend()
    ax1.set_title("path seen from above")
    ax2.plot(t, log["spin1"], label="wheel 1")
    ax2.plot(t, log["spin2"], "--", label="wheel 2")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("wheel angular velocity about the axle [rad/s]")
    ax2.legend()
    ax2.set_title("wheel spins (kept in free flight)")
    fig.suptitle(f"{title}: rolling, steering and lift-off (cf. Figures 7.13-7.23)")
    p4 = out_dir / PLOT_FILES[3]
    save_figure(fig, p4, dpi=110)
    return [p1, p2, p3, p4]
