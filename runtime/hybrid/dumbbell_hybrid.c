/* The dumbbell as a hybrid system; see dumbbell_hybrid.h. */
#include "dumbbell_hybrid.h"

#include <math.h>
#include <string.h>

#define MAX_DOF 8
#define STATE_MAX (3 + 4 + 2 + MAX_DOF)

/* -- the model's functions: the table's, or our generated C's (dumbbell_model_c.c) ----- */

static const dbh_model *fns(const dbh_config *cfg)
{
    return cfg->backend ? cfg->backend : dbh_our_model();
}

typedef struct {
    const char *name;
    int dof;
    int contacts;  /* bit mask of touching wheels */
} mode_entry;

static const mode_entry MODES[DBH_N_MODES] = {
    {"free", 8, 0}, {"rigid", 6, 0}, {"locked", 6, 0},
    {"sliding_w1", 7, 1}, {"sliding_w2", 7, 2}, {"sliding_both", 6, 3},
    {"rolling_w1", 5, 1}, {"rolling_w2", 5, 2}, {"rolling_both", 3, 3},
};

#define EACH_MODE(X)                                                                         \
    X(FREE, free) X(RIGID, rigid) X(LOCKED, locked) X(SLIDING_W1, sliding_w1)                \
    X(SLIDING_W2, sliding_w2) X(SLIDING_BOTH, sliding_both) X(ROLLING_W1, rolling_w1)        \
    X(ROLLING_W2, rolling_w2) X(ROLLING_BOTH, rolling_both)

/* The independent speeds v of mode m -> all eight u. */
static int mode_speeds(const dbh_config *cfg, const mode_entry *m, const double *rot,
                       const double *v, double *u)
{
    const dbh_model *f = fns(cfg);
    switch (m - MODES) {
#define SPEEDS(M, n) case DBH_MODE_##M: return f->n##_speeds(f->ctx, &cfg->model, rot, v, u);
    EACH_MODE(SPEEDS)
#undef SPEEDS
    }
    return DBH_BAD_STATE;
}

/* The mode's projection of u (impact law / drift removal): its speeds v and u_plus. */
static int mode_project(const dbh_config *cfg, const mode_entry *m, const double *rot,
                        const double *u, double *v, double *u_plus)
{
    const dbh_model *f = fns(cfg);
    switch (m - MODES) {
#define PROJECT(M, n)                                                                        \
    case DBH_MODE_##M: return f->n##_project(f->ctx, &cfg->model, rot, u, v, u_plus);
    EACH_MODE(PROJECT)
#undef PROJECT
    }
    return DBH_BAD_STATE;
}

/* The mode's dv/dt alone (an integrator stage needs no more). */
static int mode_accel(const dbh_config *cfg, const mode_entry *m, const double *rot,
                      const double *v, const double *force, const double *moment, double *vd)
{
    const dbh_model *f = fns(cfg);
    switch (m - MODES) {
#define ACCEL(M, n)                                                                          \
    case DBH_MODE_##M: return f->n##_accel(f->ctx, &cfg->model, rot, v, force, moment, vd);
    EACH_MODE(ACCEL)
#undef ACCEL
    }
    return DBH_BAD_STATE;
}

/* The mode's right-hand side; the contact-free modes have no contact force: all zero. */
static int mode_rhs(const dbh_config *cfg, const mode_entry *m, const double *rot,
                    const double *v, const double *force, const double *moment, double *vd,
                    double *ud, double *cf)
{
    const dbh_model *f = fns(cfg);
    const dumbbell_params *p = &cfg->model;
    int i;
    switch (m - MODES) {
#define FREE_RHS(M, n)                                                                       \
    case DBH_MODE_##M:                                                                       \
        for (i = 0; i < 6; i++) cf[i] = 0.0;                                                 \
        return f->n##_rhs(f->ctx, p, rot, v, force, moment, vd, ud);
#define CONTACT_RHS(M, n)                                                                    \
    case DBH_MODE_##M: return f->n##_rhs(f->ctx, p, rot, v, force, moment, vd, ud, cf);
    FREE_RHS(FREE, free) FREE_RHS(RIGID, rigid) FREE_RHS(LOCKED, locked)
    CONTACT_RHS(SLIDING_W1, sliding_w1) CONTACT_RHS(SLIDING_W2, sliding_w2)
    CONTACT_RHS(SLIDING_BOTH, sliding_both) CONTACT_RHS(ROLLING_W1, rolling_w1)
    CONTACT_RHS(ROLLING_W2, rolling_w2) CONTACT_RHS(ROLLING_BOTH, rolling_both)
#undef FREE_RHS
#undef CONTACT_RHS
    }
    return DBH_BAD_STATE;
}

void dbh_config_default(dbh_config *cfg)
{
    const dumbbell_params def = DUMBBELL_PARAMS_DEFAULT;
    cfg->model = def;
    cfg->wheels = DBH_WHEELS_FREE;
    cfg->surface = DBH_SURFACE_ROLLING;
    cfg->gap_tol = 1e-9;
    cfg->max_events = 8;
    cfg->release_force = 1e-9;
    cfg->correct_drift = 1;
    cfg->bilateral = 0;
    cfg->integrator = DBH_RK4;
    cfg->backend = NULL;
}

int dbh_check_config(const dbh_config *cfg, const char **field)
{
    const char *bad = NULL;
    if (cfg->wheels < DBH_WHEELS_FREE || cfg->wheels > DBH_WHEELS_LOCKED)
        bad = "wheels (0 free, 1 rigid, 2 locked)";
    else if (cfg->surface < DBH_SURFACE_NONE || cfg->surface > DBH_SURFACE_ROLLING)
        bad = "surface (0 none, 1 frictionless, 2 rolling)";
    else if (cfg->wheels != DBH_WHEELS_FREE && cfg->surface != DBH_SURFACE_NONE)
        bad = "surface (must be 0, none, unless wheels is 0, free: the contact modes are "
              "derived for free wheels)";
    else if (!(cfg->gap_tol > 0.0) || !isfinite(cfg->gap_tol))
        bad = "gap_tol (m, finite and > 0)";
    else if (cfg->max_events < 1)
        bad = "max_events (>= 1)";
    else if (!(cfg->release_force >= 0.0) || !isfinite(cfg->release_force))
        bad = "release_force (N, finite and >= 0)";
    else if (cfg->integrator < DBH_RK4 || cfg->integrator > DBH_MIDPOINT)
        bad = "integrator (0 rk4, 1 euler, 2 semi_implicit_euler, 3 midpoint)";
    if (field) *field = bad;
    return bad ? DBH_BAD_CONFIG : DBH_OK;
}

const char *dbh_status_message(int status)
{
    switch (status) {
    case DBH_OK: return "ok";
    case DBH_BAD_CONFIG: return "a configuration field is out of range";
    case DBH_BAD_INPUT: return "force, moment or step is not finite, or the step is not > 0";
    case DBH_EVENT_LIMIT: return "more impacts and releases in one step than max_events";
    case DBH_PROJECTION_FAILED: return "the touching wheels could not be put back on the plane";
    case DBH_BAD_STATE: return "the state is not finite or its quaternion is zero";
    default: return status > 0 && status < 100 ? dumbbell_status_message(status)
                                               : "unknown status";
    }
}

const char *dbh_mode_name(int mode)
{
    return mode >= 0 && mode < DBH_N_MODES ? MODES[mode].name : "invalid";
}

static const char *const INTEGRATORS[] = {"rk4", "euler", "semi_implicit_euler", "midpoint"};

const char *dbh_integrator_name(int integrator)
{
    return integrator >= DBH_RK4 && integrator <= DBH_MIDPOINT ? INTEGRATORS[integrator]
                                                               : "invalid";
}

int dbh_integrator(const char *name)
{
    int i;
    for (i = DBH_RK4; i <= DBH_MIDPOINT; i++)
        if (name && strcmp(name, INTEGRATORS[i]) == 0) return i;
    return -1;
}

int dbh_mode_dof(int mode) { return mode >= 0 && mode < DBH_N_MODES ? MODES[mode].dof : -1; }

int dbh_mode(const dbh_config *cfg, int contacts)
{
    static const int sliding[4] = {DBH_MODE_FREE, DBH_MODE_SLIDING_W1, DBH_MODE_SLIDING_W2,
                                   DBH_MODE_SLIDING_BOTH};
    static const int rolling[4] = {DBH_MODE_FREE, DBH_MODE_ROLLING_W1, DBH_MODE_ROLLING_W2,
                                   DBH_MODE_ROLLING_BOTH};
    if (contacts < 0 || contacts > 3) return -1;
    if (cfg->wheels == DBH_WHEELS_RIGID) return contacts ? -1 : DBH_MODE_RIGID;
    if (cfg->wheels == DBH_WHEELS_LOCKED) return contacts ? -1 : DBH_MODE_LOCKED;
    if (cfg->surface == DBH_SURFACE_NONE) return contacts ? -1 : DBH_MODE_FREE;
    return cfg->surface == DBH_SURFACE_ROLLING ? rolling[contacts] : sliding[contacts];
}

static int all_finite(const double *x, int n)
{
    int i;
    for (i = 0; i < n; i++)
        if (!isfinite(x[i])) return 0;
    return 1;
}

static int state_ok(const dbh_state *s)
{
    double n2 = s->quat[0] * s->quat[0] + s->quat[1] * s->quat[1] + s->quat[2] * s->quat[2] +
                s->quat[3] * s->quat[3];
    return all_finite(s->pos, 3) && all_finite(s->quat, 4) && all_finite(s->phi, 2) &&
           all_finite(s->u, 8) && n2 > 0.0 && isfinite(s->t);
}

static void normalise(double q[4])
{
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    int i;
    for (i = 0; i < 4; i++) q[i] /= n;
}

int dbh_rotation(const dbh_config *cfg, const dbh_state *s, double rot[9])
{
    const dbh_model *f = fns(cfg);
    return f->rotation_quaternion(f->ctx, &cfg->model, s->quat, rot);
}

int dbh_energy(const dbh_config *cfg, const dbh_state *s, double *T, double *V)
{
    double rot[9];
    int st = dbh_rotation(cfg, s, rot);
    const dbh_model *f = fns(cfg);
    return st ? st : f->energy(f->ctx, &cfg->model, rot, s->pos, s->u, T, V);
}

/* -- one mode: derivative and RK4 ------------------------------------------------------- */

/* y = [pos(3), quat(4), phi(2), v(dof)] */
static int derivative(const dbh_config *cfg, const mode_entry *m, const double *y,
                      const double *force, const double *moment, double *dy)
{
    double rot[9], u[8];
    const double *v = y + 9;
    const dbh_model *f = fns(cfg);
    int i, st = f->rotation_quaternion(f->ctx, &cfg->model, y + 3, rot);
    if (!st) st = mode_speeds(cfg, m, rot, v, u);
    if (!st) st = mode_accel(cfg, m, rot, v, force, moment, dy + 9);
    if (!st) st = f->quaternion_rates(f->ctx, &cfg->model, y + 3, u, dy + 3);
    if (st) return st;
    for (i = 0; i < 3; i++) dy[i] = u[3 + i];
    dy[7] = u[6] - u[0];   /* wheel angles relative to the axle */
    dy[8] = u[7] - u[0];
    return DBH_OK;
}

/* One step of the configured method; y = [pos, quat, phi, v] as in derivative(). */
static int integrate(const dbh_config *cfg, const mode_entry *m, double *y,
                     const double *force, const double *moment, double h)
{
    double k[4][STATE_MAX], tmp[STATE_MAX];
    const double c[4] = {0.0, 0.5, 0.5, 1.0};
    int n = 9 + m->dof, i, j, st;
    switch (cfg->integrator) {
    case DBH_EULER:
        st = derivative(cfg, m, y, force, moment, k[0]);
        if (st) return st;
        for (i = 0; i < n; i++) y[i] += h * k[0][i];
        break;
    case DBH_SEMI_IMPLICIT_EULER:
        /* speeds first; then the pose moves with the rates of the new speeds */
        st = derivative(cfg, m, y, force, moment, k[0]);
        if (st) return st;
        memcpy(tmp, y, (size_t)n * sizeof(double));
        for (i = 9; i < n; i++) tmp[i] += h * k[0][i];
        st = derivative(cfg, m, tmp, force, moment, k[1]);
        if (st) return st;
        for (i = 0; i < 9; i++) tmp[i] += h * k[1][i];
        memcpy(y, tmp, (size_t)n * sizeof(double));
        break;
    case DBH_MIDPOINT:
        st = derivative(cfg, m, y, force, moment, k[0]);
        if (st) return st;
        for (i = 0; i < n; i++) tmp[i] = y[i] + 0.5 * h * k[0][i];
        st = derivative(cfg, m, tmp, force, moment, k[1]);
        if (st) return st;
        for (i = 0; i < n; i++) y[i] += h * k[1][i];
        break;
    default:
        for (j = 0; j < 4; j++) {
            for (i = 0; i < n; i++) tmp[i] = j ? y[i] + c[j] * h * k[j - 1][i] : y[i];
            st = derivative(cfg, m, tmp, force, moment, k[j]);
            if (st) return st;
        }
        for (i = 0; i < n; i++)
            y[i] += h / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
    }
    return all_finite(y, n) ? DBH_OK : DBH_BAD_STATE;
}

/* -- constraints: velocity projection and position correction --------------------------- */

static double kinetic(const dbh_config *cfg, const double *rot, const double *pos,
                      const double *u)
{
    double T = 0.0, V = 0.0;
    const dbh_model *f = fns(cfg);
    f->energy(f->ctx, &cfg->model, rot, pos, u, &T, &V);
    return T;
}

/* u <- the mode's projection of u (impact law / drift removal); v gets the mode speeds;
 * *loss the kinetic energy it takes. */
static int project_speeds(const dbh_config *cfg, const mode_entry *m, dbh_state *s,
                          double *v, double *loss)
{
    double rot[9], u_plus[8], t0, t1;
    int st = dbh_rotation(cfg, s, rot);
    if (st) return st;
    t0 = kinetic(cfg, rot, s->pos, s->u);
    st = mode_project(cfg, m, rot, s->u, v, u_plus);
    if (st) return st;
    t1 = kinetic(cfg, rot, s->pos, u_plus);
    memcpy(s->u, u_plus, sizeof u_plus);
    if (loss) *loss += t0 - t1;
    return DBH_OK;
}

/* The normal row of wheel k's contact (d gap_k / d displacement) and its gap. */
static int normal_row(const dbh_config *cfg, int k, const double *rot, const double *pos,
                      const double *u, double *gap, double row[8])
{
    double res;
    const dbh_model *f = fns(cfg);
    return k == 0
               ? f->sliding_w1_constraints(f->ctx, &cfg->model, rot, pos, u, gap, row, &res)
               : f->sliding_w2_constraints(f->ctx, &cfg->model, rot, pos, u, gap, row, &res);
}

/* Put the touching wheels back on the plane: Gauss-Newton on the gaps over the pose
 * displacement [d theta (D), d pos (F)], minimum norm. */
static int correct_pose(const dbh_config *cfg, dbh_state *s)
{
    int it, i, j, k, nk, wheels[2];
    nk = 0;
    for (k = 0; k < 2; k++)
        if (s->contacts & (1 << k)) wheels[nk++] = k;
    if (!nk) return DBH_OK;
    for (it = 0; it < 6; it++) {
        double rot[9], a[2][8], gap[2], g[2][2], lam[2], d[6], worst = 0.0, dq[4], q[4];
        int st = dbh_rotation(cfg, s, rot);
        for (i = 0; i < nk && !st; i++) st = normal_row(cfg, wheels[i], rot, s->pos, s->u,
                                                          &gap[i], a[i]);
        if (st) return st;
        for (i = 0; i < nk; i++) worst = fmax(worst, fabs(gap[i]));
        if (worst <= 1e-13 * (1.0 + fabs(cfg->model.z_s))) return DBH_OK;
        for (i = 0; i < nk; i++)
            for (j = 0; j < nk; j++) {
                int c;
                g[i][j] = 0.0;
                for (c = 0; c < 6; c++) g[i][j] += a[i][c] * a[j][c];
            }
        if (nk == 1) {
            if (!(g[0][0] > 0.0)) return DBH_PROJECTION_FAILED;
            lam[0] = gap[0] / g[0][0];
        } else {
            double det = g[0][0] * g[1][1] - g[0][1] * g[1][0];
            if (!(fabs(det) > 1e-14 * g[0][0] * g[1][1])) return DBH_PROJECTION_FAILED;
            lam[0] = (g[1][1] * gap[0] - g[0][1] * gap[1]) / det;
            lam[1] = (g[0][0] * gap[1] - g[1][0] * gap[0]) / det;
        }
        for (i = 0; i < 6; i++) {
            d[i] = 0.0;
            for (j = 0; j < nk; j++) d[i] -= a[j][i] * lam[j];
        }
        for (i = 0; i < 3; i++) s->pos[i] += d[3 + i];
        /* quat <- quat (x) (1, d theta / 2): a body-frame rotation by d theta */
        dq[0] = 1.0; dq[1] = 0.5 * d[0]; dq[2] = 0.5 * d[1]; dq[3] = 0.5 * d[2];
        memcpy(q, s->quat, sizeof q);
        s->quat[0] = q[0] * dq[0] - q[1] * dq[1] - q[2] * dq[2] - q[3] * dq[3];
        s->quat[1] = q[0] * dq[1] + q[1] * dq[0] + q[2] * dq[3] - q[3] * dq[2];
        s->quat[2] = q[0] * dq[2] - q[1] * dq[3] + q[2] * dq[0] + q[3] * dq[1];
        s->quat[3] = q[0] * dq[3] + q[1] * dq[2] - q[2] * dq[1] + q[3] * dq[0];
        normalise(s->quat);
    }
    return DBH_PROJECTION_FAILED;
}

/* -- one integration step in a fixed mode ------------------------------------------------ */

static int advance(const dbh_config *cfg, int mode, dbh_state *s, const double *force,
                   const double *moment, double h, double *projection_loss)
{
    const mode_entry *m = &MODES[mode];
    double y[STATE_MAX], rot[9], v[MAX_DOF];
    /* the mode's independent speeds of u (u already admissible: the projection only
       removes drift; with correct_drift = 0 it is still how v is read from u) */
    int st = project_speeds(cfg, m, s, v, projection_loss);
    if (st) return st;
    memcpy(y, s->pos, 3 * sizeof(double));
    memcpy(y + 3, s->quat, 4 * sizeof(double));
    memcpy(y + 7, s->phi, 2 * sizeof(double));
    memcpy(y + 9, v, (size_t)m->dof * sizeof(double));
    st = integrate(cfg, m, y, force, moment, h);
    if (st) return st;
    memcpy(s->pos, y, 3 * sizeof(double));
    memcpy(s->quat, y + 3, 4 * sizeof(double));
    memcpy(s->phi, y + 7, 2 * sizeof(double));
    normalise(s->quat);
    st = dbh_rotation(cfg, s, rot);
    if (!st) st = mode_speeds(cfg, m, rot, y + 9, s->u);
    if (!st && cfg->correct_drift) st = correct_pose(cfg, s);
    if (!st && cfg->correct_drift) st = project_speeds(cfg, m, s, v, projection_loss);
    s->t += h;
    return st;
}

static int heights(const dbh_config *cfg, const dbh_state *s, double h[2])
{
    double rot[9];
    const dbh_model *f = fns(cfg);
    int st = dbh_rotation(cfg, s, rot);
    return st ? st : f->contact_heights(f->ctx, &cfg->model, rot, s->pos, h);
}

/* Bit mask of the wheels off the plane that are below it by more than gap_tol. */
static int penetrating(const dbh_config *cfg, const dbh_state *s, int *status)
{
    double h[2];
    int k, mask = 0;
    *status = heights(cfg, s, h);
    if (*status) return 0;
    for (k = 0; k < 2; k++)
        if (!(s->contacts & (1 << k)) && h[k] < -cfg->gap_tol) mask |= 1 << k;
    return mask;
}

/* Release the wheel whose normal force would pull the most (< -release_force) -- if,
 * without it, that wheel would really leave the plane: its normal acceleration
 * d2(gap)/dt2 = a_n . (du/dt released - du/dt in contact) must be > 0.  With sticking
 * contacts the two tests can disagree (a Painleve-like inconsistency of rigid contact with
 * unbounded friction); the contact is then kept, which is workless, instead of chattering
 * between impact and release. */
static int release_pulling(const dbh_config *cfg, dbh_state *s, const double *force,
                           const double *moment, dbh_info *info, double *cf_kept,
                           int *kept)
{
    int pass;
    for (pass = 0; pass < 2 && s->contacts; pass++) {
        const mode_entry *m = &MODES[dbh_mode(cfg, s->contacts)];
        const mode_entry *mr;
        double rot[9], v[MAX_DOF], vd[MAX_DOF], ud[8], ud_r[8], up[8], cf[6], cf_r[6];
        double gap, row[8], accel = 0.0;
        int st = dbh_rotation(cfg, s, rot), k, worst = -1, i;
        if (!st) st = mode_project(cfg, m, rot, s->u, v, up);
        if (!st) st = mode_rhs(cfg, m, rot, v, force, moment, vd, ud, cf);
        if (st) return st;
        for (k = 0; k < 2; k++)
            if ((s->contacts & (1 << k)) && cf[3 * k + 2] < -cfg->release_force &&
                (worst < 0 || cf[3 * k + 2] < cf[3 * worst + 2]))
                worst = k;
        if (worst < 0) {
            /* the contact forces of the state as it stays (finish_info reports them) */
            if (cf_kept) {
                memcpy(cf_kept, cf, sizeof cf);
                *kept = 1;
            }
            return DBH_OK;
        }
        mr = &MODES[dbh_mode(cfg, s->contacts & ~(1 << worst))];
        st = mode_project(cfg, mr, rot, s->u, v, up);
        if (!st) st = mode_rhs(cfg, mr, rot, v, force, moment, vd, ud_r, cf_r);
        if (!st) st = normal_row(cfg, worst, rot, s->pos, s->u, &gap, row);
        if (st) return st;
        for (i = 0; i < 8; i++) accel += row[i] * (ud_r[i] - ud[i]);
        if (!(accel > 0.0)) return DBH_OK;     /* it would not leave: keep the contact */
        s->contacts &= ~(1 << worst);
        info->releases++;
    }
    return DBH_OK;
}

static int impact(const dbh_config *cfg, dbh_state *s, int new_contacts, dbh_info *info)
{
    double v[MAX_DOF];
    int st;
    s->contacts |= new_contacts;
    st = project_speeds(cfg, &MODES[dbh_mode(cfg, s->contacts)], s, v, &info->impact_loss);
    if (!st) st = correct_pose(cfg, s);
    if (!st) st = project_speeds(cfg, &MODES[dbh_mode(cfg, s->contacts)], s, v,
                                 &info->impact_loss);
    info->impacts++;
    return st;
}

/* The mode and the contact forces of the final state: none without contacts, those
 * release_pulling computed for this very state if it did (cf_known), else evaluated. */
static void finish_info(const dbh_config *cfg, const dbh_state *s, const double *force,
                        const double *moment, const double *cf_known, dbh_info *info)
{
    const mode_entry *m = &MODES[dbh_mode(cfg, s->contacts)];
    double rot[9], v[MAX_DOF], vd[MAX_DOF], ud[8];
    info->mode = dbh_mode(cfg, s->contacts);
    if (!m->contacts)
        memset(info->contact_force, 0, sizeof info->contact_force);
    else if (cf_known)
        memcpy(info->contact_force, cf_known, sizeof info->contact_force);
    else if (dbh_rotation(cfg, s, rot) || mode_project(cfg, m, rot, s->u, v, ud) ||
             mode_rhs(cfg, m, rot, v, force, moment, vd, ud, info->contact_force))
        memset(info->contact_force, 0, sizeof info->contact_force);
    if (heights(cfg, s, info->gap)) info->gap[0] = info->gap[1] = NAN;
}

static void clear_info(dbh_info *info)
{
    memset(info, 0, sizeof *info);
}

int dbh_settle(const dbh_config *cfg, dbh_state *s, dbh_info *info)
{
    const double zero[3] = {0.0, 0.0, 0.0};
    double h[2];
    dbh_state saved = *s;
    int st = dbh_check_config(cfg, NULL), k, touching = 0;
    clear_info(info);
    if (st) return st;
    if (!state_ok(s) || s->contacts < 0 || s->contacts > 3) return DBH_BAD_STATE;
    normalise(s->quat);
    if (cfg->surface != DBH_SURFACE_NONE) {
        st = heights(cfg, s, h);
        if (st) { *s = saved; return st; }
        for (k = 0; k < 2; k++)
            if (h[k] <= cfg->gap_tol) touching |= 1 << k;
    }
    s->contacts = touching;
    st = impact(cfg, s, touching, info);
    info->impacts = touching ? 1 : 0;
    if (!st) st = release_pulling(cfg, s, zero, zero, info, NULL, NULL);
    if (st) { *s = saved; return st; }
    finish_info(cfg, s, zero, zero, NULL, info);
    return DBH_OK;
}

int dbh_step(const dbh_config *cfg, dbh_state *s, const double force[3],
             const double moment[3], double h, dbh_info *info)
{
    dbh_state saved = *s;
    double remaining = h, cf_final[6];
    int st = dbh_check_config(cfg, NULL), events = 0, cf_known = 0;
    clear_info(info);
    if (st) return st;
    if (!all_finite(force, 3) || !all_finite(moment, 3) || !(h > 0.0) || !isfinite(h))
        return DBH_BAD_INPUT;
    if (!state_ok(s) || dbh_mode(cfg, s->contacts) < 0) return DBH_BAD_STATE;

    while (remaining > 0.0) {
        dbh_state start = *s, trial;
        int mode = dbh_mode(cfg, s->contacts), hits;
        double lo = 0.0, hi = remaining, loss = 0.0;
        st = advance(cfg, mode, s, force, moment, remaining, &info->projection_loss);
        if (st) break;
        hits = cfg->surface != DBH_SURFACE_NONE && !cfg->bilateral ? penetrating(cfg, s, &st)
                                                                   : 0;
        if (st) break;
        if (!hits) {
            remaining = 0.0;
            break;
        }
        /* locate the first contact: the earliest time at which a wheel that went through
         * the plane reaches it, to gap_tol, by bisection over the step length */
        while (hi - lo > 1e-12 * h) {
            double mid = 0.5 * (lo + hi), g[2];
            int k, below = 0;
            trial = start;
            st = advance(cfg, mode, &trial, force, moment, mid, &loss);
            if (st) break;
            st = heights(cfg, &trial, g);
            if (st) break;
            /* only the wheels that went through the plane: one just released sits at
               gap ~ 0 and must not be caught again */
            for (k = 0; k < 2; k++)
                if ((hits & (1 << k)) && g[k] < 0.0) below = 1;
            if (below) hi = mid; else lo = mid;
            if (!below) {
                int close = 0;
                for (k = 0; k < 2; k++)
                    if ((hits & (1 << k)) && g[k] < cfg->gap_tol) close = 1;
                if (close) break;
            }
        }
        if (st) break;
        *s = start;
        if (lo > 0.0) {
            st = advance(cfg, mode, s, force, moment, lo, &info->projection_loss);
            if (st) break;
        }
        {   /* every off-plane wheel now within gap_tol of the plane (or below) touches */
            double g[2];
            int k, touching = 0;
            st = heights(cfg, s, g);
            if (st) break;
            for (k = 0; k < 2; k++)
                if (!(s->contacts & (1 << k)) &&
                    (((hits & (1 << k)) && g[k] < cfg->gap_tol) || g[k] < -cfg->gap_tol))
                    touching |= 1 << k;
            if (!touching) touching = hits;   /* bisection hit its floor: take the step's */
            st = impact(cfg, s, touching, info);
            if (!st) st = release_pulling(cfg, s, force, moment, info, NULL, NULL);
            if (st) break;
        }
        remaining -= lo;
        if (++events > cfg->max_events) {
            st = DBH_EVENT_LIMIT;
            break;
        }
    }
    if (!st && !cfg->bilateral)
        st = release_pulling(cfg, s, force, moment, info, cf_final, &cf_known);
    if (st || !state_ok(s)) {
        *s = saved;
        return st ? st : DBH_BAD_STATE;
    }
    s->t = saved.t + h;
    finish_info(cfg, s, force, moment, cf_known ? cf_final : NULL, info);
    return DBH_OK;
}
