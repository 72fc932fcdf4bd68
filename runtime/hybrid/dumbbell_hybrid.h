/* The dumbbell as a hybrid system: free flight, contacts with the plane z = z_s, and
 * the switches between them (thesis 3.2 and 7.1), built on the generated functions of
 * generated/dumbbell (one set per constraint mode).
 *
 * State: position of the axle centre, a unit quaternion (no Euler singularity), the wheel
 * angles relative to the axle, and all eight generalized speeds u; plus the set of wheels
 * on the plane.  A step integrates the independent speeds of the current mode (RK4) and
 * then handles the events:
 *
 *  - impact: a wheel that is off the plane and would pass through it.  The time of contact
 *    is located by bisection (to gap_tol), the speeds are mapped by the mode's impact law
 *    (perfectly plastic, sticking on a rolling surface: the kinetic-energy-minimising
 *    projection, which never adds energy), and the step goes on in the new mode;
 *  - release: a wheel whose normal contact force would have to pull (< 0) leaves the
 *    plane; the speeds are unchanged (they satisfy fewer constraints);
 *  - the wheels keep their spins u7, u8 in free flight, so a new contact picks them up.
 *
 * Drift: after every step the touching wheels are put back on the plane (a minimum-norm
 * correction of the pose) and the speeds projected onto the mode's constraints.
 *
 * Pure C99: the caller owns every struct, nothing is allocated, no globals; re-entrant.
 * Every function returns DBH_OK (0) or a status: 1-99 are the generated model's own
 * (DUMBBELL_*), 100+ the ones below; on any error the state is left at its last valid
 * value, so a simulation stops safely instead of producing NaN.
 */
#ifndef HAPGEN_DUMBBELL_HYBRID_H
#define HAPGEN_DUMBBELL_HYBRID_H

#include "dumbbell.h"

#ifdef __cplusplus
extern "C" {
#endif

enum { DBH_WHEELS_FREE = 0, DBH_WHEELS_RIGID = 1, DBH_WHEELS_LOCKED = 2 };
enum { DBH_SURFACE_NONE = 0, DBH_SURFACE_FRICTIONLESS = 1, DBH_SURFACE_ROLLING = 2 };
/* One-step methods for the mode's ODE (all explicit, one force sample per step):
 * Euler (1st order), semi-implicit Euler (speeds first, then the pose from the new speeds;
 * symplectic for a separable system), explicit midpoint (2nd order) and classical RK4. */
enum { DBH_RK4 = 0, DBH_EULER = 1, DBH_SEMI_IMPLICIT_EULER = 2, DBH_MIDPOINT = 3 };

/* Mode indices (the generated function sets). */
enum {
    DBH_MODE_FREE = 0, DBH_MODE_RIGID, DBH_MODE_LOCKED,
    DBH_MODE_SLIDING_W1, DBH_MODE_SLIDING_W2, DBH_MODE_SLIDING_BOTH,
    DBH_MODE_ROLLING_W1, DBH_MODE_ROLLING_W2, DBH_MODE_ROLLING_BOTH, DBH_N_MODES
};

#define DBH_OK 0
#define DBH_BAD_CONFIG 101        /* a configuration field is out of range (see dbh_check_config) */
#define DBH_BAD_INPUT 102         /* force, moment or step is NaN/Inf, or the step is not > 0 */
#define DBH_EVENT_LIMIT 103       /* more events in one step than max_events */
#define DBH_PROJECTION_FAILED 104 /* the touching wheels could not be put back on the plane */
#define DBH_BAD_STATE 105         /* the state is not finite or its quaternion is zero */

/* The dumbbell functions the module calls: the generated C's arguments (dumbbell.h) after
 * a context pointer, ctx, which is the table's own (a backend's work arrays, its loaded
 * Functions); every entry has the generated C's contract: a status (0 or a DUMBBELL_*
 * code) and nothing written unless 0.  A table lets another implementation of the same
 * functions (CasADi's generated C, CasADi Functions: runtime/servo/backends_dumbbell.cpp)
 * run the hybrid system; dbh_our_model() is the generated C itself.  One table per thread
 * unless its ctx is re-entrant. */
#define DBH_MODE_FUNCTIONS(m, nv)                                                            \
    int (*m##_speeds)(void *ctx, const dumbbell_params *p, const double rot[9],              \
                      const double v[nv], double u[8]);                                      \
    int (*m##_project)(void *ctx, const dumbbell_params *p, const double rot[9],             \
                       const double u[8], double v[nv], double u_plus[8]);                   \
    int (*m##_accel)(void *ctx, const dumbbell_params *p, const double rot[9],               \
                     const double v[nv], const double force[3], const double moment[3],      \
                     double v_dot[nv]);
#define DBH_FREE_MODE_FUNCTIONS(m, nv)                                                       \
    DBH_MODE_FUNCTIONS(m, nv)                                                                \
    int (*m##_rhs)(void *ctx, const dumbbell_params *p, const double rot[9],                 \
                   const double v[nv], const double force[3], const double moment[3],        \
                   double v_dot[nv], double u_dot[8]);
#define DBH_CONTACT_MODE_FUNCTIONS(m, nv)                                                    \
    DBH_MODE_FUNCTIONS(m, nv)                                                                \
    int (*m##_rhs)(void *ctx, const dumbbell_params *p, const double rot[9],                 \
                   const double v[nv], const double force[3], const double moment[3],        \
                   double v_dot[nv], double u_dot[8], double contact_force[6]);
typedef struct dbh_model {
    void *ctx;
    DBH_FREE_MODE_FUNCTIONS(free, 8)
    DBH_FREE_MODE_FUNCTIONS(rigid, 6)
    DBH_FREE_MODE_FUNCTIONS(locked, 6)
    DBH_CONTACT_MODE_FUNCTIONS(sliding_w1, 7)
    DBH_CONTACT_MODE_FUNCTIONS(sliding_w2, 7)
    DBH_CONTACT_MODE_FUNCTIONS(sliding_both, 6)
    DBH_CONTACT_MODE_FUNCTIONS(rolling_w1, 5)
    DBH_CONTACT_MODE_FUNCTIONS(rolling_w2, 5)
    DBH_CONTACT_MODE_FUNCTIONS(rolling_both, 3)
    int (*sliding_w1_constraints)(void *ctx, const dumbbell_params *p, const double rot[9],
                                  const double pos[3], const double u[8], double gap[1],
                                  double A[8], double residual[1]);
    int (*sliding_w2_constraints)(void *ctx, const dumbbell_params *p, const double rot[9],
                                  const double pos[3], const double u[8], double gap[1],
                                  double A[8], double residual[1]);
    int (*energy)(void *ctx, const dumbbell_params *p, const double rot[9],
                  const double pos[3], const double u[8], double T[1], double V[1]);
    int (*contact_heights)(void *ctx, const dumbbell_params *p, const double rot[9],
                           const double pos[3], double h[2]);
    int (*rotation_quaternion)(void *ctx, const dumbbell_params *p, const double quat[4],
                               double rot[9]);
    int (*quaternion_rates)(void *ctx, const dumbbell_params *p, const double quat[4],
                            const double omega[3], double quat_dot[4]);
} dbh_model;
#undef DBH_MODE_FUNCTIONS
#undef DBH_FREE_MODE_FUNCTIONS
#undef DBH_CONTACT_MODE_FUNCTIONS

/* The generated C (dumbbell.h) as a table; ctx unused. */
const dbh_model *dbh_our_model(void);

typedef struct {
    dumbbell_params model;  /* masses, sizes, gravity, plane height (generated struct) */
    int wheels;             /* DBH_WHEELS_*: free (all contact modes), rigid or locked */
    int surface;            /* DBH_SURFACE_*: none, frictionless (sliding) or rolling */
    double gap_tol;         /* [m] impact localisation tolerance, > 0 */
    int max_events;         /* impacts allowed in one step, >= 1 */
    double release_force;   /* [N] a wheel leaves the plane when its normal force is below
                               -release_force (>= 0; a small value stops round-off at zero
                               load from releasing a resting wheel) */
    int correct_drift;      /* 1: after each step, put touching wheels back on the plane and
                               project the speeds (default); 0: measure the raw drift */
    int bilateral;          /* 1: the contact set never changes (no impacts, no releases):
                               the current mode as a model of its own; default 0 */
    int integrator;         /* DBH_RK4 (default), DBH_EULER, DBH_SEMI_IMPLICIT_EULER or
                               DBH_MIDPOINT */
    const dbh_model *backend; /* the functions called; NULL (default): our generated C.
                               Last, so that the fields before it keep their offsets
                               (mirrored in runtime/dumbbell_hybrid.py) */
} dbh_config;

typedef struct {
    double pos[3];   /* [m] axle centre D* in F */
    double quat[4];  /* [1] unit quaternion (w, x, y, z) of ^F R^D */
    double phi[2];   /* [rad] wheel angles relative to the axle */
    double u[8];     /* [rad/s, m/s] generalized speeds (see dumbbell.h) */
    int contacts;    /* bit 0: W1 on the plane, bit 1: W2 */
    double t;        /* [s] time */
} dbh_state;

typedef struct {
    int mode;                 /* mode at the end of the step */
    int impacts;              /* impacts in the step */
    int releases;             /* releases in the step */
    double impact_loss;       /* [J] kinetic energy taken by impacts in the step */
    double projection_loss;   /* [J] kinetic energy change of the drift projection */
    double contact_force[6];  /* [N] plane's force on W1 (0-2) and W2 (3-5), F, end of step */
    double gap[2];            /* [m] heights of the wheels' lowest points, end of step */
} dbh_info;

void dbh_config_default(dbh_config *cfg);
/* DBH_OK, or DBH_BAD_CONFIG with *field set to the name of the offending field. */
int dbh_check_config(const dbh_config *cfg, const char **field);
const char *dbh_status_message(int status);
const char *dbh_mode_name(int mode);
const char *dbh_integrator_name(int integrator);
/* DBH_RK4 etc. for "rk4", "euler", "semi_implicit_euler", "midpoint"; -1 otherwise. */
int dbh_integrator(const char *name);
int dbh_mode_dof(int mode);
/* The mode of a contact set (bits as dbh_state.contacts) under cfg, or -1. */
int dbh_mode(const dbh_config *cfg, int contacts);

/* ^F R^D of the state's quaternion. */
int dbh_rotation(const dbh_config *cfg, const dbh_state *s, double rot[9]);
/* Kinetic and potential energy [J]. */
int dbh_energy(const dbh_config *cfg, const dbh_state *s, double *T, double *V);

/* Make a state consistent: wheels within gap_tol of the plane (or below it) become
 * contacts, the speeds are mapped by the impact law, pulling contacts are released. */
int dbh_settle(const dbh_config *cfg, dbh_state *s, dbh_info *info);

/* Advance by h [s] under a constant force [N, F components, at D*] and moment [N m, D
 * components, on the axle]. */
int dbh_step(const dbh_config *cfg, dbh_state *s, const double force[3],
             const double moment[3], double h, dbh_info *info);

#ifdef __cplusplus
}
#endif

#endif /* HAPGEN_DUMBBELL_HYBRID_H */
