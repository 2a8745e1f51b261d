/* A small FMI 2.0 Co-Simulation master in C (no Python): the closed loop of the native
 * RollingTorus and SteeringController FMUs, written against the FMI standard headers.
 * It shows what a C master needs -- dlopen the binary, read the GUID and value
 * references from modelDescription.xml, instantiate, initialize, exchange, step.
 *
 *   closed_loop TORUS_DIR CONTROLLER_DIR phi0 theta_dot0 psi_dot0 phi_ref speed_ref
 *               duration step hold_from
 *
 * TORUS_DIR and CONTROLLER_DIR are the extracted FMUs. Gauss-Seidel coupling: the torus
 * outputs (phi, phi_dot, theta_dot, psi_dot, speed) go to the controller's inputs of the
 * same name, its torques to the torus, then both step. Prints one line of key=value
 * results (largest |phi - phi_ref| after hold_from, wall and CPU time); exit 0 when every call
 * returned fmi2OK (or a fmi2Warning) and the loop ran to the end. Build:
 *   cc -O2 -I<dir with fmi2Functions.h> closed_loop.c -ldl -o closed_loop */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"
#include "host_xml.h"  /* read_file, attribute: the model description */

typedef struct {
    void *lib;
    char guid[128], id[128], resources[4200];
    char *xml;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
} Fmu;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    if (status >= fmi2Warning) fprintf(stderr, "[%s] %s: %s\n", name, category, message);
}

static int fail(const char *what) {
    fprintf(stderr, "closed_loop: %s\n", what);
    return 2;
}


static fmi2ValueReference vr(const Fmu *f, const char *name) {
    char key[128], val[32];
    snprintf(key, sizeof key, "name=\"%s\"", name);
    const char *p = strstr(f->xml, key);
    if (!p || !attribute(p, "valueReference", val, sizeof val)) {
        fprintf(stderr, "closed_loop: no variable %s in %s\n", name, f->id);
        exit(2);
    }
    return (fmi2ValueReference)strtoul(val, NULL, 10);
}

static int load(Fmu *f, const char *dir) {
    char path[4096];
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    f->xml = read_file(path);
    if (!f->xml) return fail("cannot read modelDescription.xml");
    const char *cs = strstr(f->xml, "<CoSimulation");
    if (!attribute(f->xml, "guid", f->guid, sizeof f->guid) || !cs
        || !attribute(cs, "modelIdentifier", f->id, sizeof f->id))
        return fail("no guid or CoSimulation modelIdentifier");
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, f->id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) return fail(dlerror());
    snprintf(f->resources, sizeof f->resources, "file://%s/resources", dir);
#define SYM(field, name) \
    if (!(*(void **)&f->field = dlsym(f->lib, name))) return fail("missing " name);
    SYM(instantiate, "fmi2Instantiate")
    SYM(setup, "fmi2SetupExperiment")
    SYM(enter_init, "fmi2EnterInitializationMode")
    SYM(exit_init, "fmi2ExitInitializationMode")
    SYM(set_real, "fmi2SetReal")
    SYM(get_real, "fmi2GetReal")
    SYM(do_step, "fmi2DoStep")
    SYM(terminate, "fmi2Terminate")
    SYM(free_instance, "fmi2FreeInstance")
    return 0;
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

static int ok(fmi2Status s) { return s == fmi2OK || s == fmi2Warning; }

int main(int argc, char **argv) {
    if (argc != 11) {
        fprintf(stderr, "usage: %s TORUS_DIR CONTROLLER_DIR phi0 theta_dot0 psi_dot0 phi_ref "
                "speed_ref duration step hold_from\n", argv[0]);
        return 2;
    }
    double phi0 = atof(argv[3]), thd0 = atof(argv[4]), psid0 = atof(argv[5]);
    double phi_ref = atof(argv[6]), speed_ref = atof(argv[7]);
    double duration = atof(argv[8]), h = atof(argv[9]), hold = atof(argv[10]);
    Fmu t = {0}, c = {0};
    if (load(&t, argv[1]) || load(&c, argv[2])) return 2;
    t.c = t.instantiate("torus", fmi2CoSimulation, t.guid, t.resources, &CALLBACKS, fmi2False,
                        fmi2False);
    c.c = c.instantiate("controller", fmi2CoSimulation, c.guid, c.resources, &CALLBACKS,
                        fmi2False, fmi2False);
    if (!t.c || !c.c) return fail("instantiation failed");
    const char *meas[5] = {"phi", "phi_dot", "theta_dot", "psi_dot", "speed"};
    fmi2ValueReference t_out[5], c_in[5], t_tau[2], c_tau[2], t_start[3], c_ref[2];
    for (int i = 0; i < 5; i++) { t_out[i] = vr(&t, meas[i]); c_in[i] = vr(&c, meas[i]); }
    t_tau[0] = vr(&t, "tau_steer"); t_tau[1] = vr(&t, "tau_drive");
    c_tau[0] = vr(&c, "tau_steer"); c_tau[1] = vr(&c, "tau_drive");
    t_start[0] = vr(&t, "phi_start"); t_start[1] = vr(&t, "theta_dot_start");
    t_start[2] = vr(&t, "psi_dot_start");
    c_ref[0] = vr(&c, "phi_ref"); c_ref[1] = vr(&c, "speed_ref");
    double x0[3] = {phi0, thd0, psid0}, refs[2] = {phi_ref, speed_ref};
    int good = ok(t.setup(t.c, fmi2False, 0.0, 0.0, fmi2False, 0.0))
        && ok(c.setup(c.c, fmi2False, 0.0, 0.0, fmi2False, 0.0))
        && ok(t.set_real(t.c, t_start, 3, x0)) && ok(c.set_real(c.c, c_ref, 2, refs))
        && ok(t.enter_init(t.c)) && ok(c.enter_init(c.c))
        && ok(t.exit_init(t.c)) && ok(c.exit_init(c.c));
    if (!good) return fail("initialization failed");
    struct timespec w0, w1, c0, c1;
    clock_gettime(CLOCK_MONOTONIC, &w0);
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
    double y[5], u[2], max_err = 0.0, time = 0.0;
    long n = (long)llround(duration / h);
    for (long k = 0; k < n && good; k++) {
        good = ok(t.get_real(t.c, t_out, 5, y)) && ok(c.set_real(c.c, c_in, 5, y))
            && ok(c.get_real(c.c, c_tau, 2, u)) && ok(t.set_real(t.c, t_tau, 2, u))
            && ok(t.do_step(t.c, time, h, fmi2True)) && ok(c.do_step(c.c, time, h, fmi2True));
        time = (double)(k + 1) * h;
        if (good && time >= hold - 1e-12) {
            good = ok(t.get_real(t.c, t_out, 1, y));
            if (fabs(y[0] - phi_ref) > max_err) max_err = fabs(y[0] - phi_ref);
        }
    }
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
    clock_gettime(CLOCK_MONOTONIC, &w1);
    double wall = (double)(w1.tv_sec - w0.tv_sec) + 1e-9 * (double)(w1.tv_nsec - w0.tv_nsec);
    double cpu = (double)(c1.tv_sec - c0.tv_sec) + 1e-9 * (double)(c1.tv_nsec - c0.tv_nsec);
    t.terminate(t.c);
    c.terminate(c.c);
    t.free_instance(t.c);
    c.free_instance(c.c);
    dlclose(t.lib);
    dlclose(c.lib);
    free(t.xml);
    free(c.xml);
    printf("steps=%ld end_time=%.17g max_roll_error_deg=%.6g wall_s=%.6g cpu_s=%.6g "
           "real_time_fraction=%.6g cpu_real_time_fraction=%.6g ok=%d\n", n, time,
           max_err * 180.0 / 3.14159265358979323846, wall, cpu, wall / duration,
           cpu / duration, good);
    return good ? 0 : 1;
}
