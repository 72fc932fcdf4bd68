"""Figures and figures of merit of a servo run, from its CSV log (servo contract).

* :func:`read_log` — the CSV as ``{column name without unit: numpy array}``;
* :func:`summarize` — normal position error, tangential and normal display forces, joint
  torques against their limits, wall activity and penetration of the shift pattern, and
  the executable's timing; :func:`write_summary` writes summary.json and summary.md;
* :func:`write_plots` — PNGs like the thesis' Figures 7.24-7.29: the constraint motion
  (3-D path on the torus, and the (theta1, theta2) path with the H pattern of a shift
  scene), the total forces, and time histories of e_normal, the joint torques and V.

Units: m, s, N, N m, rad, J, as in the CSV header.  matplotlib (Agg, no pyplot) is
imported only by :func:`write_plots`.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from hapgen.codegen.reports import markdown_table, save_figure, write_json, write_markdown

COLUMNS = (["t"] + [f"q{i}" for i in range(1, 7)] + [f"qd{i}" for i in range(1, 7)]
           + [f"tau{i}" for i in range(1, 7)]
           + ["x", "y", "z", "xvd", "yvd", "zvd", "theta1", "theta2", "e_normal",
              "F_theta1", "F_theta2", "F_normal", "Fu_x", "Fu_y", "Fu_z",
              "ft_x", "ft_y", "ft_z", "V", "wall"])
SETTLE_S = 0.5                  # s: e_normal statistics skip the start
THESIS_E_NORMAL = (0.0018, 0.007)   # m, 7.2 (Figure 7.25(c))
PLOT_FILES = ("constraint_motion.png", "total_forces.png", "time_histories.png")


def read_log(path) -> dict[str, np.ndarray]:
    """The CSV log; column names lose their ``[unit]``.  Raises ValueError naming any
    contract column that is missing."""
    path = Path(path)
    with path.open() as fh:
        header = fh.readline()
    names = [re.sub(r"\[.*\]$", "", h.strip()) for h in header.strip().split(",")]
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        raise ValueError(f"{path}: the log lacks the columns {', '.join(missing)}")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        data = np.zeros((0, len(names)))
    if data.shape[1] != len(names):
        raise ValueError(f"{path}: {data.shape[1]} values per row, {len(names)} columns")
    return {name: data[:, i] for i, name in enumerate(names)}


# -- the shift pattern ----------------------------------------------------------

def _outside_rect(a, b, ca, cb, ha, hb):
    return np.hypot(np.maximum(np.abs(a - ca) - ha, 0.0), np.maximum(np.abs(b - cb) - hb, 0.0))


def shift_outside(theta1, theta2, gate, channel, travel) -> np.ndarray:
    """Distance (rad, in the (theta1, theta2) plane) of each point outside the H pattern;
    0 inside.  Allowed: the two vertical channels |theta1 -+ gate| <= channel,
    |theta2| <= travel, and the neutral channel |theta1| <= gate, |theta2| <= channel."""
    t1, t2 = np.asarray(theta1, float), np.asarray(theta2, float)
    return np.minimum.reduce([_outside_rect(t1, t2, -gate, 0.0, channel, travel),
                              _outside_rect(t1, t2, gate, 0.0, channel, travel),
                              _outside_rect(t1, t2, 0.0, 0.0, gate, channel)])


def shift_outline(gate, channel, travel) -> np.ndarray:
    """The H pattern's boundary (the walls) as a closed polygon of (theta1, theta2), rad."""
    g, c, T = gate, channel, travel
    return np.array([(-g - c, -T), (-g - c, T), (-g + c, T), (-g + c, c), (g - c, c),
                     (g - c, T), (g + c, T), (g + c, -T), (g - c, -T), (g - c, -c),
                     (-g + c, -c), (-g + c, -T), (-g - c, -T)])


def _shift_params(config):
    return config["shift.gate"], config["shift.channel"], config["shift.travel"]


# -- figures of merit ------------------------------------------------------------

def _max_abs(a):
    a = np.abs(np.asarray(a, float))
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else None


def summarize(log: dict, config: dict, result: dict | None = None, name: str = "") -> dict:
    """Figures of merit of a run (SI units; None where the log has no finite data)."""
    t = log["t"]
    e = np.abs(log["e_normal"][t >= SETTLE_S])
    e = e[np.isfinite(e)]
    limits = config["robot.torque_limit"]
    tau = []
    for j in range(6):
        m = _max_abs(log[f"tau{j + 1}"])
        tau.append({"joint": j + 1, "max": m, "limit": limits[j],
                    "fraction_of_limit": None if m is None else m / limits[j]})
    shift = config["display"] == "shift"
    penetration = None
    if shift and t.size:
        penetration = _max_abs(shift_outside(log["theta1"], log["theta2"],
                                             *_shift_params(config)))
    result = result or {}
    return {
        "scene": name,
        "display": config["display"],
        "status": result.get("status"),
        "reason": result.get("reason", ""),
        "t_end": result.get("t_end", float(t[-1]) if t.size else None),
        "rows": int(t.size),
        "e_normal": {"after_s": SETTLE_S,
                     "min": float(e.min()) if e.size else None,
                     "max": float(e.max()) if e.size else None,
                     "rms": float(np.sqrt(np.mean(e ** 2))) if e.size else None,
                     "thesis": list(THESIS_E_NORMAL)},
        "F_theta1_max": _max_abs(log["F_theta1"]),
        "F_theta2_max": _max_abs(log["F_theta2"]),
        "F_normal_max": _max_abs(log["F_normal"]),
        "tau": tau,
        "wall_fraction": float(np.mean(log["wall"] > 0.5)) if t.size else None,
        "penetration_max": penetration,
        **{k: result.get(k) for k in ("controller_ns_median", "controller_ns_p99",
                                      "plant_ns_median", "wall_s", "realtime_factor",
                                      "steps")},
    }


def _g(v, fmt=".4g", unit=""):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{v:{fmt}}{unit}"


def summary_markdown(s: dict) -> str:
    e = s["e_normal"]
    status = s["status"] or "n/a"
    if s["reason"]:
        status += f" ({s['reason']})"
    merit = [
        (f"abs(e_normal) after {e['after_s']:g} s: min / max / rms",
         f"{_g(e['min'])} / {_g(e['max'])} / {_g(e['rms'])} m (thesis 7.2: "
         f"{e['thesis'][0]:g}-{e['thesis'][1]:g} m)"),
        ("max abs(F_theta1)", f"{_g(s['F_theta1_max'])} N"),
        ("max abs(F_theta2)", f"{_g(s['F_theta2_max'])} N"),
        ("max abs(F_normal)", f"{_g(s['F_normal_max'])} N"),
        ("wall active", f"{_g(s['wall_fraction'], '.1%')} of the time"),
        ("max penetration of the shift pattern",
         f"{_g(s['penetration_max'])} rad" if s["display"] == "shift" else "n/a (no walls)"),
        ("controller: median / p99", f"{_g(s['controller_ns_median'], '.0f')} / "
         f"{_g(s['controller_ns_p99'], '.0f')} ns"),
        ("plant step: median", f"{_g(s['plant_ns_median'], '.0f')} ns"),
        ("real-time factor", f"{_g(s['realtime_factor'], '.3g')} "
         f"({_g(s['wall_s'], '.3g')} s wall, {_g(s['steps'], 'd')} steps)")]
    lines = [f"# Scene {s['scene']}: summary", "",
             f"display: {s['display']}; status: {status}; t_end = {_g(s['t_end'])} s; "
             f"{s['rows']} log rows", "",
             markdown_table(["figure of merit", "value"], merit), "",
             tau_table(s["tau"])]
    return "\n".join(lines) + "\n"


def tau_table(taus: list[dict]) -> str:
    """The joints' largest torque against their limits (both displays' summaries)."""
    return markdown_table(["joint", "max abs(tau)", "limit", "of limit"],
                          ([j["joint"], f"{_g(j['max'])} N m", f"{j['limit']:g} N m",
                            _g(j["fraction_of_limit"], ".1%")] for j in taus))


def write_summary(summary: dict, out_dir) -> str:
    """Write summary.json and summary.md into ``out_dir``; return the markdown."""
    out_dir = Path(out_dir)
    write_json(out_dir / "summary.json", summary)        # a missing figure (NaN) as null
    text = summary_markdown(summary)
    write_markdown(out_dir / "summary.md", text)
    return text


# -- plots -------------------------------------------------------------------------

def torus_point(theta1, theta2, L1, L2) -> np.ndarray:
    """E(theta) - C (m), hapgen.derivations.torus.position: shape (..., 3)."""
    r = L1 + L2 * np.cos(theta2)
    return np.stack([r * np.sin(theta1), -L2 * np.sin(theta2), r * np.cos(theta1)], axis=-1)


def torus_centre(log, L1, L2):
    """The torus' base point C (m) from the logged closest points, or None if the log
    does not fit a torus with its axis along the base frame's y axis."""
    c = (np.stack([log["xvd"], log["yvd"], log["zvd"]], axis=-1)
         - torus_point(log["theta1"], log["theta2"], L1, L2))
    c = c[np.isfinite(c).all(axis=1)]
    if not len(c):
        return None
    centre = np.median(c, axis=0)
    return centre if np.abs(c - centre).max() < 1e-3 else None


def _shade(ax, log, result):
    t = log["t"]
    if t.size and np.any(log["wall"] > 0.5):
        ax.fill_between(t, 0, 1, where=log["wall"] > 0.5, color="tab:red", alpha=0.12,
                        transform=ax.get_xaxis_transform(), linewidth=0, label="wall active")
    if result and result.get("status") == "stopped" and result.get("t_end") is not None:
        ax.axvline(result["t_end"], color="tab:red", linestyle="--", linewidth=1,
                   label="safety stop")


def _constraint_motion(log, config, title):
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3d projection)

    L1, L2 = config["torus.L1"], config["torus.L2"]
    shift = config["display"] == "shift"
    t1, t2 = log["theta1"], log["theta2"]
    fig = Figure(figsize=(13, 6), layout="constrained")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    centre = torus_centre(log, L1, L2) if log["t"].size else None
    if centre is not None:
        f1, f2 = t1[np.isfinite(t1)], t2[np.isfinite(t2)]
        lo1, hi1, lo2, hi2 = f1.min(), f1.max(), f2.min(), f2.max()
        if shift:
            gate, channel, travel = _shift_params(config)
            lo1, hi1 = min(lo1, -gate - channel), max(hi1, gate + channel)
            lo2, hi2 = min(lo2, -travel), max(hi2, travel)
        a1 = np.linspace(max(lo1 - 0.2, -np.pi), min(hi1 + 0.2, np.pi), 25)
        a2 = np.linspace(max(lo2 - 0.2, -np.pi), min(hi2 + 0.2, np.pi), 25)
        surf = torus_point(*np.meshgrid(a1, a2), L1, L2) + centre
        ax.plot_wireframe(surf[..., 0], surf[..., 1], surf[..., 2], color="0.75",
                          linewidth=0.4)
        if shift:
            poly = shift_outline(*_shift_params(config))
            dense = np.concatenate([np.linspace(p, q, 20) for p, q in zip(poly, poly[1:])])
            walls = torus_point(dense[:, 0], dense[:, 1], L1, L2) + centre
            ax.plot(walls[:, 0], walls[:, 1], walls[:, 2], color="k", linewidth=1.2,
                    label="walls")
        ax.set_title("handle path on the torus")
    else:
        ax.set_title("handle path (torus not drawn: log does not fit a y-axis torus)")
    ax.plot(log["x"], log["y"], log["z"], color="tab:blue", linewidth=1, label="handle")
    if log["t"].size:
        ax.scatter(log["x"][:1], log["y"][:1], log["z"][:1], color="tab:green", label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_aspect("equal")
    ax.legend(loc="upper left")

    ax = fig.add_subplot(1, 2, 2)
    if shift:
        poly = shift_outline(*_shift_params(config))
        ax.fill(poly[:, 0], poly[:, 1], color="0.9", label="allowed")
        ax.plot(poly[:, 0], poly[:, 1], color="k", linewidth=1.5, label="walls")
        gate, _, travel = _shift_params(config)
        for gear, (a, b) in zip("1234", [(-gate, travel), (-gate, -travel), (gate, travel),
                                         (gate, -travel)]):
            ax.annotate(gear, (a, b), xytext=(0, 8 if b > 0 else -16),
                        textcoords="offset points", ha="center", fontweight="bold")
    ax.plot(t1, t2, color="tab:blue", linewidth=1, label="handle")
    if log["t"].size:
        ax.plot(t1[:1], t2[:1], "o", color="tab:green", label="start")
        wall = log["wall"] > 0.5
        if wall.any():
            ax.plot(t1[wall], t2[wall], ".", color="tab:red", markersize=2,
                    label="wall active")
    ax.set_xlabel(r"$\theta_1$ [rad]")
    ax.set_ylabel(r"$\theta_2$ [rad]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    ax.set_title("shift pattern and handle path" if shift else "virtual manipulator path")
    fig.suptitle(f"{title}: constraint motion")
    return fig


def _total_forces(log, config, title, result):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(15, 4.8), layout="constrained")
    axes = fig.subplots(1, 3)
    for ax, k in zip(axes[:2], ("1", "2")):
        ax.plot(log[f"theta{k}"], log[f"F_theta{k}"], linewidth=0.8)
        ax.set_xlabel(rf"$\theta_{k}$ [rad]")
        ax.set_ylabel(rf"$F_{{\theta {k}}}$ [N]")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(r"(a) tangential force along $\theta_1$")
    axes[1].set_title(r"(b) tangential force along $\theta_2$")
    ax = axes[2]
    ax.plot(log["t"], log["F_normal"], color="tab:blue", linewidth=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$F_{normal}$ [N]", color="tab:blue")
    right = ax.twinx()
    right.plot(log["t"], log["e_normal"], color="tab:orange", linewidth=0.8)
    right.set_ylabel(r"$e_{normal}$ [m]", color="tab:orange")
    _shade(ax, log, result)
    ax.grid(True, alpha=0.3)
    ax.set_title("(c) normal force and normal position error")
    fig.suptitle(f"{title}: total forces (display force on the hand)")
    return fig


def _time_histories(log, config, title, result):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 9), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    t = log["t"]
    axes[0].plot(t, log["e_normal"], linewidth=0.8)
    axes[0].set_ylabel(r"$e_{normal}$ [m]")
    for j in range(6):
        axes[1].plot(t, log[f"tau{j + 1}"], linewidth=0.8, label=rf"$\tau_{j + 1}$")
    axes[1].set_ylabel(r"$\tau$ [N m]")
    axes[1].legend(ncol=6, fontsize="small", loc="upper right")
    axes[2].plot(t, log["V"], linewidth=0.8)
    axes[2].set_ylabel("V [J]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        _shade(ax, log, result)
        ax.grid(True, alpha=0.3)
    axes[0].set_title("normal position error (outward +)")
    axes[1].set_title("joint torques")
    axes[2].set_title(r"Lyapunov function V = $\frac{1}{2}\dot q^T H \dot q + "
                      r"\frac{1}{2} k_p e_{normal}^2$")
    fig.suptitle(f"{title}: time histories")
    return fig


def write_plots(log: dict, config: dict, out_dir, title: str = "", result=None) -> list[Path]:
    """Write the three PNGs of :data:`PLOT_FILES` into ``out_dir``; return their paths."""
    out_dir = Path(out_dir)
    figures = [_constraint_motion(log, config, title),
               _total_forces(log, config, title, result),
               _time_histories(log, config, title, result)]
    paths = []
    for name, fig in zip(PLOT_FILES, figures):
        paths.append(save_figure(fig, out_dir / name, dpi=110))
    return paths
