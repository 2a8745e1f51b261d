/* Time stepping: see stepper.h. Every function mirrors its namesake in
 * torus_fmu/core/integrator.py; comments name the Python method. */
#include <math.h>
#include <setjmp.h>
#include <string.h>

#include "stepper.h"

/* Dormand & Prince (1980) 5(4) tableau */
#define C_A21 (1.0 / 5.0)
#define C_A31 (3.0 / 40.0)
#define C_A32 (9.0 / 40.0)
#define C_A41 (44.0 / 45.0)
#define C_A42 (-56.0 / 15.0)
#define C_A43 (32.0 / 9.0)
#define C_A51 (19372.0 / 6561.0)
#define C_A52 (-25360.0 / 2187.0)
#define C_A53 (64448.0 / 6561.0)
#define C_A54 (-212.0 / 729.0)
#define C_A61 (9017.0 / 3168.0)
#define C_A62 (-355.0 / 33.0)
#define C_A63 (46732.0 / 5247.0)
#define C_A64 (49.0 / 176.0)
#define C_A65 (-5103.0 / 18656.0)
#define C_B1 (35.0 / 384.0)
#define C_B3 (500.0 / 1113.0)
#define C_B4 (125.0 / 192.0)
#define C_B5 (-2187.0 / 6784.0)
#define C_B6 (11.0 / 84.0)
#define C_E1 (-71.0 / 57600.0)
#define C_E3 (71.0 / 16695.0)
#define C_E4 (-71.0 / 1920.0)
#define C_E5 (17253.0 / 339200.0)
#define C_E6 (-22.0 / 525.0)
#define C_E7 (1.0 / 40.0)

/* Shampine's dense output coefficients (rows k1..k7, columns s^1..s^4) */
static const double P[7][4] = {
    {1.0, -8048581381.0 / 2820520608.0, 8663915743.0 / 2820520608.0,
     -12715105075.0 / 11282082432.0},
    {0.0, 0.0, 0.0, 0.0},
    {0.0, 131558114200.0 / 32700410799.0, -68118460800.0 / 10900136933.0,
     87487479700.0 / 32700410799.0},
    {0.0, -1754552775.0 / 470086768.0, 14199869525.0 / 1410260304.0,
     -10690763975.0 / 1880347072.0},
    {0.0, 127303824393.0 / 49829197408.0, -318862633887.0 / 49829197408.0,
     701980252875.0 / 199316789632.0},
    {0.0, -282668133.0 / 205662961.0, 2019193451.0 / 616988883.0,
     -1453857185.0 / 822651844.0},
    {0.0, 40617522.0 / 29380423.0, -110615467.0 / 29380423.0, 69997945.0 / 29380423.0},
};

#define SAFETY 0.9
#define MIN_FACTOR 0.2
#define MAX_FACTOR 5.0
#define LONG_INTERVAL 0.05

typedef struct {
    const Torus *t;
    Stepper *st;
    const Monitor *mon;
    int budgeted;              /* inside stepper_advance: the work budget may longjmp */
    jmp_buf jb;
} Ctx;

static void ctx_init(Ctx *c, const Torus *t, Stepper *st, const Monitor *mon, int budgeted) {
    c->t = t;
    c->st = st;
    c->mon = mon;
    c->budgeted = budgeted;
}

static double ulp(double x) { return nextafter(x, INFINITY) - x; }

/* the run's counters (n_steps, n_rejected, n_evals) add up over every DoStep of a run, of
 * which there is no limit: they saturate at STEPPER_COUNT_MAX instead of overflowing (a
 * long run on a 32-bit long, or a forged state, may bring one there), so every value in
 * [0, STEPPER_COUNT_MAX] is one a run can reach and no increment is undefined */
static void count(long *c, long k) {
    *c = *c > STEPPER_COUNT_MAX - k ? STEPPER_COUNT_MAX : *c + k;
}

/* every right-hand side of the model goes through here: it counts the work of one
 * advance (RollingTorus's counted rhs), event location and rejected steps included */
static void fun(Ctx *c, const double *y, const double *args, double *f) {
    count(&c->st->work, 1);
    if (c->st->work > c->st->budget && c->budgeted) longjmp(c->jb, ST_FAIL_BUDGET);
    torus_rhs(c->t, y, args[0], args[1], f);
}

double stepper_g_fall(const Stepper *st, const double *y) { return st->phi_max - fabs(y[0]); }

double stepper_g_contact(const Torus *t, const double *y, const double *f) {
    return torus_normal_load(t, y[0], y[5], f[5]);
}

/* rolling_torus.slip_margin: the monitor's criterion (same expressions, same order of
 * operations) */
double stepper_slip_margin(const Monitor *mon, double scale, double tang, double fn) {
    double a = scale * mon->mu_road * fn - tang, b = scale * fn - mon->low;
    return b < a ? b : a;  /* Python's min(a, b) */
}

/* RollingTorus g_slip / g_slip_end from |F_tangential| and F_normal */
double stepper_monitor_margin(const Monitor *mon, double tang, double fn) {
    return mon->slipping ? -stepper_slip_margin(mon, mon->keep, tang, fn)
                         : stepper_slip_margin(mon, 1.0, tang, fn);
}

double stepper_g_monitor(const Torus *t, const Monitor *mon, const double *y,
                         const double *f) {
    double fc[3];
    torus_contact_force_of(t, y, f, fc);
    return stepper_monitor_margin(mon, hypot(fc[0], fc[1]), fc[2]);
}

/* event i at (y, f) */
static double g_event(Ctx *c, int i, const double *y, const double *f) {
    if (i == 0) return stepper_g_fall(c->st, y);
    if (i == 1) return stepper_g_contact(c->t, y, f);
    return stepper_g_monitor(c->t, c->mon, y, f);
}

/* every event function at (y, f), as g_event gives them one by one (the contact force
 * once: its normal component is the lift-off function) */
static void g_all(Ctx *c, const double *y, const double *f, double *g) {
    double fc[3];
    g[0] = g_event(c, 0, y, f);
    torus_contact_force_of(c->t, y, f, fc);
    g[1] = fc[2];
    g[2] = stepper_monitor_margin(c->mon, hypot(fc[0], fc[1]), fc[2]);
}

static double rms_scaled(const double *a, const double *sc) {
    double s = 0.0;
    for (int i = 0; i < SN; i++) {
        double v = a[i] / sc[i];
        s += v * v;
    }
    return sqrt(s / SN);
}

/* DormandPrince45._initial_step */
static double initial_step(Ctx *c, Dopri *d) {
    double sc[SN], y1[SN], f1[SN], df[SN];
    for (int i = 0; i < SN; i++) sc[i] = d->atol + d->rtol * fabs(d->y[i]);
    double d0 = rms_scaled(d->y, sc), d1 = rms_scaled(d->f, sc);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    if (d->h_max < h0) h0 = d->h_max;
    for (int i = 0; i < SN; i++) y1[i] = d->y[i] + h0 * d->f[i];
    count(&d->n_evals, 1);
    fun(c, y1, d->args, f1);
    for (int i = 0; i < SN; i++) df[i] = f1[i] - d->f[i];
    double d2 = rms_scaled(df, sc) / h0;
    if (!isfinite(d2)) return h0;
    double dm = d1 > d2 ? d1 : d2, h1;
    if (dm <= 1e-15) h1 = 1e-6 > h0 * 1e-3 ? 1e-6 : h0 * 1e-3;
    else h1 = pow(0.01 / dm, 0.2);
    double h = 100.0 * h0;
    if (h1 < h) h = h1;
    if (d->h_max < h) h = d->h_max;
    return h;
}

/* DormandPrince45.restart (f = NULL: evaluate it) */
static void dp_restart(Ctx *c, Dopri *d, double t, const double *y, const double *args,
                       const double *f) {
    if (args) { d->args[0] = args[0]; d->args[1] = args[1]; }
    d->t = t;
    memmove(d->y, y, sizeof d->y);
    if (f) memmove(d->f, f, sizeof d->f);
    else { count(&d->n_evals, 1); fun(c, d->y, d->args, d->f); }
    d->t_old = d->t;
    memcpy(d->y_old, d->y, sizeof d->y);
    d->h_used = 0.0;
    d->has_K = d->has_Q = 0;
    if (d->h <= 0.0) d->h = initial_step(c, d);
}

static int args_equal(const double *a, const double *b) { return a[0] == b[0] && a[1] == b[1]; }

/* DormandPrince45.set_args */
static void dp_set_args(Ctx *c, Dopri *d, const double *args) {
    if (!args_equal(args, d->args)) {
        d->args[0] = args[0]; d->args[1] = args[1];
        count(&d->n_evals, 1);
        fun(c, d->y, d->args, d->f);
        d->has_K = d->has_Q = 0;
    }
}

/* DormandPrince45.step */
static void dp_step(Ctx *c, Dopri *d, double h_limit) {
    const double *y = d->y, *k1 = d->f, *args = d->args;
    double k2[SN], k3[SN], k4[SN], k5[SN], k6[SN], k7[SN], yn[SN], z[SN];
    double t = d->t;
    double h_prop = d->h < d->h_max ? d->h : d->h_max;
    int truncated = h_limit < 1.05 * h_prop;
    double h = truncated ? h_limit : h_prop;
    const double rtol = d->rtol, atol = d->atol;
    double h_min = 16.0 * ulp(fabs(t) > 1.0 ? fabs(t) : 1.0);
    for (;;) {
        if (h < h_min) longjmp(c->jb, ST_FAIL_UNDERFLOW);
        double a21 = h * C_A21, a31 = h * C_A31, a32 = h * C_A32;
        double a41 = h * C_A41, a42 = h * C_A42, a43 = h * C_A43;
        double a51 = h * C_A51, a52 = h * C_A52, a53 = h * C_A53, a54 = h * C_A54;
        double a61 = h * C_A61, a62 = h * C_A62, a63 = h * C_A63, a64 = h * C_A64,
               a65 = h * C_A65;
        double b1 = h * C_B1, b3 = h * C_B3, b4 = h * C_B4, b5 = h * C_B5, b6 = h * C_B6;
        double e1 = h * C_E1, e3 = h * C_E3, e4 = h * C_E4, e5 = h * C_E5, e6 = h * C_E6,
               e7 = h * C_E7;
        for (int i = 0; i < SN; i++) z[i] = y[i] + a21 * k1[i];
        fun(c, z, args, k2);
        for (int i = 0; i < SN; i++) z[i] = y[i] + a31 * k1[i] + a32 * k2[i];
        fun(c, z, args, k3);
        for (int i = 0; i < SN; i++) z[i] = y[i] + a41 * k1[i] + a42 * k2[i] + a43 * k3[i];
        fun(c, z, args, k4);
        for (int i = 0; i < SN; i++)
            z[i] = y[i] + a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i];
        fun(c, z, args, k5);
        for (int i = 0; i < SN; i++)
            z[i] = y[i] + a61 * k1[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i] + a65 * k5[i];
        fun(c, z, args, k6);
        for (int i = 0; i < SN; i++)
            yn[i] = y[i] + b1 * k1[i] + b3 * k3[i] + b4 * k4[i] + b5 * k5[i] + b6 * k6[i];
        fun(c, yn, args, k7);
        count(&d->n_evals, 6);
        double acc = 0.0;
        for (int i = 0; i < SN; i++) {
            double a = fabs(y[i]), b = fabs(yn[i]);
            double err = (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i]
                          + e7 * k7[i]) / (atol + rtol * (a > b ? a : b));
            acc += err * err;
        }
        double err_norm = sqrt(acc * (1.0 / SN)), factor;
        if (err_norm <= 1.0) {
            if (err_norm == 0.0) factor = MAX_FACTOR;
            else {
                factor = SAFETY * pow(err_norm, -0.2);
                if (factor > MAX_FACTOR) factor = MAX_FACTOR;
            }
            double h_next = h * factor;
            d->h = truncated ? (h_next > h_prop ? h_next : h_prop) : h_next;
            break;
        }
        count(&d->n_rejected, 1);
        if (isnan(err_norm) || isinf(err_norm)) factor = MIN_FACTOR;
        else {
            factor = SAFETY * pow(err_norm, -0.2);
            if (factor < MIN_FACTOR) factor = MIN_FACTOR;
        }
        h *= factor;
        truncated = 0;
        h_prop = h;
    }
    count(&d->n_steps, 1);
    d->t_old = t;
    memcpy(d->y_old, y, sizeof d->y_old);
    d->h_used = h;
    memcpy(d->K[0], k1, sizeof d->K[0]);
    memcpy(d->K[1], k2, sizeof d->K[1]);
    memcpy(d->K[2], k3, sizeof d->K[2]);
    memcpy(d->K[3], k4, sizeof d->K[3]);
    memcpy(d->K[4], k5, sizeof d->K[4]);
    memcpy(d->K[5], k6, sizeof d->K[5]);
    memcpy(d->K[6], k7, sizeof d->K[6]);
    d->has_K = 1;
    d->has_Q = 0;
    d->t = t + h;
    memcpy(d->y, yn, sizeof d->y);
    memcpy(d->f, k7, sizeof d->f);
}

/* DormandPrince45.dense */
static void dp_dense(Dopri *d, double t, double *out) {
    if (!d->has_K || d->h_used == 0.0) {
        memcpy(out, d->y, sizeof d->y);
        return;
    }
    if (!d->has_Q) {
        double h = d->h_used, p[7][4];
        for (int r = 0; r < 7; r++)
            for (int j = 0; j < 4; j++) p[r][j] = h * P[r][j];
        for (int i = 0; i < SN; i++) {
            double b = d->K[0][i], dd = d->K[2][i], e = d->K[3][i], g = d->K[4][i],
                   r = d->K[5][i], z = d->K[6][i];
            for (int j = 0; j < 4; j++)
                d->Q[i][j] = p[0][j] * b + p[2][j] * dd + p[3][j] * e + p[4][j] * g
                    + p[5][j] * r + p[6][j] * z;
        }
        d->has_Q = 1;
    }
    double s = (t - d->t_old) / d->h_used;
    for (int i = 0; i < SN; i++) {
        const double *q = d->Q[i];
        out[i] = d->y_old[i] + s * (q[0] + s * (q[1] + s * (q[2] + s * q[3])));
    }
}

/* Extrapolation.step; returns the flag of the inner look (watch) */
static int ex_step(Ctx *c, Extrap *ex, double t, const double *y, const double *f0,
                   const double *args, double h_limit, double h_guess, const int *signs,
                   double *t_new, double *y_new) {
    static const int seq[EX_K] = {2, 4, 6, 8, 10, 12, 14};
    double table[EX_K][EX_K][SN];
    double h_prop = ex->h > 0.0 ? ex->h : h_guess;
    if (ex->h_max < h_prop) h_prop = ex->h_max;
    int truncated = h_limit < 1.05 * h_prop;
    double H = truncated ? h_limit : h_prop;
    double h_min = 16.0 * ulp(fabs(t) > 1.0 ? fabs(t) : 1.0);
    const double expo = 1.0 / (2 * EX_K - 1);
    double fz[SN];
    for (;;) {
        if (H < h_min) longjmp(c->jb, ST_FAIL_UNDERFLOW);
        int flagged = 0;
        for (int j = 0; j < EX_K; j++) {
            int n = seq[j];
            double h = H / n, h2 = 2.0 * h, z0[SN], z1[SN], tmp[SN];
            memcpy(z0, y, sizeof z0);
            for (int i = 0; i < SN; i++) z1[i] = y[i] + h * f0[i];
            int look = j == EX_K - 1;
            for (int q = 0; q < n - 1; q++) {
                fun(c, z1, args, fz);
                if (look && !flagged) {
                    double v[NEV];
                    g_all(c, z1, fz, v);
                    for (int e = 0; e < NEV; e++) {
                        if ((v[e] > 0.0) != signs[e] || v[e] != v[e]) { flagged = 1; break; }
                    }
                }
                for (int i = 0; i < SN; i++) tmp[i] = z0[i] + h2 * fz[i];
                memcpy(z0, z1, sizeof z0);
                memcpy(z1, tmp, sizeof z1);
            }
            count(&ex->n_evals, n - 1);
            memcpy(table[j][0], z1, sizeof z1);
            for (int l = 0; l < j; l++) {
                double ratio = (double)seq[j] / (double)seq[j - l - 1];
                double cf = 1.0 / (pow(ratio, 2.0) - 1.0);
                for (int i = 0; i < SN; i++) {
                    double tl = table[j][l][i];
                    table[j][l + 1][i] = tl + (tl - table[j - 1][l][i]) * cf;
                }
            }
        }
        const double *yn = table[EX_K - 1][EX_K - 1], *yl = table[EX_K - 1][EX_K - 2];
        double acc = 0.0;
        for (int i = 0; i < SN; i++) {
            double a = fabs(y[i]), b = fabs(yn[i]);
            double sc = ex->atol + ex->rtol * (a > b ? a : b);
            double e = (yn[i] - yl[i]) / sc;
            acc += e * e;
        }
        double err = sqrt(acc * (1.0 / SN)), factor;
        if (err <= 1.0) {
            if (err == 0.0) factor = 4.0;
            else {
                factor = 0.94 * pow(0.65 / err, expo);
                if (factor > 4.0) factor = 4.0;
            }
            double h_next = H * factor;
            ex->h = truncated ? (h_next > h_prop ? h_next : h_prop) : h_next;
            count(&ex->n_steps, 1);
            *t_new = t + H;
            memcpy(y_new, yn, sizeof(double) * SN);
            return flagged;
        }
        count(&ex->n_rejected, 1);
        if (isnan(err) || isinf(err)) factor = 0.25;
        else {
            factor = 0.94 * pow(0.65 / err, expo);
            if (factor < 0.25) factor = 0.25;
        }
        H *= factor;
        truncated = 0;
        h_prop = H;
    }
}

/* Stepper._locate: bisection on the dense output */
static double locate(Ctx *c, int ev, double g_a, double ta, double tb) {
    Dopri *d = &c->st->sv;
    int sign_a = g_a > 0.0;
    double ym[SN], fm[SN];
    for (int k = 0; k < 200; k++) {
        double ab = fabs(tb) > 1.0 ? fabs(tb) : 1.0;
        if (tb - ta <= 4.0 * ulp(ab)) break;
        double tm = 0.5 * (ta + tb);
        dp_dense(d, tm, ym);
        fun(c, ym, d->args, fm);
        double gm = g_event(c, ev, ym, fm);
        if ((gm > 0.0) == sign_a && gm == gm) ta = tm;
        else tb = tm;
    }
    return ta;
}

/* Stepper._advance_dopri */
/* Stepper.set_inputs: new inputs from the communication point on */
static void set_inputs(Ctx *c, const double *args) {
    Stepper *st = c->st;
    Dopri *sv = &st->sv;
    if (!args_equal(args, sv->args)) {
        if (sv->t != st->t_comm) dp_restart(c, sv, st->t_comm, st->y_comm, args, NULL);
        else dp_set_args(c, sv, args);
        st->pend = 0;
        st->inputs_changed = 1;
    }
}

static int advance_dopri(Ctx *c, double t_end, const double *args, int allow_lookahead) {
    Stepper *st = c->st;
    Dopri *sv = &st->sv;
    set_inputs(c, args);
    if (st->inputs_changed) {  /* steps are cut at t_end until the inputs settle again */
        st->inputs_changed = 0;
        st->lookahead = 0;
    } else {
        st->lookahead = allow_lookahead;
    }
    int have_g = 0;
    double g_old[NEV];
    for (;;) {
        if (st->pend && st->pend_t <= t_end) {
            double pt = st->pend_t, py[SN];
            memcpy(py, st->pend_y, sizeof py);
            st->t_comm = pt;
            memcpy(st->y_comm, py, sizeof py);
            dp_restart(c, sv, pt, py, args, NULL);
            st->pend = 0;
            return st->pend_i == 0 ? ST_EVENT_FALL : st->pend_i == 1 ? ST_EVENT_LIFT_OFF
                : ST_EVENT_MONITOR;
        }
        if (sv->t >= t_end || st->pend) break;
        if (!have_g) {
            g_all(c, sv->y, sv->f, g_old);
            have_g = 1;
        }
        dp_step(c, sv, st->lookahead ? INFINITY : t_end - sv->t);
        double g_all_new[NEV];
        g_all(c, sv->y, sv->f, g_all_new);
        for (int e = 0; e < NEV; e++) {
            double g_new = g_all_new[e];
            /* a NaN event function: the state or its derivative is not finite (the motion
             * left the model's domain; Stepper._advance_dopri raises the same) */
            if (g_new != g_new) longjmp(c->jb, ST_FAIL_DOMAIN);
            if ((g_old[e] > 0.0) != (g_new > 0.0)) {
                double te = locate(c, e, g_old[e], sv->t_old, sv->t);
                st->pend = 1;
                st->pend_i = e;
                st->pend_t = te;
                dp_dense(sv, te, st->pend_y);
                break;
            }
            g_old[e] = g_new;
        }
    }
    if (sv->t == t_end) memcpy(st->y_comm, sv->y, sizeof st->y_comm);
    else dp_dense(sv, t_end, st->y_comm);
    st->t_comm = t_end;
    return ST_OK;
}

/* Stepper._advance_long */
static int advance_long(Ctx *c, double t_end, const double *args) {
    Stepper *st = c->st;
    Dopri *sv = &st->sv;
    double t = st->t_comm, y[SN], f[SN], yn[SN], fn[SN], tn, g_old[NEV], g_new[NEV];
    memcpy(y, st->y_comm, sizeof y);
    if (sv->t == t && args_equal(sv->args, args)) memcpy(f, sv->f, sizeof f);
    else fun(c, y, args, f);
    g_all(c, y, f, g_old);
    while (t < t_end) {
        /* the signs of the event functions at the step start */
        int signs[NEV];
        for (int e = 0; e < NEV; e++) signs[e] = g_old[e] > 0.0;
        int flagged = ex_step(c, &st->ex, t, y, f, args, t_end - t, 10.0 * sv->h, signs,
                              &tn, yn);
        fun(c, yn, args, fn);
        int change = flagged;
        g_all(c, yn, fn, g_new);
        for (int e = 0; e < NEV; e++) {
            if ((g_old[e] > 0.0) != (g_new[e] > 0.0) || g_new[e] != g_new[e]) change = 1;
        }
        if (change) {
            dp_restart(c, sv, t, y, args, f);
            st->t_comm = t;
            memcpy(st->y_comm, y, sizeof y);
            st->pend = 0;
            int hit = advance_dopri(c, tn, args, 0);
            if (hit != ST_OK) return hit;
            tn = st->t_comm;
            memcpy(yn, st->y_comm, sizeof yn);
            memcpy(fn, sv->f, sizeof fn);
            g_all(c, yn, fn, g_new);
        }
        t = tn;
        memcpy(y, yn, sizeof y);
        memcpy(f, fn, sizeof f);
        memcpy(g_old, g_new, sizeof g_old);
    }
    dp_restart(c, sv, t_end, y, args, f);
    st->t_comm = t_end;
    memcpy(st->y_comm, y, sizeof y);
    st->lookahead = 0;
    st->inputs_changed = 0;
    st->pend = 0;
    return ST_OK;
}

void stepper_init(Stepper *st, const Torus *t, double t0, const double *y0,
                  const double *args, double rtol, double atol, double h_max,
                  double phi_max, long budget) {
    Ctx c;
    memset(st, 0, sizeof *st);
    ctx_init(&c, t, st, NULL, 0);
    st->phi_max = phi_max;
    st->budget = budget;
    st->sv.rtol = rtol; st->sv.atol = atol; st->sv.h_max = h_max;
    st->ex.rtol = rtol; st->ex.atol = atol; st->ex.h_max = h_max;
    st->sv.h = 0.0;
    dp_restart(&c, &st->sv, t0, y0, args, NULL);
    st->t_comm = st->sv.t;
    memcpy(st->y_comm, st->sv.y, sizeof st->y_comm);
}

void stepper_reset(Stepper *st, const Torus *t, double t0, const double *y0,
                   const double *args) {
    Ctx c;
    ctx_init(&c, t, st, NULL, 0);
    st->sv.h = 0.0;
    dp_restart(&c, &st->sv, t0, y0, args, NULL);
    st->ex.h = 0.0;
    st->t_comm = st->sv.t;
    memcpy(st->y_comm, st->sv.y, sizeof st->y_comm);
    st->lookahead = 0;
    st->inputs_changed = 0;
    st->pend = 0;
}

const double *stepper_set_inputs(Stepper *st, const Torus *t, const double *args) {
    Ctx c;
    ctx_init(&c, t, st, NULL, 0);
    set_inputs(&c, args);  /* (evaluates only the right-hand side: no longjmp) */
    return st->sv.f;
}

int stepper_advance(Stepper *st, const Torus *t, double t_end, const double *args,
                    const Monitor *mon) {
    Ctx c;
    ctx_init(&c, t, st, mon, 1);
    int code = setjmp(c.jb);
    if (code != 0) return code;
    double span = t_end - st->t_comm;
    if (!st->pend && span >= LONG_INTERVAL && span > 2.0 * st->sv.h)
        return advance_long(&c, t_end, args);
    return advance_dopri(&c, t_end, args, 1);
}

static int all_finite(const double *x, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i])) return 0;
    return 1;
}

const char *stepper_problem(const Stepper *st, double rtol, double atol, double h_max,
                            double phi_max, long budget) {
    const Dopri *d = &st->sv;
    const Extrap *e = &st->ex;
    if (d->rtol != rtol || d->atol != atol || d->h_max != h_max || e->rtol != rtol
        || e->atol != atol || e->h_max != h_max || st->phi_max != phi_max
        || st->budget != budget)
        return "the integrator's settings are not the parameters'";
    if (!all_finite(&d->t, 1) || !all_finite(d->y, SN) || !all_finite(d->f, SN)
        || !(d->h >= 0.0 && d->h < INFINITY) || !all_finite(&d->t_old, 1)
        || !all_finite(d->y_old, SN) || !(d->h_used >= 0.0 && d->h_used < INFINITY)
        || !all_finite(d->args, 2) || !(e->h >= 0.0 && e->h < INFINITY)
        || !all_finite(&st->t_comm, 1) || !all_finite(st->y_comm, SN)
        || !all_finite(&d->K[0][0], 7 * SN) || !all_finite(&d->Q[0][0], 4 * SN)
        || (st->pend && (!all_finite(&st->pend_t, 1) || !all_finite(st->pend_y, SN))))
        return "a number of the integrator's state is not finite (or a step size < 0)";
    if ((d->has_K != 0 && d->has_K != 1) || (d->has_Q != 0 && d->has_Q != 1)
        || (d->has_Q && !d->has_K) || (st->lookahead != 0 && st->lookahead != 1)
        || (st->inputs_changed != 0 && st->inputs_changed != 1)
        || (st->pend != 0 && st->pend != 1) || st->pend_i < 0 || st->pend_i >= NEV)
        return "a flag of the integrator's state is out of its set";
    /* the run's counters: any value in [0, STEPPER_COUNT_MAX] is one a run can reach (they
     * saturate there: count); the work of one DoStep: [0, budget] (reset to 0 at each
     * DoStep; a DoStep that goes over the budget is undone, its stepper restored) */
    if (d->n_steps < 0 || d->n_rejected < 0 || d->n_evals < 0 || e->n_steps < 0
        || e->n_rejected < 0 || e->n_evals < 0)
        return "a step counter of the integrator's state is negative";
    if (st->work < 0 || st->work > budget)
        return "the work counter of the integrator's state is out of [0, the work budget]";
    if (d->t_old > d->t || st->t_comm > d->t)
        return "the integrator's times are out of order";
    return NULL;
}
