/* Physics of the driven rolling torus: see torus.h. Port of torus_fmu/core/profiles.py
 * (StandardTorus, PolynomialProfile on CurvatureProfile) and torus_fmu/core/dynamics.py
 * (the closed-form solve of (6), kinematics (7), contact force, energy, power). */
#include <math.h>
#include <stdio.h>

#include "torus.h"

static const double HALF_PI = 0.5 * 3.14159265358979323846;

/* 5-point Gauss-Legendre nodes and weights on [-1, 1] (as in profiles.py) */
static const double GL_X[5] = {-0.9061798459386640, -0.5384693101056831, 0.0,
                               0.5384693101056831, 0.9061798459386640};
static const double GL_W[5] = {0.2369268850561891, 0.4786286704993665, 0.5688888888888889,
                               0.4786286704993665, 0.2369268850561891};

/* rho(phi) = rho (1 + k2 phi^2 + k4 phi^4), phi >= 0 */
static double rho_func(const Torus *t, double phi) {
    double p2 = phi * phi;
    return t->rho * (1.0 + p2 * (t->k2 + t->k4 * p2));
}

static void tabulate(Torus *t) {
    const int n = TORUS_GRID;
    double w = 0.0, h = 0.0, rhos[TORUS_NODES];
    for (int i = 0; i < n; i++) t->nodes[i] = HALF_PI * (double)i / (double)n;
    t->nodes[n] = HALF_PI;
    for (int i = 0; i <= n; i++) {
        double phi = t->nodes[i], s = sin(phi), c = cos(phi);
        t->c2t[i] = c * w + s * (h - t->h0);
        t->c3t[i] = s * w - c * (h - t->h0);
        rhos[i] = rho_func(t, phi);
        if (i == n) break;
        double half = 0.5 * (t->nodes[i + 1] - phi), mid = phi + half;
        for (int k = 0; k < 5; k++) {
            double z = mid + half * GL_X[k];
            double rz = rho_func(t, z) * GL_W[k] * half;
            w += rz * cos(z);
            h += rz * sin(z);
        }
    }
    for (int i = 0; i < n; i++) {
        double dx = t->nodes[i + 1] - t->nodes[i];
        t->inv_dx[i] = 1.0 / dx;
        t->d2l[i] = (rhos[i] - t->c3t[i]) * dx;
        t->d2r[i] = (rhos[i + 1] - t->c3t[i + 1]) * dx;
        t->d3l[i] = t->c2t[i] * dx;
        t->d3r[i] = t->c2t[i + 1] * dx;
    }
}

/* torus_geometry with s = sin(phi), c = cos(phi) known (used by the standard torus only:
 * every caller needs them anyway, so they are computed once) */
int torus_interval(const Torus *t, double a) {
    /* bisect_right(nodes, a) - 1, clamped to the last interval */
    int lo = 0, hi = TORUS_NODES;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (a < t->nodes[mid]) hi = mid; else lo = mid + 1;
    }
    int i = lo - 1;
    if (i >= TORUS_GRID) i = TORUS_GRID - 1;
    if (i < 0) i = 0;
    return i;
}

static void geometry_sc(const Torus *t, double phi, double s, double c, double *rho,
                        double *c2, double *c3) {
    if (!t->curvature) {
        *rho = t->rho;
        *c2 = -t->r * s;
        *c3 = t->rho + t->r * c;
        return;
    }
    double a = phi < 0.0 ? -phi : phi;
    int i = torus_interval(t, a);
    double tt = (a - t->nodes[i]) * t->inv_dx[i];
    double t2 = tt * tt, t3 = t2 * tt;
    double h00 = 2.0 * t3 - 3.0 * t2 + 1.0, h10 = t3 - 2.0 * t2 + tt;
    double h01 = 3.0 * t2 - 2.0 * t3, h11 = t3 - t2;
    double v2 = h00 * t->c2t[i] + h10 * t->d2l[i] + h01 * t->c2t[i + 1] + h11 * t->d2r[i];
    double v3 = h00 * t->c3t[i] + h10 * t->d3l[i] + h01 * t->c3t[i + 1] + h11 * t->d3r[i];
    if (phi < 0.0) v2 = -v2;
    *rho = rho_func(t, a);
    *c2 = v2;
    *c3 = v3;
}

void torus_geometry(const Torus *t, double phi, double *rho, double *c2, double *c3) {
    if (t->curvature) geometry_sc(t, phi, 0.0, 0.0, rho, c2, c3);
    else geometry_sc(t, phi, sin(phi), cos(phi), rho, c2, c3);
}

const char *torus_setup(Torus *t, double r, double rho, double m, double Ix, double Iy,
                        double g, double castor, double k2, double k4, double phi_max,
                        char *msg, int len) {
    const double v[3] = {m, Ix, Iy};
    const char *names[3] = {"m", "Ix", "Iy"};
    if (!(r + rho > 0.0)) {
        snprintf(msg, len, "r + rho must be > 0: the wheel has no size");
        return msg;
    }
    if (!(isfinite(r) && r >= 0.0) || !(isfinite(rho) && rho >= 0.0)) {
        snprintf(msg, len, "r = %.17g m and rho = %.17g m must be finite and >= 0", r, rho);
        return msg;
    }
    if (!isfinite(k2) || !isfinite(k4)) {
        snprintf(msg, len, "k2 = %.17g and k4 = %.17g must be finite", k2, k4);
        return msg;
    }
    t->r = r; t->rho = rho; t->k2 = k2; t->k4 = k4; t->h0 = r + rho;
    t->curvature = !(k2 == 0.0 && k4 == 0.0);
    if (t->curvature) {
        for (int i = 0; i <= 4 * TORUS_GRID; i++) {
            double phi = HALF_PI * (double)i / (double)(4 * TORUS_GRID), val = rho_func(t, phi);
            if (!(isfinite(val) && val >= 0.0)) {
                snprintf(msg, len, "curvature radius rho(%.4g rad) = %.17g m: must be finite "
                         "and >= 0", phi, val);
                return msg;
            }
        }
        tabulate(t);
    }
    for (int i = 0; i < 3; i++) {
        if (!(isfinite(v[i]) && v[i] > 0.0)) {
            snprintf(msg, len, "%s = %.17g must be finite and > 0", names[i], v[i]);
            return msg;
        }
    }
    if (!(isfinite(g) && g >= 0.0)) {
        snprintf(msg, len, "g = %.17g must be finite and >= 0", g);
        return msg;
    }
    if (!(isfinite(castor) && fabs(castor) < HALF_PI)) {
        snprintf(msg, len, "castor_angle = %.17g rad must be finite, |.| < pi/2", castor);
        return msg;
    }
    /* Profile.problems: rho >= 0 and c4 > 0 on 401 roll angles of [0, phi_max] */
    for (int i = 0; i <= 400; i++) {
        double phi = phi_max * (double)i / 400.0, pr, c2, c3;
        torus_geometry(t, phi, &pr, &c2, &c3);
        if (!(pr >= 0.0) || !isfinite(pr)) {
            snprintf(msg, len, "curvature radius rho(%.4g rad) = %.6g m is negative", phi, pr);
            return msg;
        }
        double c4 = cos(phi) * c3 - sin(phi) * c2;
        if (!(c4 > 0.0)) {
            snprintf(msg, len, "c4(%.4g rad) = %.6g m <= 0: the contact point crosses the "
                     "axle", phi, c4);
            return msg;
        }
    }
    t->m = m; t->Ix = Ix; t->Iy = Iy; t->g = g;
    t->sst = sin(castor); t->cst = cos(castor);
    t->dI = Ix - Iy; t->mg = m * g;
    return NULL;
}

/* (phi_ddot, theta_ddot, psi_ddot) from (6) given the geometry (dynamics.py: core) */
static void core(const Torus *t, double s, double c, double rho, double c2, double c3,
                 double phid, double thd, double psid, double tau_dr, double tau_st,
                 double *a) {
    const double m = t->m, Ix = t->Ix, Iy = t->Iy, dI = t->dI;
    double c4 = c * c3 - s * c2;
    double i22 = Iy + m * c4 * c4, i23 = Iy * s - m * c2 * c4;
    double i11 = Ix + m * (c2 * c2 + c3 * c3), i33 = Ix * c * c + Iy * s * s + m * c2 * c2;
    double k = 2.0 * c3 - rho;
    double n1 = m * rho * c2 * phid * phid - (Iy * c + m * c3 * c4) * thd * psid
        + (dI * c * s + m * c2 * c3) * psid * psid;
    double n2 = phid * (-m * rho * s * c4 * thd + (Iy * c + m * k * c4) * psid);
    double n3 = phid * ((Iy * c + m * rho * s * c2) * thd
                        + (-2.0 * dI * c * s - m * k * c2) * psid);
    double r1 = t->sst * tau_st - n1 - t->mg * c2;
    double r2 = tau_dr - n2;
    double r3 = s * tau_dr + t->cst * c * tau_st - n3;
    double det = i22 * i33 - i23 * i23;
    a[0] = r1 / i11;
    a[1] = (i33 * r2 - i23 * r3) / det;
    a[2] = (i22 * r3 - i23 * r2) / det;
}

void torus_rhs(const Torus *t, const double *y, double tau_dr, double tau_st, double *f) {
    double phi = y[0], psi = y[2], phid = y[5], thd = y[6], psid = y[7], rho, c2, c3, a[3];
    double s = sin(phi), c = cos(phi);
    geometry_sc(t, phi, s, c, &rho, &c2, &c3);
    double vx = psid * c2 - thd * (c * c3 - s * c2);
    double vy = c3 * phid;
    double sp = sin(psi), cp = cos(psi);
    core(t, s, c, rho, c2, c3, phid, thd, psid, tau_dr, tau_st, a);
    f[0] = phid; f[1] = thd; f[2] = psid;
    f[3] = cp * vx - sp * vy;
    f[4] = sp * vx + cp * vy;
    f[5] = a[0]; f[6] = a[1]; f[7] = a[2];
}

static double normal_load(const Torus *t, double rho, double c2, double c3, double phid,
                          double phidd) {
    return t->m * t->g + t->m * (c2 * phidd + (rho - c3) * phid * phid);
}

double torus_normal_load(const Torus *t, double phi, double phid, double phidd) {
    double rho, c2, c3;
    torus_geometry(t, phi, &rho, &c2, &c3);
    return normal_load(t, rho, c2, c3, phid, phidd);
}

/* the contact force f_h in the heading frame (F_long, F_lat, F_normal), dynamics.py
 * _contact_force: f_h = m g e3 + m (Jcwh phi_ddot + Jtilde phidot) */
static void contact_force(const Torus *t, double s, double rho, double c2, double c3,
                          double c4, double phid, double thd, double psid, double phidd,
                          double thdd, double psidd, double *fc) {
    double f1 = (c4 * thdd - c2 * psidd) + psid * c3 * phid
        + phid * (-rho * s * thd - (rho - c3) * psid);
    double f2 = -c3 * phidd + psid * (c4 * thd - c2 * psid) - phid * c2 * phid;
    fc[0] = t->m * f1;
    fc[1] = t->m * f2;
    fc[2] = normal_load(t, rho, c2, c3, phid, phidd);
}

void torus_contact_force_of(const Torus *t, const double *y, const double *f, double *fc) {
    double phi = y[0], rho, c2, c3, s = sin(phi), c = cos(phi);
    geometry_sc(t, phi, s, c, &rho, &c2, &c3);
    double c4 = c * c3 - s * c2;
    contact_force(t, s, rho, c2, c3, c4, y[5], y[6], y[7], f[5], f[6], f[7], fc);
}

void torus_outputs(const Torus *t, const double *y, double tau_dr, double tau_st,
                   const double *f, double *out) {
    const double m = t->m, Ix = t->Ix, Iy = t->Iy;
    double phi = y[0], psi = y[2], x = y[3], yy = y[4], phid = y[5], thd = y[6], psid = y[7];
    double rho, c2, c3, a[3], fc[3];
    double s = sin(phi), c = cos(phi);
    geometry_sc(t, phi, s, c, &rho, &c2, &c3);
    double c4 = c * c3 - s * c2;
    if (f) {  /* the right-hand side at (y, tau) is known: its accelerations are (6)'s */
        a[0] = f[5]; a[1] = f[6]; a[2] = f[7];
    } else {
        core(t, s, c, rho, c2, c3, phid, thd, psid, tau_dr, tau_st, a);
    }
    contact_force(t, s, rho, c2, c3, c4, phid, thd, psid, a[0], a[1], a[2], fc);
    double fl = fc[0], ft = fc[1], fn = fc[2];
    double i11 = Ix + m * (c2 * c2 + c3 * c3), i22 = Iy + m * c4 * c4;
    double i23 = Iy * s - m * c2 * c4, i33 = Ix * c * c + Iy * s * s + m * c2 * c2;
    double kin = 0.5 * (i11 * phid * phid + i22 * thd * thd + 2.0 * i23 * thd * psid
                        + i33 * psid * psid);
    out[OUT_z] = -c3;
    out[OUT_speed] = psid * c2 - thd * c4;
    out[OUT_x_contact] = x - sin(psi) * c2;
    out[OUT_y_contact] = yy + cos(psi) * c2;
    out[OUT_F_long] = fl;
    out[OUT_F_lat] = ft;
    out[OUT_F_normal] = fn;
    out[OUT_mu_required] = fn > 0.0 ? hypot(fl, ft) / fn : INFINITY;
    out[OUT_energy] = kin + m * t->g * c3;
    out[OUT_power] = phid * t->sst * tau_st + thd * tau_dr + psid * (s * tau_dr + t->cst * c * tau_st);
}
