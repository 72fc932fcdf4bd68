"""Numeric identity checks of the dumbbell model (any backend), at seeded random states.

Every check is against the meaning of a function, never against another output of the
same code path: the power balance of the applied loads (constraint forces do no work),
constraints that the accelerations keep, the impact law's energy and idempotence, the
lowest rim point by brute force, and the orientation kinematics by central differences.
The Newton-Euler reference of ``tests/reference_dumbbell.py`` and a Lagrange derivation
(sympy.physics.mechanics) are compared with the generated code in the tests.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hapgen.derivations.dumbbell import MODES
from hapgen.derivations.identity_core import NumericIdentity

FD = 1e-6      # tolerance of checks against central differences (relative)
H = 1e-5       # central-difference step (s)


@dataclass
class DumbbellSample:
    params: dict
    rot: dict          # mode -> rotation matrix on that mode's contact manifold
    p: dict            # mode -> position on that mode's contact manifold
    v: dict            # mode -> random independent speeds
    u_any: np.ndarray  # 8 random speeds (not admissible in general)
    force: np.ndarray
    moment: np.ndarray
    euler: np.ndarray
    quat: np.ndarray


def skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def expm_so3(w):
    """exp([w]x) by Rodrigues' formula."""
    th = np.linalg.norm(w)
    if th < 1e-300:
        return np.eye(3)
    k = skew(w / th)
    return np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * k @ k


def rz(a):
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def ry(a):
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def rx(a):
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def random_rotation(rng):
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def manifold_pose(mode, params, rng):
    """A pose on the mode's contact manifold: the touching wheels' lowest points at z_s."""
    m = MODES[mode]
    if len(m.contacts) == 2:
        rot = rz(rng.uniform(-np.pi, np.pi)) @ rx(rng.uniform(-np.pi, np.pi))  # axle horizontal
        pz = params["z_s"] + params["R"]
    else:
        rot = random_rotation(rng)
        s = np.hypot(rot[2, 1], rot[2, 2])
        k = m.contacts[0] if m.contacts else 1
        side = 1 if k == 1 else -1
        pz = params["z_s"] + params["R"] * s - side * params["L"] / 2 * rot[2, 0]
        if not m.contacts:
            pz += rng.uniform(0.0, 0.5)
    p = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), pz])
    return rot, p


def random_params(rng):
    return {"m_D": rng.uniform(0.1, 10), "m_w1": rng.uniform(0.05, 3), "m_w2": rng.uniform(0.05, 3),
            "r": rng.uniform(0.005, 0.05), "R": rng.uniform(0.02, 0.2), "L": rng.uniform(0.1, 0.6),
            "g": rng.choice([0.0, 9.81]), "z_s": rng.uniform(-0.5, 0.5)}


def samples(n_points: int, seed: int = 32) -> list[DumbbellSample]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_points):
        params = random_params(rng)
        rot, p, v = {}, {}, {}
        for name, m in MODES.items():
            rot[name], p[name] = manifold_pose(name, params, rng)
            v[name] = rng.uniform(-3, 3, len(m.speeds))
        out.append(DumbbellSample(params, rot, p, v, rng.uniform(-3, 3, 8),
                                  rng.uniform(-20, 20, 3), rng.uniform(-2, 2, 3),
                                  np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 1.5),
                                            rng.uniform(-np.pi, np.pi)]),
                                  rng.normal(size=4)))
    return out


def _call(ev, fn, *args, s):
    return ev.call(fn, *args, params=s.params)


def _rel(a, scale):
    return float(np.abs(a).max() / max(float(np.abs(scale).max()), 1e-300))


# -- per mode ---------------------------------------------------------------------------

def _state(ev, mode, s):
    rot, p, v = s.rot[mode], s.p[mode], s.v[mode]
    u = _call(ev, f"{mode}_speeds", rot, v, s=s)[0]
    return rot, p, v, u


def r_mass_spd(mode):
    def r(ev, s):
        m = _call(ev, f"{mode}_mass_matrix", s.rot[mode], s=s)[0]
        return max(_rel(m - m.T, m), max(0.0, -np.linalg.eigvalsh(m).min()) / np.abs(m).max())
    return r


def r_mass_is_projection(mode):
    """Kane's mass matrix in the independent speeds = C^T M8 C (C from the speeds map)."""
    def r(ev, s):
        rot = s.rot[mode]
        n = len(MODES[mode].speeds)
        c = np.stack([_call(ev, f"{mode}_speeds", rot, e, s=s)[0] for e in np.eye(n)], axis=1)
        m8 = _call(ev, "free_mass_matrix", rot, s=s)[0]
        m = _call(ev, f"{mode}_mass_matrix", rot, s=s)[0]
        return _rel(m - c.T @ m8 @ c, m)
    return r


def r_rhs_solves(mode):
    def r(ev, s):
        rot, _, v, _ = _state(ev, mode, s)
        vdot = _call(ev, f"{mode}_rhs", rot, v, s.force, s.moment, s=s)[0]
        m = _call(ev, f"{mode}_mass_matrix", rot, s=s)[0]
        f = _call(ev, f"{mode}_forcing", rot, v, s.force, s.moment, s=s)[0]
        return _rel(m @ vdot - f, np.abs(f).max() + np.abs(m).max())
    return r


def _energy(ev, rot, p, u, s):
    t, v = _call(ev, "energy", rot, p, u, s=s)
    return float(t[0] + v[0])


def r_power_balance(mode):
    """dE/dt = force . v_D* + moment . w_D: the constraint forces do no work."""
    def r(ev, s):
        rot, p, v, u = _state(ev, mode, s)
        u_dot = _call(ev, f"{mode}_rhs", rot, v, s.force, s.moment, s=s)[1]
        rot_dot = rot @ skew(u[:3])

        def e_at(h):
            return _energy(ev, rot + h * rot_dot, p + h * u[3:6], u + h * u_dot, s)
        de = (e_at(H) - e_at(-H)) / (2 * H)
        power = s.force @ u[3:6] + s.moment @ u[:3]
        scale = abs(power) + np.abs(u_dot).max() * (np.abs(u).max() + 1) + 1.0
        return abs(de - power) / scale
    return r


def r_constraints_hold(mode):
    """u = C v satisfies A u = 0 on the contact manifold (gap 0)."""
    def r(ev, s):
        rot, p, _, u = _state(ev, mode, s)
        gap, a, res = _call(ev, f"{mode}_constraints", rot, p, u, s=s)
        return max(_rel(res, np.abs(a).max() * (np.abs(u).max() + 1)),
                   float(np.abs(gap).max()) / s.params["R"])
    return r


def r_constraints_kept(mode):
    """d/dt (A u) = 0: the accelerations keep the contact (central differences)."""
    def r(ev, s):
        rot, p, v, u = _state(ev, mode, s)
        u_dot = _call(ev, f"{mode}_rhs", rot, v, s.force, s.moment, s=s)[1]
        rot_dot = rot @ skew(u[:3])

        def res(h):
            return _call(ev, f"{mode}_constraints", rot + h * rot_dot, p + h * u[3:6],
                         u + h * u_dot, s=s)[2]
        d = (res(H) - res(-H)) / (2 * H)
        return _rel(d, np.abs(u_dot).max() + np.abs(u).max() ** 2 + 1.0)
    return r


def r_forces_ideal(mode):
    """M8 du/dt - f8 = A^T lam: the constraint forces act only along the contact
    directions (a sliding contact has no tangential force)."""
    def r(ev, s):
        rot, p, v, u = _state(ev, mode, s)
        u_dot = _call(ev, f"{mode}_rhs", rot, v, s.force, s.moment, s=s)[1]
        m8 = _call(ev, "free_mass_matrix", rot, s=s)[0]
        f8 = _call(ev, "free_forcing", rot, u, s.force, s.moment, s=s)[0]
        a = _call(ev, f"{mode}_constraints", rot, p, u, s=s)[1]
        resid = m8 @ u_dot - f8
        lam, *_ = np.linalg.lstsq(a.T, resid, rcond=None)
        scale = np.abs(f8).max() + np.abs(m8).max() * np.abs(u_dot).max() + 1.0
        return _rel(a.T @ lam - resid, scale)
    return r


def r_momentum_balance(mode):
    """dP/dt = force - m g k_F + sum of the contact forces (central differences)."""
    def r(ev, s):
        rot, p, v, u = _state(ev, mode, s)
        out = _call(ev, f"{mode}_rhs", rot, v, s.force, s.moment, s=s)
        u_dot = out[1]
        forces = out[2] if len(out) > 2 else np.zeros((2, 3))
        rot_dot = rot @ skew(u[:3])

        def mom(h):
            return _call(ev, "momentum", rot + h * rot_dot, u + h * u_dot, s=s)[0]
        dp = (mom(H) - mom(-H)) / (2 * H)
        m_tot = s.params["m_D"] + s.params["m_w1"] + s.params["m_w2"]
        expected = s.force + forces.sum(axis=0) - m_tot * s.params["g"] * np.array([0, 0, 1])
        return _rel(dp - expected, np.abs(expected).max() + np.abs(dp).max() + 1.0)
    return r


def r_project(mode):
    """project: admissible speeds unchanged; idempotent; kinetic energy never increases."""
    def r(ev, s):
        rot, p, _, u = _state(ev, mode, s)
        same = _call(ev, f"{mode}_project", rot, u, s=s)[1]
        plus = _call(ev, f"{mode}_project", rot, s.u_any, s=s)[1]
        twice = _call(ev, f"{mode}_project", rot, plus, s=s)[1]
        t_before = _call(ev, "energy", rot, p, s.u_any, s=s)[0][0]
        t_after = _call(ev, "energy", rot, p, plus, s=s)[0][0]
        m8 = _call(ev, "free_mass_matrix", rot, s=s)[0]
        du = s.u_any - plus
        # Gauss: T- = T+ + (u- - u+)^T M8 (u- - u+)/2 (the loss is the energy of the jump)
        gauss = abs(t_before - t_after - du @ m8 @ du / 2) / (abs(t_before) + 1.0)
        return max(_rel(same - u, np.abs(u).max() + 1.0), _rel(twice - plus, np.abs(plus).max() + 1.0),
                   gauss, max(0.0, t_after - t_before) / (abs(t_before) + 1.0))
    return r


# -- global -----------------------------------------------------------------------------

def r_kinetic_energy(ev, s):
    rot, p, u = s.rot["free"], s.p["free"], s.u_any
    t = _call(ev, "energy", rot, p, u, s=s)[0][0]
    m8 = _call(ev, "free_mass_matrix", rot, s=s)[0]
    return abs(t - u @ m8 @ u / 2) / (abs(t) + 1e-12)


def r_heights_brute_force(ev, s):
    """Lowest point of each rim by a search over the rim angle (Newton-refined)."""
    prm = s.params
    worst = 0.0
    for mode in ("free", "sliding_w1"):
        rot, p = s.rot[mode], s.p[mode]
        h = _call(ev, "contact_heights", rot, p, s=s)[0]
        for k, side in ((0, 1), (1, -1)):
            centre_z = p[2] + side * prm["L"] / 2 * rot[2, 0]
            a, b = rot[2, 1], rot[2, 2]        # rim point z = centre_z + R (a cos t + b sin t)
            t = np.linspace(0, 2 * np.pi, 721)[:-1]
            t0 = t[np.argmin(a * np.cos(t) + b * np.sin(t))]
            for _ in range(30):                # Newton on d/dt of the rim height
                d1 = -a * np.sin(t0) + b * np.cos(t0)
                d2 = -a * np.cos(t0) - b * np.sin(t0)
                if d2 == 0:
                    break
                t0 -= d1 / d2
            brute = centre_z + prm["R"] * (a * np.cos(t0) + b * np.sin(t0)) - prm["z_s"]
            worst = max(worst, abs(brute - h[k]) / prm["R"])
    return worst


def r_rotation_euler(ev, s):
    r = _call(ev, "rotation_euler", s.euler, s=s)[0]
    a, b, c = s.euler
    return float(np.abs(r - rz(a) @ ry(b) @ rx(c)).max())


def r_euler_inverse(ev, s):
    r = _call(ev, "rotation_euler", s.euler, s=s)[0]
    e = _call(ev, "euler_from_rotation", r, s=s)[0]
    return float(np.abs(_call(ev, "rotation_euler", e, s=s)[0] - r).max())


def r_euler_rates(ev, s):
    """d/dt rotation_euler(euler(t)) = rot [w]x for the rates of (3.44)."""
    w = s.u_any[:3]
    ed = _call(ev, "euler_rates", s.euler, w, s=s)[0]
    rot = _call(ev, "rotation_euler", s.euler, s=s)[0]
    d = (_call(ev, "rotation_euler", s.euler + H * ed, s=s)[0]
         - _call(ev, "rotation_euler", s.euler - H * ed, s=s)[0]) / (2 * H)
    return _rel(d - rot @ skew(w), np.abs(ed).max() + 1.0)


def r_quaternion(ev, s):
    """rotation_quaternion is a rotation; d/dt of it along quaternion_rates = rot [w]x."""
    w = s.u_any[:3]
    q = s.quat
    rot = _call(ev, "rotation_quaternion", q, s=s)[0]
    qd = _call(ev, "quaternion_rates", q, w, s=s)[0]
    d = (_call(ev, "rotation_quaternion", q + H * qd, s=s)[0]
         - _call(ev, "rotation_quaternion", q - H * qd, s=s)[0]) / (2 * H)
    ortho = max(np.abs(rot.T @ rot - np.eye(3)).max(), abs(np.linalg.det(rot) - 1))
    return max(ortho, _rel(d - rot @ skew(w), np.abs(w).max() + 1.0))


def _per_mode():
    out = []
    for mode, m in MODES.items():
        tag = f"{mode}:"
        out += [NumericIdentity(f"{tag} M symmetric positive definite", m.equations,
                                r_mass_spd(mode)),
                NumericIdentity(f"{tag} M = C^T M8 C (Kane = projected free model)", m.equations,
                                r_mass_is_projection(mode)),
                NumericIdentity(f"{tag} rhs solves M dv/dt = f", m.equations, r_rhs_solves(mode),
                                1e-11),
                NumericIdentity(f"{tag} dE/dt = F.v + M.w (central differences)", "(3.36)",
                                r_power_balance(mode), FD),
                NumericIdentity(f"{tag} dP/dt = F - m g k_F + contact forces (c.d.)", "(3.36)",
                                r_momentum_balance(mode), FD),
                NumericIdentity(f"{tag} impact law: idempotent, energy of the jump lost",
                                "impact law", r_project(mode), 1e-11)]
        if m.contacts:
            out += [NumericIdentity(f"{tag} u = C v satisfies the contacts (A u = 0, gap 0)",
                                    m.equations, r_constraints_hold(mode), 1e-12),
                    NumericIdentity(f"{tag} d/dt(A u) = 0: accelerations keep contact (c.d.)",
                                    m.equations, r_constraints_kept(mode), FD),
                    NumericIdentity(f"{tag} M8 du/dt - f8 in the span of A^T (ideal contact)",
                                    m.equations, r_forces_ideal(mode), 1e-11)]
    return out


IDENTITIES = _per_mode() + [
    NumericIdentity("T = u^T M8 u / 2", "(3.23)-(3.30)", r_kinetic_energy),
    NumericIdentity("contact heights = lowest rim points (search)", "(3.75)-(3.78)",
                    r_heights_brute_force),
    NumericIdentity("rotation_euler = Rz Ry Rx", "(3.8)", r_rotation_euler),
    NumericIdentity("euler_from_rotation inverts rotation_euler", "(3.10)", r_euler_inverse),
    NumericIdentity("Euler rates: d rot/dt = rot [w]x (c.d.)", "(3.44)", r_euler_rates, FD),
    NumericIdentity("quaternion: rotation, d rot/dt = rot [w]x (c.d.)", "quaternion",
                    r_quaternion, FD),
]
