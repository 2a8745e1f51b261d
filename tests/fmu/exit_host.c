/* A minimal non-Python FMI 2.0 co-simulation host (tests/fmu/test_exit.py).
 *
 *   exit_host STEPS BINARY RESOURCE_URI GUID INSTANCES [BINARY RESOURCE_URI GUID INSTANCES]...
 *
 * For each FMU: load the binary, instantiate INSTANCES instances, set up, initialize and
 * take STEPS steps of 10 ms in each, then terminate and free all but the last instance
 * (a host may forget one), and return from main normally (exit() runs the exit
 * handlers and library destructors). Exit status 0 when every call returned fmi2OK.
 * pythonfmu FMUs need libpython preloaded (LD_PRELOAD) and PYTHONHOME. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef int fmi2Status;
typedef int fmi2Boolean;
typedef double fmi2Real;
typedef struct {
    void (*logger)(fmi2ComponentEnvironment, const char *, fmi2Status, const char *,
                   const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(const char *, int, const char *, const char *,
                                     const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real,
                                      fmi2Boolean, fmi2Real);
typedef fmi2Status (*OneArg)(fmi2Component);
typedef void (*FreeInstance)(fmi2Component);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);

static void logger(fmi2ComponentEnvironment env, const char *name, fmi2Status status,
                   const char *category, const char *message, ...) {
    (void)env;
    if (status > 1) {
        va_list ap;
        va_start(ap, message);
        fprintf(stderr, "[%s %d %s] ", name, status, category);
        vfprintf(stderr, message, ap);
        fputc('\n', stderr);
        va_end(ap);
    }
}

static void *sym(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "missing %s\n", name);
        exit(3);
    }
    return p;
}

int main(int argc, char **argv) {
    static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    int failures = 0;
    if (argc < 6 || (argc - 2) % 4 != 0) {
        fprintf(stderr, "usage: %s STEPS (BINARY URI GUID INSTANCES)...\n", argv[0]);
        return 2;
    }
    int steps = atoi(argv[1]);
    for (int a = 2; a < argc; a += 4) {
        void *lib = dlopen(argv[a], RTLD_NOW | RTLD_LOCAL);
        if (!lib) {
            fprintf(stderr, "%s\n", dlerror());
            return 3;
        }
        Instantiate inst = (Instantiate)sym(lib, "fmi2Instantiate");
        SetupExperiment setup = (SetupExperiment)sym(lib, "fmi2SetupExperiment");
        OneArg enter = (OneArg)sym(lib, "fmi2EnterInitializationMode");
        OneArg leave = (OneArg)sym(lib, "fmi2ExitInitializationMode");
        OneArg terminate = (OneArg)sym(lib, "fmi2Terminate");
        DoStep step = (DoStep)sym(lib, "fmi2DoStep");
        FreeInstance release = (FreeInstance)sym(lib, "fmi2FreeInstance");
        int n = atoi(argv[a + 3]);
        fmi2Component c[16];
        if (n < 1 || n > 16) return 2;
        for (int i = 0; i < n; i++) {
            char name[32];
            snprintf(name, sizeof name, "c%d", i);
            c[i] = inst(name, 1, argv[a + 2], argv[a + 1], &cb, 0, 1);
            if (!c[i]) {
                fprintf(stderr, "fmi2Instantiate failed\n");
                return 4;
            }
            failures += setup(c[i], 0, 0.0, 0.0, 0, 0.0) != 0;
            failures += enter(c[i]) != 0;
            failures += leave(c[i]) != 0;
        }
        for (int k = 0; k < steps; k++)
            for (int i = 0; i < n; i++) failures += step(c[i], 0.01 * k, 0.01, 1) != 0;
        for (int i = 0; i < n - 1; i++) {
            failures += terminate(c[i]) != 0;
            release(c[i]);
        }
        /* the last instance is left unfreed; the library stays loaded */
    }
    printf("done, %d failed calls\n", failures);
    return failures ? 1 : 0;
}
