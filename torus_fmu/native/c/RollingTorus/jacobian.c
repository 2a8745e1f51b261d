/* RollingTorus: exact directional and adjoint derivatives (FMI 2.0
 * fmi2GetDirectionalDerivative, FMI 3.0 fmi3GetDirectionalDerivative and
 * fmi3GetAdjointDerivative).
 *
 * The partial derivatives come from torus_jacobian.h, generated at build time by
 * torus_fmu.native.exact_derivatives from the Python core itself (sympy traces
 * TorusModel.make_rhs and TorusModel.outputs and differentiates them): exact to
 * round-off, no finite differences. This file adds what the trace leaves to C:
 *   - the profile's derivatives (rho', c2', c3') at phi, from the same pieces torus.c
 *     evaluates (closed form for the standard torus; the derivative of the cubic Hermite
 *     piece for a tabulated curvature profile), and the chain rule for phi;
 *   - mu_required = |(F_long, F_lat)| / F_normal from the force rows (0 where F_normal
 *     <= 0, where the output is inf, or where the tangential force is zero, where |.| has
 *     no derivative);
 *   - the state outputs (the identity), the parameters r and rho (standard torus: c2 =
 *     -r s, c3 = rho + r c), and the parameters no unknown depends on (a zero column).
 *
 * Knowns: the continuous states (in Initialization Mode their <state>_start parameters,
 * which are the state there), the inputs, and the parameters. Unknowns: the derivatives,
 * the Real outputs. The Jacobian is evaluated once per call at the current state, inputs
 * and parameters (O(1) work), then multiplied by the seed: each call's work is linear in
 * nUnknown + nKnown. */
#include <math.h>
#include <stddef.h>

#include "layer.h"
#include "torus_jacobian.h"

/* extended columns: the generated arguments 0..14 (phi total), then r, rho, zero */
enum { COL_R = JAC_ARG_RHO, COL_RHO = JAC_ARG_C2, COL_ZERO = JAC_ARG_C3, N_COLS = JAC_ARGS };
/* extended rows: the generated rows, then the 8 state outputs (identity) */
#define N_ROWS (JAC_ROWS + 8)
typedef char jacobian_fits_the_layer[N_ROWS <= LAYER_MAX_JACOBIAN
                                     && N_COLS <= LAYER_MAX_JACOBIAN ? 1 : -1];

static const unsigned STATE_VR[8] = {VR_phi, VR_theta, VR_psi, VR_x, VR_y,
                                     VR_phi_dot, VR_theta_dot, VR_psi_dot};
static const unsigned START_VR[8] = {VR_phi_start, VR_theta_start, VR_psi_start, VR_x_start,
                                     VR_y_start, VR_phi_dot_start, VR_theta_dot_start,
                                     VR_psi_dot_start};
/* the generated rows' value references (exact_derivatives.ROWS: the derivatives, then the
 * differentiable outputs of the Var table) */
static const unsigned ROW_VR[JAC_ROWS] = JAC_ROW_VRS;
static const unsigned PARAM_VR[JAC_N_PARAMS] = JAC_PARAM_VRS;  /* generated */

/* (rho', c2', c3') at phi: the derivative of what torus_geometry evaluates */
static void geometry_derivative(const Torus *t, double phi, double *d) {
    if (!t->curvature) {
        d[0] = 0.0;
        d[1] = -t->r * cos(phi);
        d[2] = -t->r * sin(phi);
        return;
    }
    double a = phi < 0.0 ? -phi : phi, sign = phi < 0.0 ? -1.0 : 1.0;
    int i = torus_interval(t, a);  /* the interval torus.c's geometry uses */
    double tt = (a - t->nodes[i]) * t->inv_dx[i], t2 = tt * tt;
    /* d/dtt of the Hermite basis h00, h10, h01, h11 */
    double g00 = 6.0 * t2 - 6.0 * tt, g10 = 3.0 * t2 - 4.0 * tt + 1.0;
    double g01 = 6.0 * tt - 6.0 * t2, g11 = 3.0 * t2 - 2.0 * tt;
    double v2 = g00 * t->c2t[i] + g10 * t->d2l[i] + g01 * t->c2t[i + 1] + g11 * t->d2r[i];
    double v3 = g00 * t->c3t[i] + g10 * t->d3l[i] + g01 * t->c3t[i + 1] + g11 * t->d3r[i];
    /* c2 odd, c3 and rho even in phi: d/dphi of c2(-a) = -v2(a) is v2'(a), ... */
    d[1] = v2 * t->inv_dx[i];
    d[2] = sign * v3 * t->inv_dx[i];
    d[0] = sign * t->rho * a * (2.0 * t->k2 + 4.0 * t->k4 * a * a);
}

/* the extended Jacobian J[N_ROWS][N_COLS] at state y (inputs and parameters of in), f the
 * right-hand side there */
static void jacobian(Instance *in, const Torus *t, const double *y, const double *f,
                     double *J) {
    const double *v = in->s.v;
    double a[JAC_ARGS], tr[6], dg[3], fc[3];
    for (int k = 0; k < 8; k++) a[k] = y[k];
    a[JAC_ARG_tau_drive] = v[VR_tau_drive];
    a[JAC_ARG_tau_steer] = v[VR_tau_steer];
    for (int k = 0; k < JAC_N_PARAMS; k++) a[JAC_ARG_m + k] = v[PARAM_VR[k]];
    torus_geometry(t, y[0], &a[JAC_ARG_RHO], &a[JAC_ARG_C2], &a[JAC_ARG_C3]);
    tr[0] = sin(y[0]); tr[1] = cos(y[0]); tr[2] = sin(y[2]); tr[3] = cos(y[2]);
    tr[4] = t->sst; tr[5] = t->cst;
    double G[JAC_ROWS * JAC_ARGS];
    torus_jacobian_generated(a, tr, G);
    geometry_derivative(t, y[0], dg);
    for (int i = 0; i < N_ROWS * N_COLS; i++) J[i] = 0.0;
    for (int i = 0; i < JAC_ROWS; i++) {
        const double *g = G + i * JAC_ARGS;
        double *row = J + i * N_COLS;
        for (int k = 0; k < JAC_ARG_RHO; k++) row[k] = g[k];
        row[JAC_ARG_phi] += g[JAC_ARG_RHO] * dg[0] + g[JAC_ARG_C2] * dg[1]
            + g[JAC_ARG_C3] * dg[2];
        /* standard torus: rho = rho, c2 = -r s, c3 = rho + r c */
        row[COL_R] = -tr[0] * g[JAC_ARG_C2] + tr[1] * g[JAC_ARG_C3];
        row[COL_RHO] = g[JAC_ARG_RHO] + g[JAC_ARG_C3];
    }
    torus_contact_force_of(t, y, f, fc);  /* (F_long, F_lat, F_normal) */
    double fl = fc[0], ft = fc[1], fn = fc[2], h = hypot(fl, ft);
    double *mu = J + JAC_ROW_mu_required * N_COLS;
    const double *jl = J + JAC_ROW_F_long * N_COLS, *jt = J + JAC_ROW_F_lat * N_COLS,
                 *jn = J + JAC_ROW_F_normal * N_COLS;
    if (fn > 0.0 && h > 0.0)
        for (int k = 0; k < N_COLS; k++)
            mu[k] = (fl * jl[k] + ft * jt[k]) / (h * fn) - h * jn[k] / (fn * fn);
    for (int k = 0; k < 8; k++) J[(JAC_ROWS + k) * N_COLS + k] = 1.0;
    for (int i = 0; i < N_ROWS; i++) J[i * N_COLS + COL_ZERO] = 0.0;
}

static int row_of(unsigned vr) {
    for (int i = 0; i < JAC_ROWS; i++) if (ROW_VR[i] == vr) return i;
    for (int k = 0; k < 8; k++) if (STATE_VR[k] == vr) return JAC_ROWS + k;
    return -1;
}

/* the column of a known (-1: not a known; -2: a profile parameter of a curvature
 * profile, whose derivative is not provided) */
static int column_of(Instance *in, const Torus *t, unsigned vr) {
    const unsigned *states = in->s.phase & (P_INSTANTIATED | P_INIT) ? START_VR : STATE_VR;
    for (int k = 0; k < 8; k++) if (states[k] == vr) return k;
    if (vr == VR_tau_drive) return JAC_ARG_tau_drive;
    if (vr == VR_tau_steer) return JAC_ARG_tau_steer;
    for (int k = 0; k < JAC_N_PARAMS; k++) if (PARAM_VR[k] == vr) return JAC_ARG_m + k;
    if (vr == VR_r || vr == VR_rho) return t->curvature ? -2 : (vr == VR_r ? COL_R : COL_RHO);
    if (vr == VR_k2 || vr == VR_k4) return -2;
    if (vr == VR_phi_max || vr == VR_tolerance || vr == VR_max_step || vr == VR_mu_road)
        return COL_ZERO;
    return -1;
}

static int row_in(Instance *in, unsigned vr) { (void)in; return row_of(vr); }
static int column_in(Instance *in, unsigned vr) {
    return column_of(in, &in->cache.torus, vr);
}

Status model_directional(Instance *in, const char *function, const unsigned unknowns[],
                         size_t n_unknown, const unsigned knowns[], size_t n_known,
                         const double seed[], double sensitivity[], int adjoint) {
    if (layer_directional_refused(in, function, unknowns, n_unknown, knowns, n_known, seed,
                                  sensitivity, adjoint))
        return S_ERROR;
    double f[8], y[8];
    model_derivatives(in, f);  /* refreshes the parameters' cache */
    if (!in->cache.valid) {
        layer_log(in, S_ERROR, LOG_ERROR, "%s: invalid parameters: %s", function,
                  in->cache.msg);
        return S_ERROR;
    }
    const Torus *t = &in->cache.torus;
    const unsigned *svr = in->s.phase & P_INIT ? START_VR : STATE_VR;
    for (int k = 0; k < 8; k++) y[k] = in->s.v[svr[k]];
    for (size_t i = 0; i < n_unknown; i++) {
        if (row_of(unknowns[i]) < 0) {
            layer_log(in, S_ERROR, LOG_ERROR, "%s: value reference %u is not an unknown "
                      "with derivatives (a derivative or a Real output)", function,
                      unknowns[i]);
            return S_ERROR;
        }
    }
    for (size_t j = 0; j < n_known; j++) {
        int col = column_of(in, t, knowns[j]);
        if (col == -2) {
            layer_log(in, S_ERROR, LOG_ERROR, "%s: the derivative with respect to %s is not "
                      "provided for a curvature profile (k2 or k4 not 0) or with respect to "
                      "k2, k4 (they change the profile's tables)", function,
                      knowns[j] < N_VARS ? VARS[knowns[j]].name : "?");
            return S_ERROR;
        }
        if (col < 0) {
            layer_log(in, S_ERROR, LOG_ERROR, "%s: value reference %u is not a known (a "
                      "%s, an input or a parameter)", function, knowns[j],
                      in->s.phase & P_INIT ? "<state>_start parameter" : "continuous state");
            return S_ERROR;
        }
    }
    double Jl[N_ROWS * N_COLS];
    jacobian(in, t, y, f, Jl);
    layer_directional_product(in, Jl, N_ROWS, N_COLS, N_COLS, 1, row_in, column_in, unknowns,
                              n_unknown, knowns, n_known, seed, sensitivity, adjoint);
    return S_OK;
}
