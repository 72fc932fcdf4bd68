/*
 * Numeric recursive Newton-Euler (RNEA) for serial revolute robots, standard DH.
 *
 * A plain, hand-written reference for benchmarking the generated closed-form dynamics
 * (codegen/bench/report.py): it shares no code with the symbolic derivation.  SI units:
 * m, rad, kg, kg m^2, N, N m, s.  Arrays are flat and row-major; no globals, no
 * allocation, re-entrant.
 *
 * Conventions (as derivations/dh_robot.py and tests/reference_robot.py):
 *   T_{i-1,i} = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i), no joint offsets;
 *   com and inertia of link i in frame i (inertia about the centre of mass);
 *   armature[i] (reflected rotor inertia) adds armature[i] qdd[i] to tau[i];
 *   F_r = [force; moment] the flange exerts on its environment, in flange axes, moment
 *   about the flange origin, so that tau = H qdd + C qd + g + f + J_r^T F_r (3.5);
 *   friction f_i = B+ max(qd,0) + B- min(qd,0) + Tc+ max(t,0) - Tc- min(t,0),
 *   t = tanh(qd / v_s).
 */
#ifndef HAPGEN_RNEA_H
#define HAPGEN_RNEA_H

#ifdef __cplusplus
extern "C" {
#endif

#define RNEA_MAX_JOINTS 8

typedef struct {
    int n;                                   /* number of joints, <= RNEA_MAX_JOINTS */
    double a[RNEA_MAX_JOINTS];               /* m, DH length */
    double d[RNEA_MAX_JOINTS];               /* m, DH offset */
    double alpha[RNEA_MAX_JOINTS];           /* rad, DH twist */
    double mass[RNEA_MAX_JOINTS];            /* kg */
    double com[RNEA_MAX_JOINTS][3];          /* m, centre of mass in frame i */
    double inertia[RNEA_MAX_JOINTS][9];      /* kg m^2, about the COM, frame-i axes */
    double armature[RNEA_MAX_JOINTS];        /* kg m^2, joint side */
    double B_pos[RNEA_MAX_JOINTS], B_neg[RNEA_MAX_JOINTS];    /* N m s/rad, viscous */
    double Tc_pos[RNEA_MAX_JOINTS], Tc_neg[RNEA_MAX_JOINTS];  /* N m, Coulomb */
    double gravity[3];                       /* m/s^2, base frame, e.g. {0, 0, -9.81} */
    double v_s;                              /* rad/s, width of the tanh Coulomb step */
} rnea_robot;

/* Newton-Euler torques (N m) for q (rad), qd (rad/s), qdd (rad/s^2), F_r (N, N m; may be
 * NULL for none); gravity included when with_gravity != 0.  No friction. */
void rnea(const rnea_robot *r, const double *q, const double *qd, const double *qdd,
          const double *F_r, int with_gravity, double *tau);

/* Joint friction f(qd) (N m). */
void rnea_friction(const rnea_robot *r, const double *qd, double *f);

/* tau = H qdd + C qd + g + f + J_r^T F_r (N m): rnea with gravity, plus friction. */
void rnea_inverse_dynamics(const rnea_robot *r, const double *q, const double *qd,
                           const double *qdd, const double *F_r, double *tau);

/* g(q) (N m) = rnea(q, 0, 0). */
void rnea_gravity(const rnea_robot *r, const double *q, double *g);

/* C(q, qd) qd (N m) = rnea(q, qd, 0) without gravity. */
void rnea_coriolis_vector(const rnea_robot *r, const double *q, const double *qd, double *c);

/* H(q) (kg m^2, n x n row-major): column j = rnea(q, 0, e_j) without gravity; the
 * kinematics are computed once for the n recursions. */
void rnea_inertia(const rnea_robot *r, const double *q, double *H);

/* qdd (rad/s^2) = H^-1 (tau - C qd - g - f - J_r^T F_r) by Cholesky; returns 0, or 1 if H
 * is not positive definite (qdd then not written). */
int rnea_forward_dynamics(const rnea_robot *r, const double *q, const double *qd,
                          const double *tau, const double *F_r, double *qdd);

/* Which function rnea_bench times. */
enum { RNEA_INVERSE_DYNAMICS = 0, RNEA_INERTIA = 1, RNEA_GRAVITY = 2,
       RNEA_CORIOLIS_VECTOR = 3, RNEA_FORWARD_DYNAMICS = 4 };

/* Time `which` on the input x = [q (n), qd (n), qdd or tau (n), F_r (6)]: `batches`
 * batches of `reps` calls each after one untimed batch (through a volatile function
 * pointer, so nothing is hoisted); writes ns per call of each batch into ns[batches].  Returns -1 for an
 * unknown `which`, else 0. */
int rnea_bench(const rnea_robot *r, int which, const double *x, int reps, int batches,
               double *ns);

#ifdef __cplusplus
}
#endif
#endif
