/* The gain schedule file: see schedule.h. The file is an FMU resource and, like
 * everything that crosses the FMI boundary, untrusted: a directory, a FIFO, a device, a
 * huge file or counts that promise more values than the text holds are refused with a
 * message, never read blindly or allocated from. */
#if !defined(_WIN32)
#define _POSIX_C_SOURCE 200809L  /* open, fstat, fdopen */
#endif
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#if defined(_WIN32)
#include <io.h>
#else
#include <fcntl.h>
#include <unistd.h>
#endif

#include "schedule.h"

static int fail(ModelCache *c, const char *fmt, const char *a, const char *b) {
    snprintf(c->msg, sizeof c->msg, fmt, a, b);
    return 0;
}

static int read_array(ModelCache *c, const char **p, const char *label, double *out,
                      size_t n, const char *name) {
    char *end;
    while (**p == ' ' || **p == '\n' || **p == '\r' || **p == '\t') (*p)++;
    size_t len = strlen(label);
    if (strncmp(*p, label, len) != 0 || (*p)[len] != ' ') {
        snprintf(c->msg, sizeof c->msg, "%s: expected the array \"%s\"", name, label);
        return 0;
    }
    *p += len;
    errno = 0;
    long count = strtol(*p, &end, 10);
    if (end == *p || errno || count < 0 || (size_t)count != n) {
        snprintf(c->msg, sizeof c->msg, "%s: array \"%s\" has %ld values, expected %zu", name,
                 label, count, n);
        return 0;
    }
    *p = end;
    for (size_t i = 0; i < n; i++) {
        double v = strtod(*p, &end);
        if (end == *p || !isfinite(v)) {
            snprintf(c->msg, sizeof c->msg, "%s: array \"%s\": value %zu is not a finite "
                     "number", name, label, i);
            return 0;
        }
        out[i] = v;
        *p = end;
    }
    return 1;
}

/* the count after "\n<label> ", or -1 */
static long count_of(const char *text, const char *label) {
    const char *q = strstr(text, label);
    if (!q) return -1;
    char *end;
    errno = 0;
    long n = strtol(q + strlen(label), &end, 10);
    return end == q + strlen(label) || errno ? -1 : n;
}

/* control_law._slopes: node derivatives, three-point formula inside, secants at the ends;
 * values[k * stride] over grid[0..n-1] */
static void slopes(const double *grid, int n, const double *values, int stride,
                   double *out) {
#define VAL(k) values[(k) * stride]
    out[0] = (VAL(1) - VAL(0)) / (grid[1] - grid[0]);
    for (int k = 1; k < n - 1; k++) {
        double h0 = grid[k] - grid[k - 1], h1 = grid[k + 1] - grid[k];
        out[k * stride] = (h0 * h0 * (VAL(k + 1) - VAL(k)) + h1 * h1 * (VAL(k) - VAL(k - 1)))
            / (h0 * h1 * (h0 + h1));
    }
    out[(n - 1) * stride] = (VAL(n - 1) - VAL(n - 2)) / (grid[n - 1] - grid[n - 2]);
#undef VAL
}

/* GainSchedule._eq: slopes of an equilibrium table [v][phi] along phi (rows) and v */
static void equilibrium_slopes(ModelCache *c, const double *tab, double *d_phi, double *d_v) {
    for (int i = 0; i < c->n_v; i++)
        slopes(c->phi_grid, c->n_phi, tab + i * c->n_phi, 1, d_phi + i * c->n_phi);
    for (int j = 0; j < c->n_phi; j++)
        slopes(c->speed_grid, c->n_v, tab + j, c->n_phi, d_v + j);
}

int schedule_parse(ModelCache *c, const char *text, size_t size, const char *name) {
    size_t n_format = strlen(SCHEDULE_FORMAT);
    if (size < n_format || strncmp(text, SCHEDULE_FORMAT, n_format) != 0
        || (text[n_format] != ' ' && text[n_format] != '\n' && text[n_format] != '\r'))
        return fail(c, "%s: not a " SCHEDULE_FORMAT " file (the first word is the format; a "
                    "schedule of another version of torus_fmu: rebuild the FMU)%s", name, "");
    long n_phi = count_of(text, "\nphi_grid "), n_v = count_of(text, "\nspeed_grid ");
    if (n_phi < 2 || n_v < 2 || n_phi > 10000 || n_v > 10000)
        return fail(c, "%s: malformed (grids)%s", name, "");
    size_t np = (size_t)n_phi * (size_t)n_v;
    /* every value takes two characters at least (a digit and a separator): counts that
     * promise more values than the text can hold are refused before allocating */
    size_t n_values = 7 + (size_t)n_phi + 2 * (size_t)n_v + 30 * np;
    if (2 * n_values > size + 1)
        return fail(c, "%s: malformed (the grids' sizes promise more values than the file "
                    "holds)%s", name, "");
    double *block = malloc(sizeof(double) * ((size_t)n_phi + 2 * (size_t)n_v + 34 * np));
    if (!block) return fail(c, "out of memory reading %s%s", name, "");
    free(c->block);
    c->block = block;
    c->loaded = 0;
    c->memo_valid = 0;
    c->phi_grid = c->block;
    c->speed_grid = c->phi_grid + n_phi;
    c->phi_max = c->speed_grid + n_v;
    c->theta_dot = c->phi_max + n_v;
    c->psi_dot = c->theta_dot + np;
    c->K = c->psi_dot + np;
    c->F = c->K + 12 * np;
    c->dphi_thd = c->F + 16 * np;
    c->dv_thd = c->dphi_thd + np;
    c->dphi_psid = c->dv_thd + np;
    c->dv_psid = c->dphi_psid + np;
    const char *p = strchr(text, '\n');
    int ok = p && read_array(c, &p, "params", c->params, 7, name)
        && read_array(c, &p, "phi_grid", c->phi_grid, (size_t)n_phi, name)
        && read_array(c, &p, "speed_grid", c->speed_grid, (size_t)n_v, name)
        && read_array(c, &p, "phi_max", c->phi_max, (size_t)n_v, name)
        && read_array(c, &p, "theta_dot", c->theta_dot, np, name)
        && read_array(c, &p, "psi_dot", c->psi_dot, np, name)
        && read_array(c, &p, "K", c->K, 12 * np, name)
        && read_array(c, &p, "F", c->F, 16 * np, name);
    if (!ok) {
        if (!p) fail(c, "%s: malformed (no line after the title)%s", name, "");
        return 0;
    }
    for (long i = 0; i + 1 < n_phi; i++) ok = ok && c->phi_grid[i + 1] > c->phi_grid[i];
    for (long i = 0; i + 1 < n_v; i++) ok = ok && c->speed_grid[i + 1] > c->speed_grid[i];
    if (!ok) return fail(c, "%s: the grids must be strictly increasing%s", name, "");
    c->n_phi = (int)n_phi;
    c->n_v = (int)n_v;
    equilibrium_slopes(c, c->theta_dot, c->dphi_thd, c->dv_thd);
    equilibrium_slopes(c, c->psi_dot, c->dphi_psid, c->dv_psid);
    c->loaded = 1;
    return 1;
}

/* open path for reading as a regular file of sane size; NULL with c->msg otherwise */
static FILE *open_regular(ModelCache *c, const char *path, long *size) {
#if defined(_WIN32)
    FILE *f = fopen(path, "rb");
    struct _stat64 st;
    if (!f) return fail(c, "cannot open the gain schedule (%s): %s", strerror(errno), path),
        NULL;
    if (_fstat64(_fileno(f), &st) != 0 || (st.st_mode & _S_IFMT) != _S_IFREG) {
        fclose(f);
        return fail(c, "the gain schedule %s is not a regular file%s", path, ""), NULL;
    }
#else
    /* O_NONBLOCK: opening a FIFO does not wait for a writer (it is refused below) */
    int fd = open(path, O_RDONLY | O_NONBLOCK);
    struct stat st;
    if (fd < 0) return fail(c, "cannot open the gain schedule (%s): %s", strerror(errno), path),
        NULL;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        close(fd);
        return fail(c, "the gain schedule %s is not a regular file%s", path, ""), NULL;
    }
    FILE *f = fdopen(fd, "rb");
    if (!f) {
        close(fd);
        return fail(c, "cannot read the gain schedule (%s): %s", strerror(errno), path), NULL;
    }
#endif
    if (st.st_size < 0 || st.st_size > SCHEDULE_MAX_BYTES) {
        fclose(f);
        char lim[32];
        snprintf(lim, sizeof lim, "%ld", SCHEDULE_MAX_BYTES);
        return fail(c, "the gain schedule %s is larger than %s bytes", path, lim), NULL;
    }
    *size = (long)st.st_size;
    return f;
}

int schedule_load(ModelCache *c, const char *dir) {
    if (c->loaded) return 1;
    if (!dir) return fail(c, "no resources directory given: cannot read %s%s",
                          MODEL_RESOURCE_FILE, "");
    size_t dl = strlen(dir), fl = strlen(MODEL_RESOURCE_FILE);
    char *path = malloc(dl + fl + 2);  /* the whole path: never cut onto another one */
    if (!path) return fail(c, "out of memory reading %s%s", MODEL_RESOURCE_FILE, "");
    int sep = dl && dir[dl - 1] != '/' && dir[dl - 1] != '\\';
    memcpy(path, dir, dl);
    if (sep) path[dl] = '/';
    memcpy(path + dl + sep, MODEL_RESOURCE_FILE, fl + 1);
    long size = 0;
    FILE *f = open_regular(c, path, &size);
    char *text = f ? malloc((size_t)size + 1) : NULL;
    size_t got = text ? fread(text, 1, (size_t)size, f) : 0;
    int ok = text && got == (size_t)size && !ferror(f);
    if (f && fclose(f) != 0) ok = 0;
    if (f && !ok) fail(c, "cannot read the gain schedule %s%s", path, "");
    if (ok) {
        text[size] = 0;
        ok = schedule_parse(c, text, (size_t)size, path);
    }
    free(text);
    free(path);
    return ok;
}
