"""The thesis' dumbbell (section 3.2, equations (3.6)-(3.113)), typed in AS PRINTED.

These are the printed formulas of section 3.2 "Dumbbell" of the thesis (seed text
``000_ab3852ee14ebe151.txt``), transcribed with numpy and *not corrected*: the
ZYX Euler-angle kinematics (3.6)-(3.21), (3.43)-(3.44), the rigid dumbbell
(3.25)-(3.42), the dumbbell with free wheels (3.45)-(3.74), the contact case
(3.75)-(3.103) and rolling without slip (3.104)-(3.113).  They are meant to be
evaluated at a point and compared with a correct derivation by Kane's method;
every place where the print is garbled (the seed is OCR text), ambiguous, or
refers to something it does not define is listed in ``NOTES`` (keyed by equation
number).  Where the print is ambiguous the most literal reading is implemented
and the choice is stated in ``NOTES``.

Conventions used by every function
----------------------------------
params  dict with keys m_D, m_w1, m_w2 (kg), r, R, L (m), g (m/s^2).
euler   (alpha, beta, gamma) in rad, the ZYX angles of (3.6).
u       array of generalized speeds, index 0 = u1: u6 = (u1..u6) for the rigid
        dumbbell, u8 = (u1..u8) otherwise (u7, u8 = wheel spin rates (3.45)).
du      the same for their time derivatives.
F, M    the six printed numbers F1, F2, F3, M1, M2, M3 of (3.35)/(3.88), passed
        through exactly as the printed equations use them (no frame conversion;
        (3.35) calls them D-components, the printed (3.40)-(3.42) and
        (3.98)-(3.100) use F1..F3 as if they were F-components -- see NOTES).
Fr      the six printed reaction-force numbers F_r1..F_r6 of (3.89)-(3.92).
wheel   1 or 2 (also accepted: "W1", "W2").
Vectors are returned as numpy arrays of D-frame components (i_D, j_D, k_D)
unless a docstring says otherwise.
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "NOTES", "inertias", "rotation", "rotation_product", "euler_from_rotation",
    "omega_from_euler_rates", "euler_rates", "jacobian_Jv", "rigid_udot",
    "free_udot", "wheel_inertia_torque_free", "wheel_inertia_torque_contact",
    "wheel_angular_acceleration_free", "wheel_angular_acceleration_contact",
    "wheel_centre_velocity", "wheel_centre_acceleration", "contact_point_velocity",
    "contact_residuals", "rolling_speeds", "rolling_speed_derivatives",
    "rolling_udot",
    # extras (printed formulas not in the brief, used by the ones above)
    "wheel_frame", "wheel_frame_in_D", "wheel_contact_force", "wheel_contact_moment",
]


NOTES = {
    # -- notation / OCR ------------------------------------------------------
    "(3.6)": "OCR prints 'ca', 'sa' (and 'a' in (3.10), (3.43), (3.44), (3.112)) for "
             "cos(alpha), sin(alpha); read as alpha throughout. The printed product "
             "Rx(gamma) Ry(beta) Rz(alpha) maps [i_F; j_F; k_F] to [i_D; j_D; k_D]; "
             "rotation_product() returns its TRANSPOSE so that it is comparable with "
             "(3.8) (by (3.7), [i_F; j_F; k_F] = FR^D [i_D; j_D; k_D]). The two agree "
             "to rounding (residual ~1e-16), so (3.6)-(3.8) are mutually consistent.",
    "(3.8)": "FR^D as printed: rows are i_F, j_F, k_F in D components, i.e. columns are "
             "i_D, j_D, k_D in F components (the usual Rz(alpha) Ry(beta) Rx(gamma)). "
             "Orthonormal, det +1. The same matrix rows appear again in (3.21), "
             "(3.51)-(3.54) and (3.56), all consistently.",
    "(3.10)": "Implemented literally: beta = atan2(-r31, sqrt(r11^2 + r21^2)) (so "
              "cos(beta) >= 0 always: beta is returned in [-pi/2, pi/2]), then alpha and "
              "gamma use r21/c_beta, r11/c_beta, r32/c_beta, r33/c_beta with c_beta = "
              "cos(beta) of the beta just computed. The division is harmless for "
              "c_beta > 0 (positive scale) and gives nan/inf at c_beta = 0, as the text "
              "says. 'the real parts of the elements of X and Y' is MATLAB wording; "
              "ignored (inputs are real).",
    "(3.19)": "Text: 'total velocity of D in Cartesian frame D'. J_v (3.21) maps u = "
              "(u1..u6) = (omega; F-components of V^D*) to xdot = (D-components of "
              "V^D*; omega): rows 1-3 are (FR^D)^T acting on (u4, u5, u6), rows 4-6 "
              "copy (u1, u2, u3). Note the reordering (v first, omega second) relative "
              "to u. OCR 'sy', 'cy' in (3.21) read as sin(gamma), cos(gamma).",
    "(3.23)": "Printed 'T^D = -Fa^{D*} . I^D - ...': the symbol a^{D*} is the linear "
              "acceleration of D* in (3.22); the angular acceleration Fa^D of (3.15) is "
              "what is meant (and what (3.25) uses). Likewise (3.31)-(3.33) print "
              "w^{D*}, T^{D*} and 'A w' (frame A) for the rigid body D. Notation only; "
              "nothing to implement.",
    "(3.28)": "I_2 of (3.28) and I_2 of (3.103) are printed identically; inertias()['I2'] "
              "serves both. I_2 includes the wheels' transverse inertia (1/4) m_w R^2 "
              "and their transfer term (m_w1 + m_w2) L^2/4 (wheels at +-L/2 along i_D).",
    "(3.37)-(3.42)": "rigid_udot solves the printed equations for du: du1 = M1/I1, "
                     "du2 = (M2 + I u1 u3)/I2, du3 = (M3 - I u1 u2)/I2, du4 = F1/m, "
                     "du5 = F2/m, du6 = (F3 - m g)/m, with I1, I2, I = I2 - I1 of "
                     "(3.26)-(3.28) and m of (3.30). euler is accepted but unused "
                     "(the printed equations do not contain the angles).",
    "(3.40)-(3.42)": "With F^D* = F1 i_D + F2 j_D + F3 k_D - m g k_F of (3.35) and the "
                     "partial velocities i_F, j_F, k_F of (3.34), Kane's F_g4..F_g6 are "
                     "F^D*.i_F etc., which mix F1..F3 through FR^D; the printed "
                     "m du4 - F1 = 0 etc. use F1..F3 as F-frame components. Implemented "
                     "as printed (F passed through).",
    "(3.43)-(3.44)": "(3.44) is the exact inverse of (3.43)/(3.14) (checked numerically "
                     "here: residual ~1e-16 away from c_beta = 0).",
    "(3.48)-(3.49)": "Printed alpha^{W1} = du7 i_D + du2 j_D + du3 k_D: the derivative of "
                     "the D-components only; the transport term omega^D x omega^{W1} = "
                     "(0, u3 (u7 - u1), u2 (u1 - u7)) is absent (compare (3.81), which "
                     "does add such a term). Implemented as printed.",
    "(3.54)": "OCR prints the superscript as 'W_2^z'; read as W_2^* (wheel-2 centre).",
    "(3.55)": "Last line prints 'A w_{u7}^{W1} = A w_{u3}^{W2} = i_D'; u3 cannot be meant "
              "(line 3 gives A w_{u3}^{W2} = k_D): read as A w_{u8}^{W2} = i_D. "
              "Also 'A w' (frame A) where F w (frame F) is meant. Not used by any function "
              "here (no partial-velocity function is provided).",
    "(3.57)": "Printed generically (no superscripts); (3.58), (3.60), (3.61), (3.86), "
              "(3.87) are its printed applications and are what is implemented.",
    "(3.60)-(3.61)": "I^{W1}, I^{W2} are (3.62)/(3.63): I^W = I_2^W - I_1^W = -(1/4) m_w R^2 "
                     "(negative). Uses omega^{W} = (u7 or u8, u2, u3) of (3.46)/(3.47) "
                     "and the printed alpha^W of (3.48)/(3.49).",
    "(3.64)": "R^{D*} uses m_D (not m); the wheel masses enter through R^{W1*}, R^{W2*}. "
              "(3.70)-(3.72) then use m, which is (3.30) = m_D + m_w1 + m_w2.",
    "(3.67)-(3.74)": "free_udot: du1 = M1/I_1^D (3.59, shaft only); du2, du3 from "
                     "(3.68)/(3.69) with the printed 'I_2' = I_2 of (3.28) (no superscript "
                     "in the print; (3.28) is the only I_2 defined before (3.68), and it "
                     "equals (3.103)); 'I^D' = I_2^D - I_1^D (3.59); 'I^{W1}', 'I^{W2}' = "
                     "I_2^W - I_1^W (3.62)/(3.63) -- NOT I_1^W as in (3.96); du4..du6 as "
                     "(3.40)-(3.42) with m of (3.30); du7 = du8 = 0 from (3.73)/(3.74). "
                     "euler accepted but unused.",
    "(3.68)-(3.69)": "Sign pattern as printed: (3.68) '- I^{W1} u7 u3 - I^{W2} u8 u3', "
                     "(3.69) '+ I^{W1} u7 u2 + I^{W2} u8 u2', consistent with (3.60)/(3.61). "
                     "The contact-case counterparts (3.96)/(3.97) instead have '+ I_1^W u u3' "
                     "and '- I_1^W u u2', consistent with (3.86)/(3.87).",
    "(3.77)-(3.78)": "Implemented as wheel_frame (rows i_W1, j_W1, k_W1 in F components) "
                     "and wheel_frame_in_D (the same rows in D components). They are "
                     "mutually consistent with (3.8): wheel_frame = wheel_frame_in_D @ "
                     "FR^D^T to rounding. The text uses one frame W1 for both wheels "
                     "((3.91), (3.92) write i_{w1}, j_{w1}, k_{w1} for wheel 2).",
    "(3.79)": "Printed omega^{W1} = u1 i_D + u2 j_D + u3 k_D, although (3.46) and the "
              "contact-point velocity (3.82) use u7 i_D for W1 (and (3.83) uses u8 for "
              "W2). (3.81) follows (3.79) and uses u1 and du1; (3.84) uses u8, du8. Both "
              "implemented as printed (wheel_angular_acceleration_contact).",
    "(3.81)": "First line: du1 i + du2 j + du3 k + omega^A x A omega^{W1}; the second line "
              "takes A omega^{W1} = u1 i_D and omega^A = u2 j_D + u3 k_D of (3.80). The "
              "third line (the result) is implemented: (du1, du2 + u3 u1, du3 - u2 u1). "
              "The contact-case torque (3.86) is what (3.57) gives with omega^{W1} = "
              "(u7, u2, u3) and alpha^{W1} = (du7, du2 + u3 u7, du3 - u2 u7), i.e. the "
              "form of (3.84) with u7 -- not (3.81) with its u1. Implemented as printed.",
    "(3.82)": "The first line repeats the same expression twice ('= V + omega x (-R k_W1) "
              "= V + omega x (-R k_W1)'); harmless. Uses k_W1 = s_gamma j_D + c_gamma k_D "
              "(3.78) and omega^{W1} with u7 (not (3.79)'s u1). 'F V^{W1}' is the wheel "
              "centre velocity (3.51) (printed without the star); contact_point_velocity "
              "uses (3.51)/(3.52), as the brief asks.",
    "(3.86)-(3.87)": "Printed with I_1^W in the gyroscopic terms: (-I_1 du7, -(I_2 du2 + "
                     "I_1 u3 u7), -(I_2 du3 - I_1 u2 u7)) with I_1 = I_1^{W}, I_2 = I_2^{W} "
                     "of (3.62)/(3.63). Implemented as printed. (The free-case (3.60) has "
                     "the opposite sign and I^W = I_2^W - I_1^W.)",
    "(3.88)": "F^{D*} now carries -m_D g k_F (not -m g k_F as in (3.35)); the wheels' "
              "weights are in (3.89)/(3.91).",
    "(3.89)": "Both printed forms (W1-frame and D-frame components) agree (with (3.77)/"
              "(3.78) and k_F = -s_beta i_D + c_beta s_gamma j_D + c_beta c_gamma k_D); "
              "wheel_contact_force returns the D-frame form.",
    "(3.91)": "Printed with the wheel-1 frame unit vectors (i_{w1}, j_{w1}, k_{w1}) for "
              "wheel 2 and 'g k_F' (bar missing); both forms agree as for (3.89).",
    "(3.92)": "The two printed forms DISAGREE: middle 'R(F_r4 i_{w1} - F_r5 j_{w1})' "
              "vs final 'R(F_r5 i_D - F_r4 c_gamma j_D + F_r4 s_gamma k_D)' = "
              "R(F_r5 i_W1 - F_r4 j_W1). The final form is the analogue of (3.90) "
              "(F_r2 -> F_r5, F_r1 -> F_r4) and is the one used by (3.96), (3.97) "
              "((F_r1 + F_r4) R c_gamma terms) and (3.102) (F_r5 R). "
              "wheel_contact_moment(..., form='final') (default) returns the final "
              "form; form='middle' returns the middle one resolved in D by (3.78).",
    "(3.93)-(3.94)": "Superscripts D, w1, w2 printed without the star (D*, W1*, W2*); "
                     "notation only.",
    "(3.95)": "Uses I_1^D (3.59), as printed.",
    "(3.96)-(3.97)": "Implemented literally, term by term and sign by sign, as printed "
                     "(contact_residuals). 'I_2' is the one defined after the equations, "
                     "(3.103) (= (3.28)); 'I^D' is (3.59); the gyroscopic wheel terms use "
                     "I_1^{w1}, I_1^{w2} (not I^W), '+ I_1^{w1} u7 u3 + I_1^{w2} u8 u3' in "
                     "(3.96) and '- I_1^{w1} u7 u2 - I_1^{w2} u8 u2' in (3.97). The leading "
                     "signs of the force brackets are '+ L/2 (...)' in (3.96) and "
                     "'- L/2 (...)' in (3.97), '+ (F_r1 + F_r4) R c_gamma' and "
                     "'- (F_r1 + F_r4) R s_gamma'. Checked by hand: these force signs "
                     "follow from (3.56), (3.89)-(3.92 final form) via (3.36), EXCEPT the "
                     "gravity terms: with wheel centres at +-L/2 the same bookkeeping "
                     "gives (m_w1 - m_w2) g c_beta c_gamma (resp. s_gamma), the print has "
                     "(m_w1 + m_w2). Moreover (3.96)/(3.97) (like (3.68)/(3.69)) contain no "
                     "du4..du6 terms, which the wheel-centre accelerations (3.53)/(3.54) "
                     "bring in with weight (m_w1 - m_w2) L/2; that, and calling D* the "
                     "dumbbell centre of gravity (3.16) with wheels at +-L/2 (3.50), "
                     "presupposes m_w1 = m_w2 -- for which the printed gravity term "
                     "should vanish. (It cancels in s_gamma (3.96) + c_gamma (3.97), so "
                     "it does not reach (3.113).) Implemented as printed.",
    "(3.98)-(3.100)": "m is (3.30). F1, F2, F3 appear as F-frame components (as in "
                      "(3.40)-(3.42)); the reaction-force terms do resolve the W1-frame "
                      "F_r through (3.77). Implemented as printed.",
    "(3.101)-(3.102)": "I_1^{w1}, I_1^{w2} of (3.62)/(3.63); (3.102) uses F_r5 (wheel 2's "
                       "j_W component), consistent with (3.92)'s final form.",
    "(3.103)": "Identical to (3.28); inertias()['I2'] is used wherever the print says I_2.",
    "(3.104)-(3.107)": "(3.105) and (3.107) write (FR^D)^T [u4 u5 u6]^T (correct: D "
                       "components of V^D*), while (3.110) writes FR^D [u4 u5 u6]^T "
                       "(transpose dropped). More importantly, the L/2 terms of (3.105) "
                       "(-R u7 c_gamma + L/2 u3, R u7 s_gamma - L/2 u2) are NOT what "
                       "(3.104) gives with V^{W1*} of (3.51) (which has +0.5 L u3, "
                       "-0.5 L u2, hence -R u7 c_gamma - L/2 u3, R u7 s_gamma + L/2 u2); "
                       "(3.105) carries the signs of (3.52) and (3.107) those of (3.51), "
                       "i.e. W1 and W2 are swapped. Consequently the printed (3.108) has "
                       "the opposite sign of u2, u3 to what (3.104)/(3.106) with "
                       "(3.51)/(3.52) imply: at the speeds of rolling_speeds() the "
                       "printed contact-point velocities (3.82)/(3.85) are not zero "
                       "(e.g. (0, 0.038, -0.032) m/s for W1 at m_D=2, m_w1=0.7, m_w2=0.5, "
                       "r=0.02, R=0.1, L=0.4, euler=(0.3,-0.4,0.7), u1=0.1, u7=2, "
                       "u8=1.5), while with u2, u3 negated both vanish to 1e-17. "
                       "(3.108)/(3.111) are implemented as printed; (3.111) itself is "
                       "consistent with (3.105)/(3.107)/(3.110).",
    "(3.108)-(3.111)": "rolling_speeds returns u = (u1, u2..u6 from (3.108)/(3.111), u7, "
                       "u8). u2, u3 depend on gamma, u4, u5 on alpha; beta does not "
                       "appear. u6 = 0.",
    "(3.109)": "The printed derivative already has u2, u3 replaced by (3.108) and "
               "gamma_dot by (3.44) (so (3.109) is valid only ON the constraint). "
               "rolling_speed_derivatives uses u1, u7, u8 from the given u8 vector and "
               "ignores its u2..u6. Checked: (3.109) and (3.112) equal the time "
               "derivatives of the printed (3.108)/(3.111) along (3.44) (central "
               "differences, error ~3e-11), so they are consistent with the print.",
    "(3.112)": "Likewise alpha_dot replaced by (3.44) with (3.108) inserted: "
               "alpha_dot = (R/L)(u7 - u8)/c_beta, giving the printed (u7^2 - u8^2) "
               "R c_alpha/(L c_beta). Consistent with (3.111) and (3.44).",
    "(3.113)": "First line printed 'I_1^D du1 = M1' -> I_1^D of (3.59) (shaft only), "
               "as (3.95); NOT I_1 of (3.27). c4 = -I_2 R^2/L^2 uses I_2 of (3.103) "
               "(the only I_2 in scope; printed without superscript); c5 = m R^2/4 with "
               "m of (3.30); 'm_{W1}', 'm_{W2}' in c1, c2 are m_w1, m_w2; 'I^D' is "
               "(3.59); c3 uses F1, F2 as F-frame components (as (3.98)/(3.99) do). "
               "c1..c6 and the du7, du8 lines are implemented exactly as printed "
               "(W1 inertias in the du7 line, W2 inertias in the du8 line); u2, u3 in "
               "c1, c2 are taken from the given u vector. The print does not show the "
               "derivation. CHECK (internal consistency only): solving the printed "
               "(3.95)-(3.102) with du2..du6 from the printed (3.109)/(3.112) (unknowns "
               "du1, du7, du8, F_r1 + F_r4, F_r2, F_r3, F_r5, F_r6) gives, with "
               "S = c1 s_gamma + c2 c_gamma and the printed c1..c5, "
               "D du7 = (R/L) S (I_1^W2 + 2 c5) + (I_1^W2 + 2 c4) c3, "
               "D du8 = -(R/L) S (I_1^W1 + 2 c5) + (I_1^W1 + 2 c4) c3, "
               "D = I_1^W1 I_1^W2 + (I_1^W1 + I_1^W2)(c4 + c5) + 4 c4 c5. The printed "
               "(3.113) differs in three places: no factor R/L on S, the W1/W2 "
               "inertias swapped in the numerators (matters only if m_w1 != m_w2), and "
               "2 c4 c5 instead of 4 c4 c5 in c6. E.g. at m_D=2, m_w1=0.7, m_w2=0.5, "
               "r=0.02, R=0.1, L=0.4, g=9.81, euler=(0.3,-0.4,0.7), u from (3.108)/(3.111) "
               "with u1=0.5, u7=2, u8=1.5, F=(1,-2,3), M=(0.1,0.2,-0.3): printed "
               "(du7, du8) = (-25.33, 52.85), solution of the printed equations "
               "(2.595, 9.190) rad/s^2. du1 agrees (250).",
}


# -- helpers --------------------------------------------------------------------

def _sc(euler):
    a, b, c = (float(x) for x in euler)
    return np.sin(a), np.cos(a), np.sin(b), np.cos(b), np.sin(c), np.cos(c)


def _wheel(wheel):
    if wheel in (1, "1", "W1", "w1", "W_1"):
        return 1
    if wheel in (2, "2", "W2", "w2", "W_2"):
        return 2
    raise ValueError(f"wheel must be 1 or 2, got {wheel!r}")


def _vec(x, n, name):
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.shape != (n,):
        raise ValueError(f"{name} must have {n} entries, got shape {x.shape}")
    return x


# -- inertias ---------------------------------------------------------------------

def inertias(params):
    """Printed inertias and mass.

    I1 (3.27), I2 (3.28) (= (3.103)), I = I2 - I1 (3.26);
    I1_D, I2_D, I_D = I2_D - I1_D (3.59);
    I1_W1, I2_W1, I_W1 = I2_W1 - I1_W1 (3.62); I1_W2, I2_W2, I_W2 (3.63);
    m = m_D + m_w1 + m_w2 (3.30).
    """
    mD, m1, m2 = params["m_D"], params["m_w1"], params["m_w2"]
    r, R, L = params["r"], params["R"], params["L"]
    I1 = 0.5 * mD * r**2 + 0.5 * (m1 + m2) * R**2                              # (3.27)
    I2 = (0.25 * mD * r**2 + 0.25 * (m1 + m2) * R**2 + mD * L**2 / 12.0
          + (m1 + m2) * L**2 / 4.0)                                            # (3.28)
    I = I2 - I1                                                                # (3.26)
    I1_D = 0.5 * mD * r**2                                                     # (3.59)
    I2_D = 0.25 * mD * r**2 + mD * L**2 / 12.0
    I_D = I2_D - I1_D
    I1_W1 = 0.5 * m1 * R**2                                                    # (3.62)
    I2_W1 = 0.25 * m1 * R**2
    I_W1 = I2_W1 - I1_W1
    I1_W2 = 0.5 * m2 * R**2                                                    # (3.63)
    I2_W2 = 0.25 * m2 * R**2
    I_W2 = I2_W2 - I1_W2
    m = mD + m1 + m2                                                           # (3.30)
    return {"I1": I1, "I2": I2, "I": I,
            "I1_D": I1_D, "I2_D": I2_D, "I_D": I_D,
            "I1_W1": I1_W1, "I2_W1": I2_W1, "I_W1": I_W1,
            "I1_W2": I1_W2, "I2_W2": I2_W2, "I_W2": I_W2,
            "m": m}


# -- kinematics -------------------------------------------------------------------

def rotation(euler):
    """FR^D of (3.8), as printed: [i_F; j_F; k_F] = FR^D [i_D; j_D; k_D] (3.7)."""
    sa, ca, sb, cb, sg, cg = _sc(euler)
    return np.array([
        [ca * cb, ca * sb * sg - sa * cg, ca * sb * cg + sa * sg],
        [sa * cb, sa * sb * sg + ca * cg, sa * sb * cg - ca * sg],
        [-sb, cb * sg, cb * cg],
    ])


def rotation_product(euler):
    """The product of the three elementary matrices of (3.6), TRANSPOSED.

    (3.6) prints [i_D; j_D; k_D] = Rx(gamma) Ry(beta) Rz(alpha) [i_F; j_F; k_F]
    (each factor exactly as printed).  That product maps F unit vectors to D unit
    vectors, so by (3.7) FR^D = (Rx Ry Rz)^T; this function returns that transpose,
    which is directly comparable with rotation() (3.8).
    """
    sa, ca, sb, cb, sg, cg = _sc(euler)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cg, sg], [0.0, -sg, cg]])
    Ry = np.array([[cb, 0.0, -sb], [0.0, 1.0, 0.0], [sb, 0.0, cb]])
    Rz = np.array([[ca, sa, 0.0], [-sa, ca, 0.0], [0.0, 0.0, 1.0]])
    return (Rx @ Ry @ Rz).T


def euler_from_rotation(Rm):
    """(alpha, beta, gamma) from a rotation matrix of the form (3.9), per (3.10).

    beta = atan2(-r31, sqrt(r11^2 + r21^2)); alpha = atan2(r21/cb, r11/cb);
    gamma = atan2(r32/cb, r33/cb), cb = cos(beta).  Not valid at cos(beta) = 0.
    """
    Rm = np.asarray(Rm, dtype=float)
    r11, r21, r31 = Rm[0, 0], Rm[1, 0], Rm[2, 0]
    r32, r33 = Rm[2, 1], Rm[2, 2]
    beta = np.arctan2(-r31, np.sqrt(r11**2 + r21**2))
    cb = np.cos(beta)
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.arctan2(r21 / cb, r11 / cb)
        gamma = np.arctan2(r32 / cb, r33 / cb)
    return float(alpha), float(beta), float(gamma)


def omega_from_euler_rates(euler, euler_rates):
    """(u1, u2, u3) of (3.14) (= (3.12)/(3.43)) from (alpha_dot, beta_dot, gamma_dot)."""
    sa, ca, sb, cb, sg, cg = _sc(euler)
    ad, bd, gd = (float(x) for x in euler_rates)
    u1 = -ad * sb + gd
    u2 = ad * cb * sg + bd * cg
    u3 = ad * cb * cg - bd * sg
    return np.array([u1, u2, u3])


def euler_rates(euler, u123):
    """(alpha_dot, beta_dot, gamma_dot) of (3.44) from (u1, u2, u3)."""
    sa, ca, sb, cb, sg, cg = _sc(euler)
    u1, u2, u3 = (float(x) for x in np.asarray(u123, dtype=float).reshape(-1)[:3])
    with np.errstate(divide="ignore", invalid="ignore"):
        ad = (sg * u2 + cg * u3) / cb
        bd = cg * u2 - sg * u3
        gd = u1 + (sg * u2 + cg * u3) * sb / cb
    return np.array([ad, bd, gd])


def jacobian_Jv(euler):
    """J_v of (3.21), as printed: xdot = J_v u (3.19), u = (u1..u6) (3.20).

    Rows 1-3: columns 4-6 hold (FR^D)^T (printed entries); rows 4-6: [I 0].
    """
    sa, ca, sb, cb, sg, cg = _sc(euler)
    J = np.zeros((6, 6))
    J[0, 3:] = [ca * cb, sa * cb, -sb]
    J[1, 3:] = [ca * sb * sg - sa * cg, sa * sb * sg + ca * cg, cb * sg]
    J[2, 3:] = [ca * sb * cg + sa * sg, sa * sb * cg - ca * sg, cb * cg]
    J[3, 0] = 1.0
    J[4, 1] = 1.0
    J[5, 2] = 1.0
    return J


def wheel_frame(euler):
    """(3.77): rows i_W1, j_W1, k_W1 in F components ((3.75), (3.76))."""
    sa, ca, sb, cb, sg, cg = _sc(euler)
    return np.array([[ca * cb, sa * cb, -sb], [-sa, ca, 0.0], [ca * sb, sa * sb, cb]])


def wheel_frame_in_D(euler):
    """(3.78): rows i_W1, j_W1, k_W1 in D components."""
    sa, ca, sb, cb, sg, cg = _sc(euler)
    return np.array([[1.0, 0.0, 0.0], [0.0, cg, -sg], [0.0, sg, cg]])


# -- rigid dumbbell ----------------------------------------------------------------

def rigid_udot(params, euler, u6, F, M):
    """du1..du6 solving the printed (3.37)-(3.42) (wheels fixed to the axle).

    I1 du1 - M1 = 0 (3.37); I2 du2 - I u1 u3 - M2 = 0 (3.38);
    I2 du3 + I u1 u2 - M3 = 0 (3.39); m du4 - F1 = 0 (3.40);
    m du5 - F2 = 0 (3.41); m du6 - F3 + m g = 0 (3.42).
    I1, I2, I of (3.26)-(3.28), m of (3.30).  euler is unused (not in the print).
    """
    u = _vec(u6, 6, "u6")
    F = _vec(F, 3, "F")
    M = _vec(M, 3, "M")
    k = inertias(params)
    I1, I2, I, m, g = k["I1"], k["I2"], k["I"], k["m"], params["g"]
    u1, u2, u3 = u[0], u[1], u[2]
    return np.array([
        M[0] / I1,                                   # (3.37)
        (I * u1 * u3 + M[1]) / I2,                   # (3.38)
        (M[2] - I * u1 * u2) / I2,                   # (3.39)
        F[0] / m,                                    # (3.40)
        F[1] / m,                                    # (3.41)
        (F[2] - m * g) / m,                          # (3.42)
    ])


# -- free wheels -------------------------------------------------------------------

def free_udot(params, euler, u8, F, M):
    """du1..du8 solving the printed (3.67)-(3.74) (wheels free, no contact).

    I_1^D du1 - M1 = 0 (3.67);
    I_2 du2 - (I^D + (m_w1 + m_w2) L^2/4) u1 u3 - I^W1 u7 u3 - I^W2 u8 u3 - M2 = 0 (3.68);
    I_2 du3 + (I^D + (m_w1 + m_w2) L^2/4) u1 u2 + I^W1 u7 u2 + I^W2 u8 u2 - M3 = 0 (3.69);
    m du4 - F1 = 0 (3.70); m du5 - F2 = 0 (3.71); m du6 - F3 + m g = 0 (3.72);
    I_1^W1 du7 = 0 (3.73); I_1^W2 du8 = 0 (3.74).
    I_2 = (3.28), I^D = (3.59), I^W = I_2^W - I_1^W (3.62)/(3.63), m = (3.30).
    euler is unused (not in the print).
    """
    u = _vec(u8, 8, "u8")
    F = _vec(F, 3, "F")
    M = _vec(M, 3, "M")
    k = inertias(params)
    L, g = params["L"], params["g"]
    mw = params["m_w1"] + params["m_w2"]
    u1, u2, u3, u7, u8_ = u[0], u[1], u[2], u[6], u[7]
    Ieff = k["I_D"] + mw * L**2 / 4.0
    I2, m = k["I2"], k["m"]
    du = np.zeros(8)
    du[0] = M[0] / k["I1_D"]                                                        # (3.67)
    du[1] = (Ieff * u1 * u3 + k["I_W1"] * u7 * u3 + k["I_W2"] * u8_ * u3 + M[1]) / I2   # (3.68)
    du[2] = (M[2] - Ieff * u1 * u2 - k["I_W1"] * u7 * u2 - k["I_W2"] * u8_ * u2) / I2   # (3.69)
    du[3] = F[0] / m                                                                # (3.70)
    du[4] = F[1] / m                                                                # (3.71)
    du[5] = (F[2] - m * g) / m                                                      # (3.72)
    du[6] = 0.0                                                                     # (3.73)
    du[7] = 0.0                                                                     # (3.74)
    return du


def wheel_inertia_torque_free(params, u8, du8, wheel):
    """D-components of T^W1 (3.60) or T^W2 (3.61) (free wheels).

    T^W1 = -I_1^W1 du7 i_D - (I_2^W1 du2 - I^W1 u7 u3) j_D - (I_2^W1 du3 + I^W1 u7 u2) k_D,
    T^W2 the same with u8, du8 and the W2 inertias; I^W = I_2^W - I_1^W (3.62)/(3.63).
    """
    u = _vec(u8, 8, "u8")
    du = _vec(du8, 8, "du8")
    w = _wheel(wheel)
    k = inertias(params)
    I1w, I2w, Iw = k[f"I1_W{w}"], k[f"I2_W{w}"], k[f"I_W{w}"]
    us, dus = (u[6], du[6]) if w == 1 else (u[7], du[7])
    return np.array([
        -I1w * dus,
        -(I2w * du[1] - Iw * us * u[2]),
        -(I2w * du[2] + Iw * us * u[1]),
    ])


def wheel_inertia_torque_contact(params, u8, du8, wheel):
    """D-components of T^W1 (3.86) or T^W2 (3.87) (contact case), as printed.

    T^W1 = -I_1^W1 du7 i_D - (I_2^W1 du2 + I_1^W1 u3 u7) j_D - (I_2^W1 du3 - I_1^W1 u2 u7) k_D,
    T^W2 the same with u8, du8 and the W2 inertias (3.62)/(3.63).
    """
    u = _vec(u8, 8, "u8")
    du = _vec(du8, 8, "du8")
    w = _wheel(wheel)
    k = inertias(params)
    I1w, I2w = k[f"I1_W{w}"], k[f"I2_W{w}"]
    us, dus = (u[6], du[6]) if w == 1 else (u[7], du[7])
    return np.array([
        -I1w * dus,
        -(I2w * du[1] + I1w * u[2] * us),
        -(I2w * du[2] - I1w * u[1] * us),
    ])


def wheel_angular_acceleration_free(u8, du8, wheel):
    """D-components of alpha^W1 (3.48) = (du7, du2, du3) or alpha^W2 (3.49) = (du8, du2, du3)."""
    _vec(u8, 8, "u8")
    du = _vec(du8, 8, "du8")
    w = _wheel(wheel)
    return np.array([du[6] if w == 1 else du[7], du[1], du[2]])


def wheel_angular_acceleration_contact(u8, du8, wheel):
    """D-components of alpha^W1 (3.81) or alpha^W2 (3.84) (contact case), as printed.

    (3.81): (du1, du2 + u3 u1, du3 - u2 u1)   -- u1, du1 as printed (from (3.79));
    (3.84): (du8, du2 + u3 u8, du3 - u2 u8).
    """
    u = _vec(u8, 8, "u8")
    du = _vec(du8, 8, "du8")
    w = _wheel(wheel)
    if w == 1:
        return np.array([du[0], du[1] + u[2] * u[0], du[2] - u[1] * u[0]])   # (3.81)
    return np.array([du[7], du[1] + u[2] * u[7], du[2] - u[1] * u[7]])       # (3.84)


def wheel_centre_velocity(params, euler, u8, wheel):
    """D-components of V^{W1*} (3.51) or V^{W2*} (3.52), as printed."""
    u = _vec(u8, 8, "u8")
    w = _wheel(wheel)
    sa, ca, sb, cb, sg, cg = _sc(euler)
    L = params["L"]
    u2, u3, u4, u5, u6 = u[1], u[2], u[3], u[4], u[5]
    sgn = 1.0 if w == 1 else -1.0        # (3.51): +0.5 L u3, -0.5 L u2; (3.52): the opposite
    return np.array([
        u4 * ca * cb + u5 * sa * cb - u6 * sb,
        (u4 * (ca * sb * sg - sa * cg) + u5 * (sa * sb * sg + ca * cg) + u6 * cb * sg
         + sgn * 0.5 * L * u3),
        (u4 * (ca * sb * cg + sa * sg) + u5 * (sa * sb * cg - ca * sg) + u6 * cb * cg
         - sgn * 0.5 * L * u2),
    ])


def wheel_centre_acceleration(params, euler, u8, du8, wheel):
    """D-components of a^{W1*} (3.53) or a^{W2*} (3.54), as printed (last lines)."""
    u = _vec(u8, 8, "u8")
    du = _vec(du8, 8, "du8")
    w = _wheel(wheel)
    sa, ca, sb, cb, sg, cg = _sc(euler)
    L = params["L"]
    u1, u2, u3 = u[0], u[1], u[2]
    du2, du3, du4, du5, du6 = du[1], du[2], du[3], du[4], du[5]
    sgn = 1.0 if w == 1 else -1.0        # (3.54) flips the sign of every 0.5 L term
    return np.array([
        du4 * ca * cb + du5 * sa * cb - du6 * sb - sgn * 0.5 * L * (u2**2 + u3**2),
        (du4 * (ca * sb * sg - sa * cg) + du5 * (sa * sb * sg + ca * cg) + du6 * cb * sg
         + sgn * 0.5 * L * (du3 + u1 * u2)),
        (du4 * (ca * sb * cg + sa * sg) + du5 * (sa * sb * cg - ca * sg) + du6 * cb * cg
         - sgn * 0.5 * L * (du2 - u1 * u3)),
    ])


def contact_point_velocity(params, euler, u8, wheel):
    """D-components of V at the contact point of W1 (3.82) or W2 (3.85), as printed.

    V^W - R((c_gamma u2 - s_gamma u3) i_D - u c_gamma j_D + u s_gamma k_D), with
    u = u7 for W1 and u8 for W2, and V^W the wheel-centre velocity (3.51)/(3.52).
    """
    u = _vec(u8, 8, "u8")
    w = _wheel(wheel)
    sa, ca, sb, cb, sg, cg = _sc(euler)
    R = params["R"]
    us = u[6] if w == 1 else u[7]
    Vw = wheel_centre_velocity(params, euler, u, w)
    return Vw - R * np.array([cg * u[1] - sg * u[2], -us * cg, us * sg])


# -- contact -------------------------------------------------------------------

def wheel_contact_force(params, euler, Fr, wheel):
    """D-components of F^W1 (3.89) or F^W2 (3.91), printed D-frame form (with weight)."""
    Fr = _vec(Fr, 6, "Fr")
    w = _wheel(wheel)
    sa, ca, sb, cb, sg, cg = _sc(euler)
    g = params["g"]
    mw = params["m_w1"] if w == 1 else params["m_w2"]
    f1, f2, f3 = (Fr[0], Fr[1], Fr[2]) if w == 1 else (Fr[3], Fr[4], Fr[5])
    return np.array([
        f1 + mw * g * sb,
        f2 * cg + f3 * sg - mw * g * cb * sg,
        -f2 * sg + f3 * cg - mw * g * cb * cg,
    ])


def wheel_contact_moment(params, euler, Fr, wheel, form="final"):
    """D-components of M^W1 (3.90) or M^W2 (3.92).

    (3.90): R(F_r2 i_W1 - F_r1 j_W1) = R(F_r2 i_D - F_r1 c_gamma j_D + F_r1 s_gamma k_D)
    (both forms agree).  (3.92): form="final" (default) is the printed last form
    R(F_r5 i_D - F_r4 c_gamma j_D + F_r4 s_gamma k_D); form="middle" is the printed
    middle form R(F_r4 i_w1 - F_r5 j_w1) resolved in D with (3.78).  They disagree.
    """
    Fr = _vec(Fr, 6, "Fr")
    w = _wheel(wheel)
    sa, ca, sb, cb, sg, cg = _sc(euler)
    R = params["R"]
    if w == 1:
        return R * np.array([Fr[1], -Fr[0] * cg, Fr[0] * sg])
    if form == "final":
        return R * np.array([Fr[4], -Fr[3] * cg, Fr[3] * sg])
    if form == "middle":
        W = wheel_frame_in_D(euler)            # rows i_W1, j_W1 in D components
        return R * (Fr[3] * W[0] - Fr[4] * W[1])
    raise ValueError("form must be 'final' or 'middle'")


def contact_residuals(params, euler, u8, du8, F, M, Fr):
    """Left-hand sides of the printed (3.95)-(3.102) (contact with the surface).

    Index 0..7 = (3.95), (3.96), (3.97), (3.98), (3.99), (3.100), (3.101), (3.102).
    I_2 = (3.103) (= (3.28)), I^D and I_1^D = (3.59), I_1^w1, I_1^w2 = (3.62)/(3.63),
    m = (3.30).  Every term and sign as printed.
    """
    u = _vec(u8, 8, "u8")
    du = _vec(du8, 8, "du8")
    F = _vec(F, 3, "F")
    M = _vec(M, 3, "M")
    Fr = _vec(Fr, 6, "Fr")
    sa, ca, sb, cb, sg, cg = _sc(euler)
    k = inertias(params)
    L, R, g = params["L"], params["R"], params["g"]
    mw = params["m_w1"] + params["m_w2"]
    I2, m = k["I2"], k["m"]                      # I2: (3.103), identical to (3.28)
    Ieff = k["I_D"] + mw * L**2 / 4.0
    I1w1, I1w2 = k["I1_W1"], k["I1_W2"]
    u1, u2, u3, u7, u8_ = u[0], u[1], u[2], u[6], u[7]
    Fr1, Fr2, Fr3, Fr4, Fr5, Fr6 = Fr
    e = np.zeros(8)
    e[0] = k["I1_D"] * du[0] - M[0]                                                  # (3.95)
    e[1] = (I2 * du[1] - Ieff * u1 * u3 + I1w1 * u7 * u3 + I1w2 * u8_ * u3 - M[1]
            + L / 2.0 * ((-Fr2 + Fr5) * sg + (Fr3 - Fr6) * cg - mw * g * cb * cg)
            + (Fr1 + Fr4) * R * cg)                                                  # (3.96)
    e[2] = (I2 * du[2] + Ieff * u1 * u2 - I1w1 * u7 * u2 - I1w2 * u8_ * u2 - M[2]
            - L / 2.0 * ((Fr2 - Fr5) * cg + (Fr3 - Fr6) * sg - mw * g * cb * sg)
            - (Fr1 + Fr4) * R * sg)                                                  # (3.97)
    e[3] = (m * du[3] - F[0] - (Fr1 + Fr4) * ca * cb + (Fr2 + Fr5) * sa
            - (Fr3 + Fr6) * ca * sb)                                                 # (3.98)
    e[4] = (m * du[4] - F[1] - (Fr1 + Fr4) * sa * cb - (Fr2 + Fr5) * ca
            - (Fr3 + Fr6) * sa * sb)                                                 # (3.99)
    e[5] = m * du[5] - F[2] + (Fr1 + Fr4) * sb - (Fr3 + Fr6) * cb + m * g            # (3.100)
    e[6] = I1w1 * du[6] - Fr2 * R                                                    # (3.101)
    e[7] = I1w2 * du[7] - Fr5 * R                                                    # (3.102)
    return e


# -- rolling without slip ---------------------------------------------------------

def rolling_speeds(params, euler, u1, u7, u8):
    """Full u = (u1..u8) with u2, u3 from (3.108) and u4, u5, u6 from (3.111).

    u2 = (R/L)(u7 - u8) s_gamma, u3 = (R/L)(u7 - u8) c_gamma;
    u4 = (R/2)(u7 + u8) s_alpha, u5 = -(R/2)(u7 + u8) c_alpha, u6 = 0.
    """
    sa, ca, sb, cb, sg, cg = _sc(euler)
    R, L = params["R"], params["L"]
    u1, u7, u8 = float(u1), float(u7), float(u8)
    return np.array([
        u1,
        R / L * (u7 - u8) * sg,                      # (3.108)
        R / L * (u7 - u8) * cg,
        R / 2.0 * (u7 + u8) * sa,                    # (3.111)
        -R / 2.0 * (u7 + u8) * ca,
        0.0,
        u7,
        u8,
    ])


def rolling_speed_derivatives(params, euler, u8, du7, du8):
    """(du2, du3, du4, du5, du6) of the printed (3.109) and (3.112).

    Uses u1, u7, u8 of the 8-vector u8 (its u2..u6 are not used: the print has
    already substituted (3.108) and (3.44)).
    """
    u = _vec(u8, 8, "u8")
    sa, ca, sb, cb, sg, cg = _sc(euler)
    R, L = params["R"], params["L"]
    u1, u7, u8_ = u[0], u[6], u[7]
    du7, du8 = float(du7), float(du8)
    d, s = u7 - u8_, du7 - du8
    with np.errstate(divide="ignore", invalid="ignore"):
        du2 = R / L * (s * sg + d * u1 * cg + d**2 * R * sb * cg / (L * cb))          # (3.109)
        du3 = R / L * (s * cg - d * u1 * sg - d**2 * R * sb * sg / (L * cb))
        du4 = R / 2.0 * ((du7 + du8) * sa + (u7**2 - u8_**2) * R * ca / (L * cb))    # (3.112)
        du5 = -R / 2.0 * ((du7 + du8) * ca - (u7**2 - u8_**2) * R * sa / (L * cb))
    du6 = 0.0
    return np.array([du2, du3, du4, du5, du6])


def rolling_udot(params, euler, u8, F, M):
    """(du1, du7, du8) of the printed (3.113), with c1..c6 as printed.

    I_1^D du1 = M1;
    c6 du7 =  (c1 s_gamma + c2 c_gamma)(I_1^W1 + 2 c5) + (I_1^W1 + 2 c4) c3;
    c6 du8 = -(c1 s_gamma + c2 c_gamma)(I_1^W2 + 2 c5) + (I_1^W2 + 2 c4) c3;
    c1 = -(I^D + (m_w1 + m_w2) L^2/4) u1 u3 + I_1^W1 u7 u3 + I_1^W2 u8 u3 - M2,
    c2 =  (I^D + (m_w1 + m_w2) L^2/4) u1 u2 - I_1^W1 u7 u2 - I_1^W2 u8 u2 - M3,
    c3 = (-F2 c_alpha + F1 s_alpha) R / 2,  c4 = -I_2 R^2 / L^2,  c5 = m R^2 / 4,
    c6 = I_1^W1 I_1^W2 + (I_1^W1 + I_1^W2)(c4 + c5) + 2 c4 c5.
    I_1^D, I^D (3.59); I_1^W (3.62)/(3.63); I_2 (3.103); m (3.30).  u2, u3 are
    taken from the given u8 vector (the print does not substitute (3.108) here).
    NOTES["(3.113)"] records that this is not the solution of the printed
    (3.95)-(3.102) with (3.109)/(3.112).
    """
    u = _vec(u8, 8, "u8")
    F = _vec(F, 3, "F")
    M = _vec(M, 3, "M")
    sa, ca, sb, cb, sg, cg = _sc(euler)
    k = inertias(params)
    L, R = params["L"], params["R"]
    mw = params["m_w1"] + params["m_w2"]
    I1w1, I1w2 = k["I1_W1"], k["I1_W2"]
    Ieff = k["I_D"] + mw * L**2 / 4.0
    u1, u2, u3, u7, u8_ = u[0], u[1], u[2], u[6], u[7]
    c1 = -Ieff * u1 * u3 + I1w1 * u7 * u3 + I1w2 * u8_ * u3 - M[1]
    c2 = Ieff * u1 * u2 - I1w1 * u7 * u2 - I1w2 * u8_ * u2 - M[2]
    c3 = (-F[1] * ca + F[0] * sa) * R / 2.0
    c4 = -k["I2"] * R**2 / L**2
    c5 = k["m"] * R**2 / 4.0
    c6 = I1w1 * I1w2 + (I1w1 + I1w2) * (c4 + c5) + 2.0 * c4 * c5
    S = c1 * sg + c2 * cg
    du1 = M[0] / k["I1_D"]
    du7 = (S * (I1w1 + 2.0 * c5) + (I1w1 + 2.0 * c4) * c3) / c6
    du8 = (-S * (I1w2 + 2.0 * c5) + (I1w2 + 2.0 * c4) * c3) / c6
    return np.array([du1, du7, du8])
