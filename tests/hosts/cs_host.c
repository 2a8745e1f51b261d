/* A small FMI 2.0 / 3.0 Co-Simulation host of the tests, in C, for Linux (dlopen) and
 * Windows (LoadLibrary; built with mingw-w64 and run under wine): the same source drives
 * an FMU's linux64 / x86_64-linux binary and its win64 / x86_64-windows binary, so the
 * tests compare the two platforms' results number for number.
 *
 *   cs_host VERSION STOP STEP TORUS_DIR CONTROLLER_DIR|- [name=value | c:name=value]...
 *
 * TORUS_DIR (and CONTROLLER_DIR, or "-" for the wheel alone) are extracted FMUs; the
 * name=value pairs are start values of the torus (c:name=value: of the controller). With a
 * controller the loop is Gauss-Seidel: the torus outputs phi, phi_dot, theta_dot, psi_dot,
 * speed to the controller's inputs of the same name, its torques to the torus, then both
 * step. Every communication point prints "t phi theta psi phi_dot theta_dot psi_dot
 * tau_steer tau_drive" (%.17g); exit 0 when every call returned OK (or Warning). */
#define __USE_MINGW_ANSI_STDIO 1
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#define PLATFORM2 "win64"
#define PLATFORM3 "x86_64-windows"
#define EXT ".dll"
static void *open_lib(const char *path) { return (void *)LoadLibraryA(path); }
static void *symbol(void *lib, const char *name) {
    return (void *)GetProcAddress((HMODULE)lib, name);
}
static const char *lib_error(void) { return "LoadLibrary failed"; }
#else
#include <dlfcn.h>
#define PLATFORM2 "linux64"
#define PLATFORM3 "x86_64-linux"
#define EXT ".so"
static void *open_lib(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(void *lib, const char *name) { return dlsym(lib, name); }
static const char *lib_error(void) { return dlerror(); }
#endif

#include "fmi2Functions.h"
#include "fmi3Functions.h"
#include "../../torus_fmu/cosim/c_loop/host_xml.h"  /* read_file, attribute: the model description */

typedef struct {
    int version;
    void *lib;
    char token[128], id[128], resources[4200];
    char *xml;
    void *c;
    fmi2InstantiateTYPE *instantiate2;
    fmi2SetupExperimentTYPE *setup2;
    fmi2EnterInitializationModeTYPE *enter_init2;
    fmi2ExitInitializationModeTYPE *exit_init2;
    fmi2SetRealTYPE *set2;
    fmi2GetRealTYPE *get2;
    fmi2DoStepTYPE *step2;
    fmi2TerminateTYPE *terminate2;
    fmi2FreeInstanceTYPE *free2;
    fmi3InstantiateCoSimulationTYPE *instantiate3;
    fmi3EnterInitializationModeTYPE *enter_init3;
    fmi3ExitInitializationModeTYPE *exit_init3;
    fmi3SetFloat64TYPE *set3;
    fmi3GetFloat64TYPE *get3;
    fmi3DoStepTYPE *step3;
    fmi3TerminateTYPE *terminate3;
    fmi3FreeInstanceTYPE *free3;
} Fmu;

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                    fmi2String category, fmi2String message, ...) {
    (void)env;
    if (status >= fmi2Warning) fprintf(stderr, "[%s] %s: %s\n", name, category, message);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                    fmi3String message) {
    (void)env;
    if (status >= fmi3Warning) fprintf(stderr, "%s: %s\n", category, message);
}

static const fmi2CallbackFunctions CALLBACKS = {logger2, calloc, free, NULL, NULL};

static int fail(const char *what, const char *detail) {
    fprintf(stderr, "cs_host: %s%s%s\n", what, detail ? ": " : "", detail ? detail : "");
    return 2;
}


static unsigned vr(const Fmu *f, const char *name) {
    char key[160], val[32];
    snprintf(key, sizeof key, " name=\"%s\"", name);
    const char *p = strstr(f->xml, key);
    if (!p || !attribute(p, "valueReference", val, sizeof val)) {
        fprintf(stderr, "cs_host: no variable %s in %s\n", name, f->id);
        exit(2);
    }
    return (unsigned)strtoul(val, NULL, 10);
}

#define SYM(field, name) \
    if (!(*(void **)&f->field = symbol(f->lib, name))) return fail("missing " name, f->id);

static int load(Fmu *f, int version, const char *dir) {
    char path[4096];
    f->version = version;
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    f->xml = read_file(path);
    if (!f->xml) return fail("cannot read", path);
    const char *cs = strstr(f->xml, "<CoSimulation");
    if (!attribute(f->xml, version == 2 ? "guid" : "instantiationToken", f->token,
                   sizeof f->token) || !cs
        || !attribute(cs, "modelIdentifier", f->id, sizeof f->id))
        return fail("no guid/instantiationToken or CoSimulation modelIdentifier", dir);
    snprintf(path, sizeof path, "%s/binaries/%s/%s" EXT, dir,
             version == 2 ? PLATFORM2 : PLATFORM3, f->id);
    f->lib = open_lib(path);
    if (!f->lib) return fail(lib_error(), path);
    if (version == 2) {   /* a file URI: file:///tmp/x or file:///Z:/tmp/x */
        snprintf(f->resources, sizeof f->resources, "file://%s%s/resources",
                 dir[0] == '/' ? "" : "/", dir);
        SYM(instantiate2, "fmi2Instantiate")
        SYM(setup2, "fmi2SetupExperiment")
        SYM(enter_init2, "fmi2EnterInitializationMode")
        SYM(exit_init2, "fmi2ExitInitializationMode")
        SYM(set2, "fmi2SetReal")
        SYM(get2, "fmi2GetReal")
        SYM(step2, "fmi2DoStep")
        SYM(terminate2, "fmi2Terminate")
        SYM(free2, "fmi2FreeInstance")
    } else {              /* a path with a trailing separator */
        snprintf(f->resources, sizeof f->resources, "%s/resources/", dir);
        SYM(instantiate3, "fmi3InstantiateCoSimulation")
        SYM(enter_init3, "fmi3EnterInitializationMode")
        SYM(exit_init3, "fmi3ExitInitializationMode")
        SYM(set3, "fmi3SetFloat64")
        SYM(get3, "fmi3GetFloat64")
        SYM(step3, "fmi3DoStep")
        SYM(terminate3, "fmi3Terminate")
        SYM(free3, "fmi3FreeInstance")
    }
    return 0;
}

/* every call below: 1 when it returned OK or Warning */
static int good(int status) { return status == 0 || status == 1; }

static int instantiate(Fmu *f, const char *name) {
    if (f->version == 2)
        f->c = f->instantiate2(name, fmi2CoSimulation, f->token, f->resources, &CALLBACKS,
                               fmi2False, fmi2False);
    else
        f->c = f->instantiate3(name, f->token, f->resources, fmi3False, fmi3False, fmi3False,
                               fmi3False, NULL, 0, NULL, logger3, NULL);
    return f->c != NULL;
}

static int set(Fmu *f, const unsigned *vrs, size_t n, const double *v) {
    return f->version == 2 ? good(f->set2(f->c, vrs, n, v))
                           : good(f->set3(f->c, vrs, n, v, n));
}

static int get(Fmu *f, const unsigned *vrs, size_t n, double *v) {
    return f->version == 2 ? good(f->get2(f->c, vrs, n, v)) : good(f->get3(f->c, vrs, n, v, n));
}

static int initialize(Fmu *f) {
    if (f->version == 2)
        return good(f->setup2(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0))
            && good(f->enter_init2(f->c)) && good(f->exit_init2(f->c));
    return good(f->enter_init3(f->c, fmi3False, 0.0, 0.0, fmi3False, 0.0))
        && good(f->exit_init3(f->c));
}

static int step(Fmu *f, double t, double h) {
    if (f->version == 2) return good(f->step2(f->c, t, h, fmi2True));
    fmi3Boolean ev, term, early;
    fmi3Float64 last;
    return good(f->step3(f->c, t, h, fmi3True, &ev, &term, &early, &last)) && !term;
}

static void finish(Fmu *f) {
    if (f->version == 2) { f->terminate2(f->c); f->free2(f->c); }
    else { f->terminate3(f->c); f->free3(f->c); }
}

int main(int argc, char **argv) {
    if (argc < 6) {
        fprintf(stderr, "usage: %s VERSION STOP STEP TORUS_DIR CONTROLLER_DIR|- "
                "[name=value | c:name=value]...\n", argv[0]);
        return 2;
    }
    int version = atoi(argv[1]);
    double stop = atof(argv[2]), h = atof(argv[3]);
    int loop = strcmp(argv[5], "-") != 0;
    Fmu t = {0}, c = {0};
    if (load(&t, version, argv[4]) || (loop && load(&c, version, argv[5]))) return 2;
    if (!instantiate(&t, "torus") || (loop && !instantiate(&c, "controller")))
        return fail("instantiation failed", NULL);
    for (int i = 6; i < argc; i++) {
        char name[128];
        const char *eq = strchr(argv[i], '=');
        int ctrl = strncmp(argv[i], "c:", 2) == 0;
        const char *from = argv[i] + (ctrl ? 2 : 0);
        if (!eq || (size_t)(eq - from) >= sizeof name || (ctrl && !loop))
            return fail("bad start value", argv[i]);
        memcpy(name, from, (size_t)(eq - from));
        name[eq - from] = 0;
        Fmu *f = ctrl ? &c : &t;
        unsigned r = vr(f, name);
        double v = atof(eq + 1);
        if (!set(f, &r, 1, &v)) return fail("start value refused", argv[i]);
    }
    if (!initialize(&t) || (loop && !initialize(&c))) return fail("initialization failed", NULL);
    const char *meas[5] = {"phi", "phi_dot", "theta_dot", "psi_dot", "speed"};
    const char *shown[6] = {"phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot"};
    unsigned t_out[5], c_in[5], t_tau[2], c_tau[2], t_show[6];
    for (int i = 0; i < 6; i++) t_show[i] = vr(&t, shown[i]);
    t_tau[0] = vr(&t, "tau_steer"); t_tau[1] = vr(&t, "tau_drive");
    if (loop) {
        for (int i = 0; i < 5; i++) { t_out[i] = vr(&t, meas[i]); c_in[i] = vr(&c, meas[i]); }
        c_tau[0] = vr(&c, "tau_steer"); c_tau[1] = vr(&c, "tau_drive");
    }
    long n = (long)llround(stop / h);
    int ok = 1;
    double y[6], u[2] = {0.0, 0.0}, m[5];
    for (long k = 0; k <= n && ok; k++) {
        double time = (double)k * h;
        if (loop)
            ok = get(&t, t_out, 5, m) && set(&c, c_in, 5, m) && get(&c, c_tau, 2, u)
                && set(&t, t_tau, 2, u);
        ok = ok && get(&t, t_show, 6, y);
        if (!ok) break;
        printf("%.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", time, y[0], y[1],
               y[2], y[3], y[4], y[5], u[0], u[1]);
        if (k < n) ok = step(&t, time, h) && (!loop || step(&c, time, h));
    }
    finish(&t);
    if (loop) finish(&c);
    free(t.xml);
    free(c.xml);
    if (!ok) return fail("a call failed", NULL);
    return 0;
}
