/*
 * Numeric recursive Newton-Euler for serial revolute robots (standard DH); see rnea.h.
 *
 * Outward recursion in base coordinates: angular velocity and acceleration of each link
 * and the linear acceleration of each joint-axis point, gravity entering as a base
 * acceleration -g.  Inward recursion: force and moment (about the joint-axis point)
 * exerted on link i by link i-1; tau_i is the moment's projection on joint axis i.
 * Link inertias are applied in link axes (R^T w, then R (I w_l)).  SI units throughout.
 */
#define _POSIX_C_SOURCE 199309L
#include "rnea.h"

#include <math.h>
#include <stddef.h>
#include <time.h>

#define N RNEA_MAX_JOINTS

/* Kinematics at q: joint axes z_i and points o_i (frame i-1; o_n = flange origin), the
 * rotation of link frame i, and the centre of mass of link i, all in base coordinates. */
typedef struct {
    double z[N][3], o[N + 1][3], R[N][9], pc[N][3];
} kinematics;

static void cross(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static void mat_vec(const double *m, const double *x, double *y)   /* y = M x */
{
    for (int i = 0; i < 3; ++i) y[i] = m[3 * i] * x[0] + m[3 * i + 1] * x[1] + m[3 * i + 2] * x[2];
}

static void mat_t_vec(const double *m, const double *x, double *y)  /* y = M^T x */
{
    for (int i = 0; i < 3; ++i) y[i] = m[i] * x[0] + m[3 + i] * x[1] + m[6 + i] * x[2];
}

static void forward_kinematics(const rnea_robot *r, const double *q, kinematics *k)
{
    double R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, p[3] = {0, 0, 0};
    for (int i = 0; i < r->n; ++i) {
        for (int j = 0; j < 3; ++j) { k->z[i][j] = R[3 * j + 2]; k->o[i][j] = p[j]; }
        const double ct = cos(q[i]), st = sin(q[i]);
        const double ca = cos(r->alpha[i]), sa = sin(r->alpha[i]);
        const double A[9] = {ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca};
        const double pl[3] = {r->a[i] * ct, r->a[i] * st, r->d[i]};
        double dp[3], Rn[9];
        mat_vec(R, pl, dp);
        for (int j = 0; j < 3; ++j) p[j] += dp[j];
        for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b)
                Rn[3 * a + b] = R[3 * a] * A[b] + R[3 * a + 1] * A[3 + b] + R[3 * a + 2] * A[6 + b];
        for (int j = 0; j < 9; ++j) R[j] = k->R[i][j] = Rn[j];
        mat_vec(R, r->com[i], k->pc[i]);
        for (int j = 0; j < 3; ++j) k->pc[i][j] += p[j];
    }
    for (int j = 0; j < 3; ++j) k->o[r->n][j] = p[j];
}

static void recursion(const rnea_robot *r, const kinematics *k, const double *qd,
                      const double *qdd, const double *F_r, int with_gravity, double *tau)
{
    const int n = r->n;
    double w[3] = {0, 0, 0}, dw[3] = {0, 0, 0}, ao[3];
    double W[N][3], DW[N][3], AC[N][3];
    for (int j = 0; j < 3; ++j) ao[j] = with_gravity ? -r->gravity[j] : 0.0;
    for (int i = 0; i < n; ++i) {            /* outward */
        double wz[3], t[3], u[3], uu[3], rc[3], rn[3];
        for (int j = 0; j < 3; ++j) wz[j] = k->z[i][j] * qd[i];
        cross(w, wz, t);                     /* w of link i-1 x z_i qd_i */
        for (int j = 0; j < 3; ++j) {
            dw[j] += k->z[i][j] * qdd[i] + t[j];
            w[j] += wz[j];
            rc[j] = k->pc[i][j] - k->o[i][j];
            rn[j] = k->o[i + 1][j] - k->o[i][j];
        }
        /* o_i is on axis i: the same acceleration for links i-1 and i */
        cross(dw, rc, t); cross(w, rc, u); cross(w, u, uu);
        for (int j = 0; j < 3; ++j) AC[i][j] = ao[j] + t[j] + uu[j];
        cross(dw, rn, t); cross(w, rn, u); cross(w, u, uu);
        for (int j = 0; j < 3; ++j) {
            ao[j] += t[j] + uu[j];
            W[i][j] = w[j];
            DW[i][j] = dw[j];
        }
    }
    double f[3] = {0, 0, 0}, nm[3] = {0, 0, 0};
    if (F_r) { mat_vec(k->R[n - 1], F_r, f); mat_vec(k->R[n - 1], F_r + 3, nm); }
    for (int i = n - 1; i >= 0; --i) {       /* inward */
        double wl[3], dwl[3], Iw[3], Idw[3], g[3], Nl[3], Nb[3], F[3], rc[3], rn[3], a[3], b[3];
        mat_t_vec(k->R[i], W[i], wl);
        mat_t_vec(k->R[i], DW[i], dwl);
        mat_vec(r->inertia[i], wl, Iw);
        mat_vec(r->inertia[i], dwl, Idw);
        cross(wl, Iw, g);
        for (int j = 0; j < 3; ++j) Nl[j] = Idw[j] + g[j];
        mat_vec(k->R[i], Nl, Nb);
        for (int j = 0; j < 3; ++j) {
            F[j] = r->mass[i] * AC[i][j];
            rc[j] = k->pc[i][j] - k->o[i][j];
            rn[j] = k->o[i + 1][j] - k->o[i][j];
        }
        cross(rc, F, a);
        cross(rn, f, b);
        for (int j = 0; j < 3; ++j) { nm[j] += Nb[j] + a[j] + b[j]; f[j] += F[j]; }
        tau[i] = nm[0] * k->z[i][0] + nm[1] * k->z[i][1] + nm[2] * k->z[i][2]
                 + r->armature[i] * qdd[i];
    }
}

void rnea(const rnea_robot *r, const double *q, const double *qd, const double *qdd,
          const double *F_r, int with_gravity, double *tau)
{
    kinematics k;
    forward_kinematics(r, q, &k);
    recursion(r, &k, qd, qdd, F_r, with_gravity, tau);
}

void rnea_friction(const rnea_robot *r, const double *qd, double *f)
{
    for (int i = 0; i < r->n; ++i) {
        const double t = tanh(qd[i] / r->v_s);
        f[i] = r->B_pos[i] * fmax(qd[i], 0.0) + r->B_neg[i] * fmin(qd[i], 0.0)
               + r->Tc_pos[i] * fmax(t, 0.0) - r->Tc_neg[i] * fmin(t, 0.0);
    }
}

void rnea_inverse_dynamics(const rnea_robot *r, const double *q, const double *qd,
                           const double *qdd, const double *F_r, double *tau)
{
    double f[N];
    rnea(r, q, qd, qdd, F_r, 1, tau);
    rnea_friction(r, qd, f);
    for (int i = 0; i < r->n; ++i) tau[i] += f[i];
}

void rnea_gravity(const rnea_robot *r, const double *q, double *g)
{
    const double zero[N] = {0};
    rnea(r, q, zero, zero, NULL, 1, g);
}

void rnea_coriolis_vector(const rnea_robot *r, const double *q, const double *qd, double *c)
{
    const double zero[N] = {0};
    rnea(r, q, qd, zero, NULL, 0, c);
}

static void inertia_from(const rnea_robot *r, const kinematics *k, double *H)
{
    const int n = r->n;
    const double zero[N] = {0};
    for (int j = 0; j < n; ++j) {
        double e[N] = {0}, col[N];
        e[j] = 1.0;
        recursion(r, k, zero, e, NULL, 0, col);
        for (int i = 0; i < n; ++i) H[i * n + j] = col[i];
    }
}

void rnea_inertia(const rnea_robot *r, const double *q, double *H)
{
    kinematics k;
    forward_kinematics(r, q, &k);
    inertia_from(r, &k, H);
}

int rnea_forward_dynamics(const rnea_robot *r, const double *q, const double *qd,
                          const double *tau, const double *F_r, double *qdd)
{
    const int n = r->n;
    const double zero[N] = {0};
    double H[N * N], b[N], f[N], y[N];
    kinematics k;
    forward_kinematics(r, q, &k);
    recursion(r, &k, qd, zero, F_r, 1, b);            /* C qd + g + J_r^T F_r */
    rnea_friction(r, qd, f);
    inertia_from(r, &k, H);
    for (int j = 0; j < n; ++j) {                      /* H = L L^T, L in the lower triangle */
        double s = H[j * n + j];
        for (int m = 0; m < j; ++m) s -= H[j * n + m] * H[j * n + m];
        if (!(s > 0.0)) return 1;
        const double ljj = sqrt(s);
        H[j * n + j] = ljj;
        for (int i = j + 1; i < n; ++i) {
            double t = H[i * n + j];
            for (int m = 0; m < j; ++m) t -= H[i * n + m] * H[j * n + m];
            H[i * n + j] = t / ljj;
        }
    }
    for (int i = 0; i < n; ++i) {                      /* L y = tau - b - f */
        double t = tau[i] - b[i] - f[i];
        for (int m = 0; m < i; ++m) t -= H[i * n + m] * y[m];
        y[i] = t / H[i * n + i];
    }
    for (int i = n - 1; i >= 0; --i) {                 /* L^T qdd = y */
        double t = y[i];
        for (int m = i + 1; m < n; ++m) t -= H[m * n + i] * qdd[m];
        qdd[i] = t / H[i * n + i];
    }
    return 0;
}

/* -- benchmark ---------------------------------------------------------------------- */

typedef void (*bench_fn)(const rnea_robot *, const double *, double *);

static void b_id(const rnea_robot *r, const double *x, double *o)
{ rnea_inverse_dynamics(r, x, x + r->n, x + 2 * r->n, x + 3 * r->n, o); }
static void b_h(const rnea_robot *r, const double *x, double *o) { rnea_inertia(r, x, o); }
static void b_g(const rnea_robot *r, const double *x, double *o) { rnea_gravity(r, x, o); }
static void b_c(const rnea_robot *r, const double *x, double *o)
{ rnea_coriolis_vector(r, x, x + r->n, o); }
static void b_fd(const rnea_robot *r, const double *x, double *o)
{ rnea_forward_dynamics(r, x, x + r->n, x + 2 * r->n, x + 3 * r->n, o); }

static double now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}

int rnea_bench(const rnea_robot *r, int which, const double *x, int reps, int batches,
               double *ns)
{
    static const bench_fn table[] = {b_id, b_h, b_g, b_c, b_fd};
    if (which < 0 || which > 4) return -1;
    bench_fn volatile fn = table[which];   /* volatile: no inlining, nothing hoisted */
    double out[N * N];
    volatile double sink = 0.0;
    for (int k = 0; k < reps; ++k) {       /* warm-up batch, not timed */
        fn(r, x, out);
        sink += out[0];
    }
    for (int b = 0; b < batches; ++b) {
        const double t0 = now_ns();
        for (int k = 0; k < reps; ++k) {
            fn(r, x, out);
            sink += out[0];
        }
        ns[b] = (now_ns() - t0) / reps;
    }
    (void)sink;
    return 0;
}
