"""The thesis' explicit PUMA 560 model (APPENDIX), typed in AS PRINTED.

These are the closed-form formulas of the appendix "PUMA 560 MANIPULATOR
KINEMATICS AND DYNAMICS" exactly as they are printed, *not corrected*: the
forward kinematics 0_6T, the Jacobian J_r (end-effector frame), the inertia
matrix H, the Coriolis/centrifugal vector V = C(q, qd) qd, the gravity vector g,
the friction law f_r and the parameter values p1..p27.  They are meant to be
compared with a correct derivation; every place where the print is incomplete,
ambiguous or looks wrong is listed in ``NOTES`` (it is implemented as printed
unless a note says otherwise).

Arguments: q, qd are length-6 arrays (rad, rad/s); ``l`` is a dict with keys
"l1".."l4" (m); ``p`` is a length-28 array with p[0] unused (p[i] = p_i).

Notation (the thesis defines only s_i and c_i; the rest is read from context,
chiefly from the requirement that the printed V be the Christoffel form of the
printed H, and it agrees with the abbreviations of Armstrong, Khatib & Burdick
(1986), "The explicit dynamic model and inertial parameters of the PUMA 560
arm", where C_ijk = cos(q_i + q_j + q_k), CC_i = C_i^2, SS_i = S_i^2,
SC_i = S_i C_i -- recalled from the paper, which is not in the seed material):

    =========  ===========================  ==========================================
    printed    read as                      why
    =========  ===========================  ==========================================
    s_i, c_i   sin q_i, cos q_i             defined in the text
    s_23,c_23  sin(q2+q3), cos(q2+q3)       usual; x3, r33 need it
    cc_2       cos(q2)**2                   H11 "p_3 c c_2"; -2 p3 s2 c2 in V1 q1d q2d
    ss_23      sin(q2+q3)**2                H11 "p_7 s s_23"; 2 p7 s23 c23 in V1
    sc_2       sin(q2) cos(q2)              V1 "-p_3 s c_2" = d(cc_2)/dq2 / 2
    sc_23      sin(q2+q3) cos(q2+q3)        V1 "p_7 s c_23" = d(ss_23)/dq2 / 2
    c_223      cos(2 q2 + q3)               d(2 c2 s23)/dq2 = 2 cos(2q2+q3): V1 q1d q2d
                                            has "2 p5 c_223" from H11's "2 p5 c2 s23";
                                            NOT c2*c23 (that would not match)
    c_2233     cos(2 q2 + 2 q3)             = 1 - 2 ss_23 = d(sc_23)/d(q2 or q3); it
                                            multiplies p10 (Armstrong's I10 SC23 term)
    c_44       cos(2 q4)                    Armstrong's C_ij = cos(q_i+q_j); only
                                            multiplies p18 = 0
    cc_4       cos(q4)**2                   like cc_2; only multiplies p18 = 0
    =========  ===========================  ==========================================

c_44 (in V2 and V4's q1d q2d term) and cc_4 (in V3 and V4's q1d q3d term) are
printed differently; each pair is used consistently, and both multiply p18,
which is 0 in the printed values, so the choice has no numeric effect here.

L_PRINTED: the thesis gives no numbers for l1..l4.  The values used here come
from Corke & Armstrong-Helouvry (1994), "A search for consensus among model
parameters reported for the PUMA 560 robot" / Corke's Robotics Toolbox
(a2 = 0.4318, d3 = 0.15005, a3 = 0.0203, d4 = 0.4318 m), identified with the
thesis' l1 (upper arm, multiplies c2), l2 (shoulder offset, multiplies s1/c1 in
x1/x2), l3 (forearm offset) and l4 (forearm length) by their places in 0_6T.
WARNING (ERRATA.md, APPENDIX rows "l3 > 0"): with these all-positive values the printed
0_6T is the MIRROR IMAGE of the PUMA. In the frames the formulas use (AKB 1986) the forearm
offset is a3 = -0.0203 m; a controller must use l3 < 0, e.g. puma560_errata.L_AKB.
"""
from __future__ import annotations

import numpy as np

__all__ = ["P_PRINTED", "L_PRINTED", "NOTES", "forward_kinematics", "jacobian",
           "inertia", "coriolis_vector", "gravity", "friction"]

# p_1 .. p_27 as printed (p[0] unused).
P_PRINTED = np.array([
    np.nan,
    2.7069, 4.1603, 1.7044, 0.7260, 0.4750, 0.4387, 0.4018,        # p1..p7
    -0.1698, 0.02375, -0.03102, -0.01578, 0.0, 0.0, 0.0,           # p8..p14
    0.0, 0.0, 0.0, 0.0, 0.193, 0.83, 0.2, 0.179,                   # p15..p22
    -39.56, -10.79, 1.024, 0.3585, -0.0927,                        # p23..p27
])

# Not in the thesis: Corke & Armstrong (1994) / Corke's toolbox (m).
L_PRINTED = {"l1": 0.4318, "l2": 0.15005, "l3": 0.0203, "l4": 0.4318}

NOTES = [
    # -- kinematics ---------------------------------------------------------
    "0_6T: all nine r_ij and x1..x3 are printed in full; nothing was completed. "
    "(The printed R is orthonormal with det +1 for any q; its third column is the "
    "approach direction, (0,0,1) at q = 0, where x = (l1 + l3, l2, l4).)",
    "0_6T: l1..l4 are never given numerically in the thesis; L_PRINTED is taken from "
    "Corke & Armstrong (1994) / Corke's toolbox (l1 = a2, l2 = d3, l3 = a3, l4 = d4).",
    "J_r: 'the nonzero elements of J_r are ...' lists J_r11..13, 21..23, 31..33, "
    "41..45, J_51..55 (printed J_{5k}^{P/E}), J_r61..64 and J_r66. Absent, hence zero "
    "as printed: J_r14, 15, 16, 24, 25, 26, 34, 35, 36, 46, 56, 65. For the linear rows "
    "1-3 that is right only because the printed J_r is the velocity of the wrist centre "
    "(the 0_6T origin), which joints 4-6 do not move; J_r46 = J_r56 = J_r65 = 0 are "
    "right because z6 is along joint 6's axis and perpendicular to joint 5's axis.",
    "J_r row 5 is printed as J_{51}^{P/E} .. J_{55}^{P/E} (a leftover superscript, "
    "apparently from another document); implemented as J_r51..J_r55.",
    "J_r43 = J_r42, J_r53 = J_r52, J_r63 = J_r62 are printed equal. This is NOT a typo: "
    "joints 2 and 3 have parallel axes, so their angular-velocity columns coincide "
    "(and rows 4-6 of column 1 equal the third row of the printed R, i.e. z0 in frame 6).",
    "J_r: the text says it gives the 'total velocity of the end effector in the end "
    "effector frame'; the row order is (v; w), frame 6 components, v being the velocity "
    "of the 0_6T origin (wrist centre) - no tool offset. Checked: the printed J_r equals "
    "[R^T dx/dq; vee(R^T dR/dq)] of the printed 0_6T (central differences, max error "
    "~1e-9 at 50 random q), so 0_6T and J_r are mutually consistent.",
    # -- equation of motion -------------------------------------------------
    "Equation of motion printed as 'H(q) qdd + C(q, qd) qd + f_r qd + g(q) = "
    "tau_6^0 J_r^T F_r^R': the right-hand side is garbled (presumably tau = J_r^T F_r "
    "with F_r the wrench in the end-effector frame R) and 'f_r qd' multiplies the "
    "friction by qd although the printed f_r (piecewise) is already a torque that "
    "contains qd. friction() returns the printed f_r itself, not f_r*qd.",
    # -- inertia -------------------------------------------------------------
    "H: only H11, H12, H13, H22, H23, H33, H34, H35, H44, H55, H66 are printed; H is "
    "completed by symmetry and every other entry (H14, H15, H16, H24, H25, H26, H36, "
    "H45, H46, H56) is 0, as printed. With P_PRINTED, H34 = H35 = 0 (p14 = 0).",
    "H11 = p1 + p3 cc_2 + p7 ss_23 + 2 p5 c2 s23: read cc_2 = cos^2 q2, ss_23 = "
    "sin^2(q2+q3). It has no p10 term, but V1 (q1d q2d and q1d q3d) and V2 (q1d^2) "
    "contain p10 c_2233 = p10 cos(2q2+2q3), which is what a term p10 sc_23 = p10 s23 c23 "
    "in H11 would produce (Armstrong et al.'s full a11 has an I10 SC23 term - recalled, not checked against the paper). With p10 = -0.03102 the "
    "printed H and V are inconsistent; implemented as printed (H11 without p10).",
    "H22 = p2 + p6 + 2 p5 s3 has no p11 term, but V2's q2d q3d coefficient "
    "2(-p11 s3 + p5 c3) = dH22/dq3 needs H22 to contain 2 p11 c3, and V3's q2d^2 "
    "coefficient -(-p11 s3 + p5 c3) = -dH22/dq3 / 2 needs the same. (H23 = p6 + p5 s3 + "
    "p11 c3 does have it.) Printed H22 implemented as printed (p11 = -0.01578).",
    "H11 has no p11 term either, yet V1's q1d q3d coefficient contains -2 p11 c2 s23 "
    "(as from 2 p11 c2 c23 in H11); the matching -2 p11 sin(2q2+q3) is then missing "
    "from V1's q1d q2d coefficient. No H11 reproduces both printed coefficients.",
    # -- Coriolis / centrifugal ------------------------------------------------
    "V3, qd1^2 term: printed (-p8 s23 + p12 c23) qd1^2, which is V1's qd3^2 coefficient "
    "dH13/dq3 copied. From the printed H (and from V1's q1d q3d coefficient) it should be "
    "-dH11/dq3 / 2 = -(c2 (p5 c23 - p11 s23) + p7 sc_23) - 0.5 p10 c_2233. Numerically "
    "significant (p5, p7, p8 nonzero); implemented as printed.",
    "V1, q2d q3d term: printed 2(-p8 s23 + p12 c23); from the printed H12, H13 it is "
    "dH12/dq3 + dH13/dq2 = -2 p8 s23 + p12 c23 (the 2 should not multiply p12). "
    "No numeric effect (p12 = 0); implemented as printed.",
    "V3 q1d q4d coefficient is +2 p14 c23 c4 c5 + s23(p13 + p18 cc_4) while V4's q1d q3d "
    "coefficient is -(-2 p14 c23 c4 c5 + s23(p13 + p18 cc_4)); since H does not depend "
    "on q1 the two must be negatives of each other, so one sign of the p14 term is wrong. "
    "No numeric effect (p14 = 0); implemented as printed.",
    "V2 q1d q5d has -c23 s4 (2 p14 c5 + p16) while V3 q1d q5d has -c23 s4 (p14 c5 + p16) "
    "(factor 2 on p14 differs). Not necessarily an error (no identity ties b215 to "
    "b315, and H15, H25 are not printed), but worth checking against a derivation; no "
    "numeric effect (p14 = p16 = 0).",
    "V: the terms in p13..p18 (all 0 in P_PRINTED) refer to inertia entries that are not "
    "printed (H14, H15, H24, H25, H45, q4/q5 dependence of H11..H23), so they cannot be "
    "checked against the printed H; they are typed in as printed and vanish numerically.",
    "V: 'p_3 s c_2', 'p_7 s c_23', 'p_14 s c_23', 'p_14 s s_23' read as sc_2 = s2 c2, "
    "sc_23 = s23 c23, ss_23 = s23^2 (the space is an artefact of the typesetting). "
    "c_223 read as cos(2q2+q3) and c_2233 as cos(2q2+2q3) (Armstrong's C_ijk), which is "
    "what makes the q1d q2d coefficient of V1 equal dH11/dq2 for the printed p3, p5, p7 "
    "terms. c_44 read as cos(2q4), cc_4 as cos^2 q4 (both multiply p18 = 0).",
    "V6 = 0 as printed (true only because every printed H entry is independent of q6 and "
    "H16 = H26 = ... = 0).",
    # -- gravity ---------------------------------------------------------------
    "g: g1 = g6 = 0 (not printed). g2 = p23 c2 + p24 s23 + p25 s2 lacks the p26 c23 term "
    "that g3 = p24 s23 + p26 c23 implies (the gravity torque of a term in q2+q3 acts "
    "equally on joints 2 and 3), and neither g2 nor g3 contains the p27 terms "
    "p27 (s23 c5 + c23 c4 s5) implied by g4, g5. So the printed g is not the gradient "
    "of any potential (as recalled, Armstrong et al.'s simplified g2 omits the same small terms). "
    "Implemented as printed.",
    # -- friction ----------------------------------------------------------------
    "f_r4..f_r6: the viscous term is printed with q1-dot (0.41 qd1, 0.43 qd1, 0.22 qd1) "
    "while the case distinction is on qd4, qd5, qd6 - surely a typo for qd4..qd6. "
    "friction(qd, as_printed=True) uses qd[0]; as_printed=False uses qd[3..5].",
    "f_r: the negative-velocity branches have different viscous coefficients from the "
    "positive ones for joints 1-3 (4.94/3.45, 7.67/8.53, 3.27/3.02) and different "
    "Coulomb magnitudes (8.43/8.26, ...); implemented as printed. At qd = 0 f_r = 0 "
    "(printed), i.e. no static friction / stiction model.",
    # -- parameters -----------------------------------------------------------------
    "p1..p27 'approximated from those reported by Armstrong, 1986'; several differ "
    "noticeably from Armstrong et al.'s simplified-model numbers as recalled (e.g. 2 p5 = "
    "0.95 vs about 0.744 for the c2 s23 term of a11; not checked against the paper). Taken as printed; p12..p18 printed as 0.0, so every p14-"
    "p18 term of H and V vanishes.",
]


def _trig(q):
    q = np.asarray(q, dtype=float)
    s, c = np.sin(q), np.cos(q)
    s1, s2, s3, s4, s5, s6 = s
    c1, c2, c3, c4, c5, c6 = c
    s23, c23 = np.sin(q[1] + q[2]), np.cos(q[1] + q[2])
    return s1, s2, s3, s4, s5, s6, c1, c2, c3, c4, c5, c6, s23, c23


def forward_kinematics(q, l=L_PRINTED):
    """The printed 0_6T (4x4)."""
    s1, s2, s3, s4, s5, s6, c1, c2, c3, c4, c5, c6, s23, c23 = _trig(q)
    l1, l2, l3, l4 = l["l1"], l["l2"], l["l3"], l["l4"]
    a = s23 * l4 + c2 * l1 + c23 * l3
    x1 = a * c1 - s1 * l2
    x2 = a * s1 + c1 * l2
    x3 = -s23 * l3 + c23 * l4 - s2 * l1
    r11 = (-c23 * s4 * s6 - s23 * s5 * c6 + c23 * c4 * c5 * c6) * c1 - s1 * c4 * s6 - s1 * s4 * c5 * c6
    r12 = (-c23 * s4 * c6 + s23 * s5 * s6 - c23 * c4 * c5 * s6) * c1 - s1 * c4 * c6 + s1 * s4 * c5 * s6
    r13 = (c23 * c4 * s5 + s23 * c5) * c1 - s1 * s4 * s5
    r21 = (-c23 * s4 * s6 - s23 * s5 * c6 + c23 * c4 * c5 * c6) * s1 + c1 * s4 * c5 * c6 + c1 * c4 * s6
    r22 = (-c23 * s4 * c6 + s23 * s5 * s6 - c23 * c4 * c5 * s6) * s1 - c1 * s4 * c5 * s6 + c1 * c4 * c6
    r23 = (c23 * c4 * s5 + s23 * c5) * s1 + c1 * s4 * s5
    r31 = -s23 * c4 * c5 * c6 + s23 * s4 * s6 - c23 * s5 * c6
    r32 = s23 * c4 * c5 * s6 + s23 * s4 * c6 + c23 * s5 * s6
    r33 = -s23 * c4 * s5 + c23 * c5
    return np.array([[r11, r12, r13, x1],
                     [r21, r22, r23, x2],
                     [r31, r32, r33, x3],
                     [0.0, 0.0, 0.0, 1.0]])


def jacobian(q, l=L_PRINTED):
    """The printed J_r (6x6); entries not printed are 0 ("the nonzero elements")."""
    s1, s2, s3, s4, s5, s6, c1, c2, c3, c4, c5, c6, s23, c23 = _trig(q)
    l1, l2, l3, l4 = l["l1"], l["l2"], l["l3"], l["l4"]
    a = c2 * l1 + c23 * l3 + s23 * l4
    J = np.zeros((6, 6))
    J[0, 0] = (c5 * c6 * (-c23 * c4 * l2 + a * s4)
               + s6 * (c23 * s4 * l2 + a * c4) + s5 * c6 * s23 * l2)
    J[0, 1] = (c4 * c5 * c6 - s4 * s6) * (s3 * l1 + l4) + s5 * c6 * (c3 * l1 + l3)
    J[0, 2] = (c4 * c5 * c6 - s4 * s6) * l4 + s5 * c6 * l3
    J[1, 0] = (-c5 * s6 * (-c23 * c4 * l2 + a * s4)
               + c6 * (c23 * s4 * l2 + a * c4) - s5 * s6 * s23 * l2)
    J[1, 1] = -(c4 * c5 * s6 + s4 * c6) * (s3 * l1 + l4) - s5 * s6 * (c3 * l1 + l3)
    J[1, 2] = -(c4 * c5 * s6 + s4 * c6) * l4 - s5 * s6 * l3
    J[2, 0] = s5 * (-c23 * c4 * l2 + a * s4) - c5 * s23 * l2
    J[2, 1] = c4 * s5 * (s3 * l1 + l4) - c5 * (c3 * l1 + l3)
    J[2, 2] = c4 * s5 * l4 - c5 * l3
    J[3, 0] = -s23 * (c4 * c5 * c6 - s4 * s6) - c23 * s5 * c6
    J[3, 1] = c4 * s6 + s4 * c5 * c6
    J[3, 2] = c4 * s6 + s4 * c5 * c6          # printed equal to J_r42 (parallel axes)
    J[3, 3] = -s5 * c6
    J[3, 4] = s6
    J[4, 0] = s23 * (c4 * c5 * s6 + s4 * c6) + c23 * s5 * s6   # printed J_51^{P/E}
    J[4, 1] = c4 * c6 - s4 * c5 * s6                           # J_52^{P/E}
    J[4, 2] = c4 * c6 - s4 * c5 * s6                           # J_53^{P/E}
    J[4, 3] = s5 * s6                                          # J_54^{P/E}
    J[4, 4] = c6                                               # J_55^{P/E}
    J[5, 0] = -s23 * c4 * s5 + c23 * c5
    J[5, 1] = s4 * s5
    J[5, 2] = s4 * s5
    J[5, 3] = c5
    J[5, 5] = 1.0                             # J_r65 not printed -> 0
    return J


def inertia(q, p=P_PRINTED):
    """The printed H (6x6), completed by symmetry; unprinted entries are 0."""
    s1, s2, s3, s4, s5, s6, c1, c2, c3, c4, c5, c6, s23, c23 = _trig(q)
    cc2, ss23 = c2 * c2, s23 * s23
    H = np.zeros((6, 6))
    H[0, 0] = p[1] + p[3] * cc2 + p[7] * ss23 + 2 * p[5] * c2 * s23
    H[0, 1] = p[4] * s2 + p[8] * c23 + p[9] * c2
    H[0, 2] = p[8] * c23 + p[12] * s23
    H[1, 1] = p[2] + p[6] + 2 * p[5] * s3
    H[1, 2] = p[6] + p[5] * s3 + p[11] * c3
    H[2, 2] = p[20] + p[6]
    H[2, 3] = -p[14] * s4 * s5
    H[2, 4] = p[14] * c4 * c5
    H[3, 3] = p[21] + p[13]
    H[4, 4] = p[22] + p[16]
    H[5, 5] = p[19]
    iu = np.triu_indices(6, 1)
    H[(iu[1], iu[0])] = H[iu]
    return H


def coriolis_vector(q, qd, p=P_PRINTED):
    """The printed V = C(q, qd) qd (length 6); V6 = 0."""
    s1, s2, s3, s4, s5, s6, c1, c2, c3, c4, c5, c6, s23, c23 = _trig(q)
    q = np.asarray(q, dtype=float)
    d1, d2, d3, d4, d5, d6 = np.asarray(qd, dtype=float)
    sc2, sc23, ss23 = s2 * c2, s23 * c23, s23 * s23
    c223 = np.cos(2 * q[1] + q[2])             # cos(q2 + q2 + q3)
    c2233 = np.cos(2 * q[1] + 2 * q[2])        # cos(q2 + q2 + q3 + q3)
    c44 = np.cos(2 * q[3])                     # cos(q4 + q4)
    cc4 = c4 * c4

    # repeated brackets (printed several times)
    b112 = -p[3] * sc2 + p[5] * c223 + p[7] * sc23
    b13 = -p[8] * s23 + p[12] * c23
    b114 = -s4 * s5 * (p[14] * sc23 + p[15] * c2 * c23) + p[17] * c4 * s5
    b115 = (p[14] * (-ss23 * s5 + sc23 * c4 * c5)
            + p[15] * c2 * (-s23 * s5 + c23 * c4 * c5) + p[17] * s4 * c5)
    b23 = -p[11] * s3 + p[5] * c3
    b214 = s23 * (p[13] + p[18] * c44) + c4 * s5 * (-p[14] * c23 + 2 * p[15] * s2)
    b215 = -c23 * s4 * (2 * p[14] * c5 + p[16]) + 2 * p[15] * s2 * s4 * c5
    b225 = -p[14] * s5 + p[15] * (c3 * c4 * c5 - s3 * s5)

    V1 = ((p[4] * c2 - p[8] * s23 - p[9] * s2) * d2**2
          + b13 * d3**2
          + (2 * b112 + p[10] * c2233) * d1 * d2
          + (2 * (c2 * (p[5] * c23 - p[11] * s23) + p[7] * sc23) + p[10] * c2233) * d1 * d3
          + 2 * b114 * d1 * d4
          + 2 * b115 * d1 * d5
          + 2 * b13 * d2 * d3)
    V2 = (-(b112 + 0.5 * p[10] * c2233) * d1**2
          + b23 * d3**2
          + b214 * d1 * d4
          + b215 * d1 * d5
          + 2 * b23 * d2 * d3
          - 2 * p[15] * c3 * s4 * s5 * d2 * d4
          + 2 * b225 * d2 * d5
          - 2 * p[15] * c3 * s4 * s5 * d3 * d4
          + 2 * b225 * d3 * d5)
    V3 = (b13 * d1**2                          # as printed (see NOTES)
          - b23 * d2**2
          + (-p[14] * c4 * s5) * (d4**2 + d5**2)
          + (2 * p[14] * c23 * c4 * c5 + s23 * (p[13] + p[18] * cc4)) * d1 * d4
          - c23 * s4 * (p[14] * c5 + p[16]) * d1 * d5
          - 2 * p[14] * s5 * (d2 * d5 + d3 * d5)
          - 2 * p[14] * s4 * c5 * d4 * d5)
    V4 = (-b114 * d1**2
          + p[15] * c3 * s4 * s5 * d2**2
          - b214 * d1 * d2
          - (-2 * p[14] * c23 * c4 * c5 + s23 * (p[13] + p[18] * cc4)) * d1 * d3
          - p[16] * s23 * c4 * d1 * d5
          + p[16] * s4 * (d2 * d5 + d3 * d5))
    V5 = (-b115 * d1**2
          - b225 * d2**2
          - b215 * d1 * d2
          + c23 * s4 * (p[14] * c5 + p[16]) * d1 * d3
          + p[16] * s23 * c4 * d1 * d4
          - p[16] * s4 * (d2 * d4 + d3 * d4))
    V6 = 0.0
    return np.array([V1, V2, V3, V4, V5, V6])


def gravity(q, p=P_PRINTED):
    """The printed g (length 6); g1 = g6 = 0."""
    s1, s2, s3, s4, s5, s6, c1, c2, c3, c4, c5, c6, s23, c23 = _trig(q)
    return np.array([
        0.0,
        p[23] * c2 + p[24] * s23 + p[25] * s2,
        p[24] * s23 + p[26] * c23,
        -p[27] * s23 * s4 * s5,
        p[27] * (c23 * s5 + s23 * c4 * c5),
        0.0,
    ])


# (viscous, coulomb) for qd > 0 and for qd < 0, joints 1..6, as printed
_FRICTION_POS = ((4.94, 8.43), (7.67, 12.71), (3.27, 5.93),
                 (0.41, 0.85), (0.43, 0.67), (0.22, 0.30))
_FRICTION_NEG = ((3.45, -8.26), (8.53, -11.34), (3.02, -5.57),
                 (0.41, -1.29), (0.43, -1.04), (0.22, -0.81))


def friction(qd, as_printed=True):
    """The printed f_r (length 6): b qd + f for qd > 0, b' qd + f' for qd < 0, 0 at 0.

    as_printed=True multiplies the viscous terms of joints 4-6 by qd[0] (the print
    has q1-dot there); as_printed=False uses qd[3..5].  The branch is always chosen
    by the joint's own velocity, as printed.
    """
    qd = np.asarray(qd, dtype=float)
    f = np.zeros(6)
    for i in range(6):
        v = qd[0] if (as_printed and i >= 3) else qd[i]
        if qd[i] > 0:
            b, c = _FRICTION_POS[i]
        elif qd[i] < 0:
            b, c = _FRICTION_NEG[i]
        else:
            continue
        f[i] = b * v + c
    return f
