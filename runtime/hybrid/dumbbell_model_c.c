/* Our generated C (generated/dumbbell) as the hybrid module's table of functions
 * (dbh_model, see dumbbell_hybrid.h): each entry drops the context pointer and calls the
 * generated function. */
#include "dumbbell_hybrid.h"

#include <stddef.h>

#define OUR_MODE(m)                                                                          \
    static int our_##m##_speeds(void *ctx, const dumbbell_params *p, const double *rot,      \
                                const double *v, double *u)                                  \
    {                                                                                        \
        (void)ctx;                                                                           \
        return dumbbell_##m##_speeds(p, rot, v, u);                                          \
    }                                                                                        \
    static int our_##m##_project(void *ctx, const dumbbell_params *p, const double *rot,     \
                                 const double *u, double *v, double *u_plus)                 \
    {                                                                                        \
        (void)ctx;                                                                           \
        return dumbbell_##m##_project(p, rot, u, v, u_plus);                                 \
    }                                                                                        \
    static int our_##m##_accel(void *ctx, const dumbbell_params *p, const double *rot,       \
                               const double *v, const double *f, const double *mo,           \
                               double *vd)                                                   \
    {                                                                                        \
        (void)ctx;                                                                           \
        return dumbbell_##m##_accel(p, rot, v, f, mo, vd);                                   \
    }
#define OUR_FREE_MODE(m)                                                                     \
    OUR_MODE(m)                                                                              \
    static int our_##m##_rhs(void *ctx, const dumbbell_params *p, const double *rot,         \
                             const double *v, const double *f, const double *mo, double *vd, \
                             double *ud)                                                     \
    {                                                                                        \
        (void)ctx;                                                                           \
        return dumbbell_##m##_rhs(p, rot, v, f, mo, vd, ud);                                 \
    }
#define OUR_CONTACT_MODE(m)                                                                  \
    OUR_MODE(m)                                                                              \
    static int our_##m##_rhs(void *ctx, const dumbbell_params *p, const double *rot,         \
                             const double *v, const double *f, const double *mo, double *vd, \
                             double *ud, double *cf)                                         \
    {                                                                                        \
        (void)ctx;                                                                           \
        return dumbbell_##m##_rhs(p, rot, v, f, mo, vd, ud, cf);                             \
    }
OUR_FREE_MODE(free)
OUR_FREE_MODE(rigid)
OUR_FREE_MODE(locked)
OUR_CONTACT_MODE(sliding_w1)
OUR_CONTACT_MODE(sliding_w2)
OUR_CONTACT_MODE(sliding_both)
OUR_CONTACT_MODE(rolling_w1)
OUR_CONTACT_MODE(rolling_w2)
OUR_CONTACT_MODE(rolling_both)

static int our_sliding_w1_constraints(void *ctx, const dumbbell_params *p, const double *rot,
                                      const double *pos, const double *u, double *gap,
                                      double *A, double *res)
{
    (void)ctx;
    return dumbbell_sliding_w1_constraints(p, rot, pos, u, gap, A, res);
}
static int our_sliding_w2_constraints(void *ctx, const dumbbell_params *p, const double *rot,
                                      const double *pos, const double *u, double *gap,
                                      double *A, double *res)
{
    (void)ctx;
    return dumbbell_sliding_w2_constraints(p, rot, pos, u, gap, A, res);
}
static int our_energy(void *ctx, const dumbbell_params *p, const double *rot, const double *pos,
                      const double *u, double *T, double *V)
{
    (void)ctx;
    return dumbbell_energy(p, rot, pos, u, T, V);
}
static int our_contact_heights(void *ctx, const dumbbell_params *p, const double *rot,
                               const double *pos, double *h)
{
    (void)ctx;
    return dumbbell_contact_heights(p, rot, pos, h);
}
static int our_rotation_quaternion(void *ctx, const dumbbell_params *p, const double *quat,
                                   double *rot)
{
    (void)ctx;
    return dumbbell_rotation_quaternion(p, quat, rot);
}
static int our_quaternion_rates(void *ctx, const dumbbell_params *p, const double *quat,
                                const double *omega, double *quat_dot)
{
    (void)ctx;
    return dumbbell_quaternion_rates(p, quat, omega, quat_dot);
}

#define OUR_ENTRIES(m) our_##m##_speeds, our_##m##_project, our_##m##_accel, our_##m##_rhs
static const dbh_model OURS = {
    NULL,
    OUR_ENTRIES(free), OUR_ENTRIES(rigid), OUR_ENTRIES(locked),
    OUR_ENTRIES(sliding_w1), OUR_ENTRIES(sliding_w2), OUR_ENTRIES(sliding_both),
    OUR_ENTRIES(rolling_w1), OUR_ENTRIES(rolling_w2), OUR_ENTRIES(rolling_both),
    our_sliding_w1_constraints, our_sliding_w2_constraints, our_energy, our_contact_heights,
    our_rotation_quaternion, our_quaternion_rates,
};

const dbh_model *dbh_our_model(void) { return &OURS; }

