"""Chapter 5 in full: V-dot of the Lyapunov function for the complete control law.

The complete law is the one the servo loop runs (runtime/servo/servo.cpp, Controller::step)
and the thesis describes in 5.3-5.4: the filtered impedance force of (5.11)-(5.13) with
K_p = k_p I on the translational error (5.35) and a 6 x 6 damping K_d on the full velocity
error, plus the orientation PD of 5.4 (the handle's frame R_r driven to the virtual frame's,
R_v R_off, by the moment k_po phi a - k_do w_r), with the compensation of (5.16), so that
(5.17) H qdd + C qd = J_r^T W holds.  The Lyapunov function is (5.19) with the orientation
error's potential added:

    V = 1/2 qd^T H qd + 1/2 k_p |De_x|^2 + 1/2 k_po phi^2,

(5.19)'s integral is 1/2 k_p |De_x|^2 exactly, because S De = De at the nearest point (proved
here).  The state of the end point is parametrised without the closest-point map: x_r =
E(theta) + d k2(theta), d the signed normal distance (|d| < L2, so theta is the nearest
point), and its twist (v, w) in D components; theta-dot and d-dot follow from v by solving
the kinematics, independently of hapgen.derivations.torus.closest_point_jacobian (which the tests
compare with it).

Results (sympy proofs in ``proofs()``; states in ``counterexamples()``):

    V-dot = -De_dot^T S K_d De_dot - k_do |w_r|^2 + k_po phi a^T w_d          (exact)

for any K_d; w_d is the angular velocity of the virtual frame, De_dot = J_e Dx_r.
V-dot <= 0 on the whole state space iff the form De_dot^T S K_d De_dot + k_do |w_r|^2 is >= 0
for every twist and k_po = 0: with K_d = k_d I (the servo's) the first term is
k_d |S De_dot|^2; the thesis' K_d = blkdiag(k_d I, 0) of (5.57)-(5.58) with k_do = 0 is
indefinite; and the orientation term is linear in the velocity, so it wins at small speeds
whenever phi a^T w_d > 0.
"""
from __future__ import annotations

import numpy as np
import sympy as sp

from hapgen.derivations import torus

# Gains of the servo loop's default scene (runtime/scenes/torus.toml); the thesis prints none.
KP, KD, KPO, KDO = 5000.0, 100.0, 50.0, 2.0          # N/m, N s/m, N m/rad, N m s/rad
L1_NUM, L2_NUM = 0.20, 0.08                           # m
THETA0 = (0.3, 0.4)                                   # rad, the stated point of ERRATA.md
D0 = 0.005                                            # m, 5 mm off the torus

th1, th2 = sp.symbols("theta1 theta2", real=True)
d = sp.Symbol("d", real=True)                         # signed normal distance, m
v = sp.Matrix(sp.symbols("v1:4", real=True))          # end-point velocity, D components
w = sp.Matrix(sp.symbols("w1:4", real=True))          # handle angular velocity, D components
a = sp.Matrix(sp.symbols("a1:4", real=True))          # orientation error axis (unit), D comps
phi = sp.Symbol("phi", real=True)                     # orientation error angle, rad
kp, kd, kpo, kdo = sp.symbols("k_p k_d k_po k_do", positive=True)


def kinematics():
    """Everything V-dot needs, as sympy expressions in (theta, d, v, w)."""
    th = (th1, th2)
    sub = {torus.x_C: 0, torus.y_C: 0, torus.z_C: 0}
    E = torus.position(th).xreplace(sub)
    Rv = torus.frame(th)
    n = Rv[:, 2]                                      # k2, the outward normal
    x_r = E + d * n
    Jv = torus.jacobian(th)
    S = torus.null_space_filter(Jv)
    # D-frame velocity of x_r per (theta-dot, d-dot): solve for them from v
    A = (Rv.T * x_r.jacobian(sp.Matrix(th))).row_join(Rv.T * n).applyfunc(sp.simplify)
    sol = A.LUsolve(v).applyfunc(sp.simplify)
    thd, dd = sol[:2, :], sol[2]
    Dx_r = v.col_join(w)
    Dx_vd = Jv * thd                                  # (5.25)-(5.26)
    De = sp.Matrix([0, 0, -d, 0, 0, 0])               # R_v^T (E - x_r), no angular part (5.29)
    De_dot = Dx_vd - Dx_r                             # (5.27)
    return dict(E=E, Rv=Rv, x_r=x_r, Jv=Jv, S=S, thd=thd, dd=dd, Dx_r=Dx_r, Dx_vd=Dx_vd,
                De=De, De_dot=De_dot, w_d=Dx_vd[3:, :])


def vdot_direct(k, Kd):
    """V-dot from its definition: the power J_r^T W delivers (skew-symmetry of Hdot - 2C
    removes the rest of d/dt(1/2 qd^T H qd)), plus the rates of the two potentials."""
    m_o = kpo * phi * a - kdo * w                     # orientation PD moment, D components
    power = (k["Dx_r"].T * k["S"] * (kp * k["De"] + Kd * k["De_dot"]))[0] + (w.T * m_o)[0]
    d_spring = kp * d * k["dd"]                       # d/dt (1/2 k_p d^2)
    d_orient = kpo * phi * (a.T * (k["w_d"] - w))[0]  # d/dt (1/2 k_po phi^2): phi-dot = a.(w_d - w)
    return power + d_spring + d_orient


def vdot_claimed(k, Kd):
    return (-(k["De_dot"].T * k["S"] * Kd * k["De_dot"])[0] - kdo * (w.T * w)[0]
            + kpo * phi * (a.T * k["w_d"])[0])


def _zero(expr) -> bool:
    return sp.simplify(sp.cancel(sp.expand(expr))) == 0


def proofs() -> list[tuple[str, bool]]:
    """(claim, proved) pairs; each is a sympy simplification to 0 in (theta, d, v, w, ...)."""
    k = kinematics()
    S, Jv = k["S"], k["Jv"]
    out = [
        ("S J_v = 0 (so S J_e = -S, (5.47)/(5.53))", all(_zero(e) for e in S * Jv)),
        ("S^2 = S, S^T = S", all(_zero(e) for e in S * S - S) and all(_zero(e) for e in S - S.T)),
        ("S De = De at the nearest point: (5.19)'s integrand is k_p De, F = 1/2 k_p |De_x|^2",
         all(_zero(e) for e in S * k["De"] - k["De"])),
        ("d-dot = v_3: only the normal velocity changes the distance", _zero(k["dd"] - v[2])),
        ("S De_dot = -S Dx_r", all(_zero(e) for e in S * k["De_dot"] + S * k["Dx_r"])),
        ("the spring's power cancels the potential's rate: Dx_r^T S k_p De + k_p d d-dot = 0",
         _zero((k["Dx_r"].T * S * kp * k["De"])[0] + kp * d * k["dd"])),
    ]
    # the V-dot identity, for K_d = k_d I, the thesis' blkdiag(k_d I, 0), and a general
    # symmetric K_d (21 free entries)
    for name, Kd in (("k_d I", kd * sp.eye(6)),
                     ("blkdiag(k_d I, 0)", sp.diag(kd * sp.eye(3), sp.zeros(3)))):
        out.append((f"V-dot = -De_dot^T S K_d De_dot - k_do|w|^2 + k_po phi a.w_d, K_d = {name}",
                    _zero(vdot_direct(k, Kd) - vdot_claimed(k, Kd))))
    # any symmetric K_d (21 free entries): with generic symbols for S, Dx_vd = J_v theta-dot,
    # De and d-dot, V-dot(direct) - V-dot(claimed) is, as a polynomial identity,
    # (J_v theta-dot)^T S K_d De_dot + (Dx_r^T S k_p De + k_p d d-dot); both brackets vanish
    # on the torus (S J_v = 0 and the spring cancellation, proved above)
    kd_sym = sp.Matrix(6, 6, lambda i, j: sp.Symbol(f"K_{min(i, j)}{max(i, j)}", real=True))
    s_sym = sp.Matrix(6, 6, lambda i, j: sp.Symbol(f"S_{min(i, j)}{max(i, j)}", real=True))
    y = sp.Matrix(sp.symbols("y1:7", real=True))
    g = dict(Dx_r=k["Dx_r"], S=s_sym, De=sp.Matrix(sp.symbols("p1:7", real=True)),
             De_dot=y - k["Dx_r"], dd=sp.Symbol("delta", real=True),
             w_d=sp.Matrix(sp.symbols("u1:4", real=True)))
    rest = ((y.T * s_sym * kd_sym * g["De_dot"])[0]
            + (g["Dx_r"].T * s_sym * kp * g["De"])[0] + kp * d * g["dd"])
    out.append(("V-dot = -De_dot^T S K_d De_dot - k_do|w|^2 + k_po phi a.w_d, any symmetric "
                "K_d (polynomial identity + the two facts above)",
                sp.expand(vdot_direct(g, kd_sym) - vdot_claimed(g, kd_sym) - rest) == 0))
    out.append(("K_d = k_d I: -De_dot^T S K_d De_dot = -k_d |S De_dot|^2 <= 0",
                all(_zero(e) for e in S - S.T * S)))        # x^T S x = |S x|^2 for every x
    # the angular rows of J_v have rank 2 everywhere (Gram determinant 1): w_r = 0 and
    # S Dx_r = 0 (Dx_r = J_v xi) force xi = 0, i.e. Dx_r = 0 (the LaSalle step)
    ang = Jv[3:, :]
    out.append(("det(J_v,ang^T J_v,ang) = 1: S Dx_r = 0 and w_r = 0 imply Dx_r = 0",
                _zero((ang.T * ang).det() - 1)))
    return out


def _numeric(k):
    subs = {torus.L1: L1_NUM, torus.L2: L2_NUM}
    args = [th1, th2, d, *v, *w]
    f = {key: sp.lambdify(args, sp.Matrix(k[key]).xreplace(subs), "numpy")
         for key in ("S", "De_dot", "w_d", "Dx_r", "Jv", "Rv", "E", "x_r")}
    return lambda key, *x: np.asarray(f[key](*x), float)


def vdot_numeric(theta, dist, vel, omega, phi_, axis, Kd, kpo_=KPO, kdo_=KDO):
    """The exact V-dot (proved above) at one state, W."""
    k = _KIN_NUM()
    x = (*theta, dist, *vel, *omega)
    de = k("De_dot", *x).ravel()
    S = k("S", *x)
    return float(-de @ S @ Kd @ de - kdo_ * np.dot(omega, omega)
                 + kpo_ * phi_ * np.dot(axis, k("w_d", *x).ravel()))


_CACHE = {}


def _KIN_NUM():
    if "k" not in _CACHE:
        _CACHE["k"] = _numeric(kinematics())
    return _CACHE["k"]


def counterexamples() -> dict:
    """States at which V-dot > 0 (W), gains KP, KD, KPO, KDO; and the (5.63) state."""
    k = _KIN_NUM()
    x0 = (*THETA0, D0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # 1. orientation PD: the handle slides along theta1 at 1 cm/s without turning, its
    # orientation lagging the virtual frame's by phi = 0.1 rad about w_d's own axis
    jv = k("Jv", *x0)
    vel = 0.01 * jv[:3, 0] / np.linalg.norm(jv[:3, 0])           # along theta1, m/s
    wd = k("w_d", *THETA0, D0, *vel, 0, 0, 0).ravel()
    axis = wd / np.linalg.norm(wd)
    orient = vdot_numeric(THETA0, D0, vel, np.zeros(3), 0.1, axis, KD * np.eye(6))
    # 2. the thesis' damping on the translational error only, (5.57)-(5.58), no orientation
    # PD: the quadratic form Dx_r -> -De_dot^T S K_d De_dot on the twist, its largest value
    kd_thesis = np.diag([KD, KD, KD, 0, 0, 0])
    q = np.zeros((6, 6))
    basis = np.eye(6)
    def form(x6):
        return vdot_numeric(THETA0, D0, x6[:3], x6[3:], 0.0, np.zeros(3), kd_thesis, 0.0, 0.0)
    for i in range(6):
        for j in range(6):
            q[i, j] = 0.25 * (form(basis[i] + basis[j]) - form(basis[i] - basis[j]))
    lam, vec = np.linalg.eigh(q)
    twist = vec[:, -1] * 0.1 / np.linalg.norm(vec[:3, -1])        # scaled to |v| = 0.1 m/s
    damping = form(twist)
    # 3. (5.63): V-dot = 0 at a moving state (k_po = k_do = 0): Dx_r = J_v xi, on the torus
    xi = np.array([0.5, 0.0])                                    # rad/s
    tw = jv @ xi
    zero_vdot = vdot_numeric(THETA0, 0.0, tw[:3], tw[3:], 0.0, np.zeros(3), KD * np.eye(6),
                             0.0, 0.0)
    de_x = k("De_dot", *THETA0, 0.0, *tw)[:3].ravel()
    return {"orientation_pd": orient, "orientation_state": (vel, axis),
            "thesis_damping_eig": float(lam[-1]), "thesis_damping": damping,
            "thesis_damping_twist": twist, "moving_vdot_zero": zero_vdot,
            "moving_twist_norm": float(np.linalg.norm(tw[:3])),
            "moving_de_x": float(np.abs(de_x).max())}


def joint_space_pd():
    """(5.64)-(5.70) with a moving target: V = 1/2 qd^T H qd + 1/2 e^T K_p e, e = q_d - q,
    tau = K_p e + K_D e-dot + compensation, user wrench F: returns (V-dot - claimed) where
    claimed = -qd^T K_D qd + qd^T K_D qd_d + qd_d^T K_p e - qd^T J^T F  (n = 3, diagonal gains;
    the thesis sets qd_d = 0, which the virtual manipulator's moving orientation does not)."""
    n = 3
    e = sp.Matrix(sp.symbols("e1:4", real=True))
    qd = sp.Matrix(sp.symbols("qd1:4", real=True))
    qdd_d = sp.Matrix(sp.symbols("qdd1:4", real=True))               # q_d-dot
    jtf = sp.Matrix(sp.symbols("f1:4", real=True))                   # J_r^T F_r
    Kp = sp.diag(*sp.symbols("Kp1:4", positive=True))
    KD_ = sp.diag(*sp.symbols("KD1:4", positive=True))
    e_dot = qdd_d - qd
    vdot = (qd.T * (Kp * e + KD_ * e_dot - jtf))[0] + (e_dot.T * Kp * e)[0]   # (5.68)
    claimed = (-(qd.T * KD_ * qd)[0] + (qd.T * KD_ * qdd_d)[0] + (qdd_d.T * Kp * e)[0]
               - (qd.T * jtf)[0])
    return sp.expand(vdot - claimed), n


def _direct_minus_claimed_numeric() -> float:
    """|V-dot from its definition - the closed form| at the stated state, K_d = k_d I."""
    k = kinematics()
    subs = {torus.L1: L1_NUM, torus.L2: L2_NUM, kp: KP, kd: KD, kpo: KPO, kdo: KDO}
    expr = (vdot_direct(k, kd * sp.eye(6)) - vdot_claimed(k, kd * sp.eye(6))).xreplace(subs)
    f = sp.lambdify([th1, th2, d, *v, *w, *a, phi], expr, "numpy")
    return abs(float(f(*THETA0, D0, 0.01, -0.02, 0.03, 0.1, -0.2, 0.3, 0.0, 0.6, 0.8, 0.1)))


def _joint_pd_example() -> float:
    """(5.68) evaluated at the (5.69) example, from the symbolic expression."""
    e = sp.Matrix(sp.symbols("e1:4", real=True))
    qd = sp.Matrix(sp.symbols("qd1:4", real=True))
    qdd_d = sp.Matrix(sp.symbols("qdd1:4", real=True))
    Kp = sp.diag(*sp.symbols("Kp1:4", positive=True))
    KD_ = sp.diag(*sp.symbols("KD1:4", positive=True))
    vdot = (qd.T * (Kp * e + KD_ * (qdd_d - qd)))[0] + ((qdd_d - qd).T * Kp * e)[0]
    vals = {**{s_: 0 for s_ in qd}, e[0]: 0.1, e[1]: 0, e[2]: 0, qdd_d[0]: 0.2, qdd_d[1]: 0,
            qdd_d[2]: 0, **{s_: 50 for s_ in Kp.diagonal()}, **{s_: 2 for s_ in KD_.diagonal()}}
    return float(vdot.xreplace(vals))


def compare():
    """Chapter 5's claims as Comparison rows (ERRATA.md, section 'Chapter 5 in full')."""
    from hapgen.derivations.torus_printed import Comparison

    c = counterexamples()
    k = _KIN_NUM()
    st = f"theta = {THETA0} rad, d = {D0} m"
    vel, axis = c["orientation_state"]
    # (5.59) with the servo's K_d = k_d I: the thesis' -k_d De_x^T S_x De_x against -k_d|S De|^2
    tw = c["thesis_damping_twist"]
    x = (*THETA0, D0, *tw)
    de, S = k("De_dot", *x).ravel(), k("S", *x)
    thesis_559 = -KD * de[:3] @ S[:3, :3] @ de[:3]
    true_559 = -KD * np.dot(S @ de, S @ de)
    return [
        Comparison("(5.41)–(5.56), complete law", True, "V-dot = -De_dot^T S K_d De_dot - "
                   "k_do|w_r|^2 + k_po phi a.w_d (symbolic); numeric residual of the closed form",
                   f"{st}, v = (0.01, -0.02, 0.03) m/s, w = (0.1, -0.2, 0.3) rad/s",
                   _direct_minus_claimed_numeric(), bound="<= 1e-12"),
        Comparison("(5.64)–(5.70), orientation PD", False, "V-dot <= 0 with the orientation "
                   "PD (k_po = 50 N m/rad): V-dot at a sliding, lagging state (W)",
                   f"{st}, v = 0.01 m/s along theta1, w_r = 0, phi = 0.1 rad about w_d",
                   c["orientation_pd"]),
        Comparison("(5.57)–(5.59), K_d on translation only", False, "V-dot <= 0 with K_d = "
                   "blkdiag(k_d I, 0): V-dot at the worst twist scaled to |v| = 0.1 m/s (W)",
                   f"{st}, no orientation PD", c["thesis_damping"]),
        Comparison("(5.59), K_d = k_d I", False, "V-dot = -k_d De_x^T S_x De_x: "
                   "|thesis - (-k_d |S De_dot|^2)| (W)", f"{st}, the twist of the row above",
                   abs(thesis_559 - true_559)),
        Comparison("(5.69)", False, "joint-space PD with a moving target: V-dot at qd = 0, "
                   "e = 0.1 rad, qd_d = 0.2 rad/s on one joint, K_p = 50 N m/rad (W); the print "
                   "sets qd_d = 0", "(5.64)-(5.68), any K_D", _joint_pd_example()),
        Comparison("(5.70)", False, "'V-dot negative as long as F_r is bounded': V-dot with "
                   "K_D = 2 N m s/rad, qd = 0.1 rad/s and a 1 N m user torque along the motion (W)",
                   "one joint, e = 0", -2.0 * 0.1**2 + 0.1 * 1.0),   # -K_D qd^2 + qd tau_user
        Comparison("(5.63)", False, "V-dot = 0 => De_x-dot = 0 = qd: end-point speed (m/s) of a "
                   "state with V-dot = 0 and De_x-dot = 0", "theta = (0.3, 0.4) rad on the torus, "
                   "Dx_r = J_v (0.5, 0) rad/s, k_po = k_do = 0", c["moving_twist_norm"]),
    ]
