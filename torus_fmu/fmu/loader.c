/* The Linux binary of the project's pythonfmu FMUs: a loader in front of pythonfmu's own
 * binary, so that a host without Python (fmusim, the FMU Compliance Checker, libcosim's C
 * library, a C master) loads the FMU with an empty environment.
 *
 * pythonfmu's binary (shipped beside this one as libpythonfmu-export.so) runs the model in
 * the CPython interpreter of the process but does not link libpython. Before it is loaded,
 * this library
 *   1. looks for an interpreter already in the process (a Python host such as fmpy or
 *      libcosimpy: Py_IsInitialized is a global symbol) and then changes nothing;
 *   2. otherwise opens the libpython the FMU was built with (loader_config.h) with
 *      RTLD_GLOBAL: extension modules (math, ...) need its symbols global, which a
 *      DT_NEEDED entry of a library opened RTLD_LOCAL would not give;
 *   3. starts the interpreter with the home of that installation (PYTHONHOME for the call
 *      only, when the host has not set it; without it the interpreter cannot find its
 *      standard library from a host's executable) and without signal handlers (the host
 *      keeps its SIGINT), then releases the GIL, as a Python host would have it;
 *   4. opens pythonfmu's binary and forwards every FMI call to it unchanged.
 * Where that Python is missing, fmi2Instantiate returns NULL with a message through the
 * host's logger (and on stderr) instead of a crash. Written for this project (not derived
 * from pythonfmu's code). */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"
#include "loader_config.h" /* LOADER_LIBPYTHON, LOADER_HOME, LOADER_LANDMARK, LOADER_PYTHON */

#define REAL_BINARY "libpythonfmu-export.so"

static pthread_once_t once = PTHREAD_ONCE_INIT;
static void *real;               /* pythonfmu's binary, NULL when it could not be loaded */
static char why[2048];           /* why not */

static void load(void) {
    Dl_info info;
    if (!dladdr((void *)&load, &info) || !info.dli_fname) {
        snprintf(why, sizeof why, "cannot find the FMU binary's own path (dladdr failed)");
        return;
    }
    char path[4096];
    const char *slash = strrchr(info.dli_fname, '/');
    size_t dir = slash ? (size_t)(slash - info.dli_fname) + 1 : 0;
    if (dir + sizeof REAL_BINARY > sizeof path) {
        snprintf(why, sizeof why, "the FMU's path is too long");
        return;
    }
    memcpy(path, info.dli_fname, dir);
    memcpy(path + dir, REAL_BINARY, sizeof REAL_BINARY);

    int (*is_initialized)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (!is_initialized) {
        void *py = dlopen(LOADER_LIBPYTHON, RTLD_NOW | RTLD_GLOBAL);
        if (!py) {
            snprintf(why, sizeof why, "this FMU runs its model in Python %s, built with %s: "
                     "cannot load %s (%s); install that Python there, or use the model's "
                     "native FMU (no Python needed)", LOADER_VERSION, LOADER_PYTHON,
                     LOADER_LIBPYTHON, dlerror());
            return;
        }
        is_initialized = (int (*)(void))dlsym(py, "Py_IsInitialized");
        void (*initialize)(int) = (void (*)(int))dlsym(py, "Py_InitializeEx");
        void *(*save_thread)(void) = (void *(*)(void))dlsym(py, "PyEval_SaveThread");
        if (!is_initialized || !initialize || !save_thread) {
            snprintf(why, sizeof why, "%s is not a CPython library (no Py_InitializeEx)",
                     LOADER_LIBPYTHON);
            return;
        }
        if (!is_initialized()) {
            const char *home = getenv("PYTHONHOME");
            if (!home && access(LOADER_LANDMARK, R_OK) != 0) {
                /* the interpreter would abort the process without its standard library */
                snprintf(why, sizeof why, "this FMU runs its model in Python %s (%s): its "
                         "standard library %s is missing; reinstall that Python, or set "
                         "PYTHONHOME to an installation of the same version", LOADER_VERSION,
                         LOADER_PYTHON, LOADER_LANDMARK);
                return;
            }
            if (!home) setenv("PYTHONHOME", LOADER_HOME, 1);
            initialize(0);
            if (!home) unsetenv("PYTHONHOME");
            save_thread();   /* the GIL is taken per call (PyGILState_Ensure) */
        }
    }
    real = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!real) snprintf(why, sizeof why, "cannot load pythonfmu's binary: %s", dlerror());
}

/* pythonfmu's function `name`, NULL when it is not there */
static void *fn(const char *name) {
    pthread_once(&once, load);
    return real ? dlsym(real, name) : NULL;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    fmi2InstantiateTYPE *f = (fmi2InstantiateTYPE *)fn("fmi2Instantiate");
    if (f) return f(instanceName, fmuType, guid, resources, functions, visible, loggingOn);
    fprintf(stderr, "%s: %s\n", instanceName ? instanceName : "FMU", why);
    if (functions && functions->logger)
        functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal,
                          "logStatusFatal", "%s", why);
    return NULL;
}

void fmi2FreeInstance(fmi2Component c) {
    fmi2FreeInstanceTYPE *f = (fmi2FreeInstanceTYPE *)fn("fmi2FreeInstance");
    if (f) f(c);
}

/* the other functions: forwarded; without pythonfmu's binary there is no instance */
#define FORWARD(name, params, args)                                                       \
    fmi2Status name params {                                                              \
        name##TYPE *f = (name##TYPE *)fn(#name);                                           \
        return f ? f args : fmi2Error;                                                    \
    }

typedef const fmi2ValueReference VRS[];
FORWARD(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n,
                              const fmi2String cats[]), (c, on, n, cats))
FORWARD(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol,
                              fmi2Real start, fmi2Boolean stopDef, fmi2Real stop),
        (c, tolDef, tol, start, stopDef, stop))
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2Terminate, (fmi2Component c), (c))
FORWARD(fmi2Reset, (fmi2Component c), (c))
FORWARD(fmi2GetReal, (fmi2Component c, VRS vr, size_t n, fmi2Real v[]), (c, vr, n, v))
FORWARD(fmi2GetInteger, (fmi2Component c, VRS vr, size_t n, fmi2Integer v[]), (c, vr, n, v))
FORWARD(fmi2GetBoolean, (fmi2Component c, VRS vr, size_t n, fmi2Boolean v[]), (c, vr, n, v))
FORWARD(fmi2GetString, (fmi2Component c, VRS vr, size_t n, fmi2String v[]), (c, vr, n, v))
FORWARD(fmi2SetReal, (fmi2Component c, VRS vr, size_t n, const fmi2Real v[]), (c, vr, n, v))
FORWARD(fmi2SetInteger, (fmi2Component c, VRS vr, size_t n, const fmi2Integer v[]),
        (c, vr, n, v))
FORWARD(fmi2SetBoolean, (fmi2Component c, VRS vr, size_t n, const fmi2Boolean v[]),
        (c, vr, n, v))
FORWARD(fmi2SetString, (fmi2Component c, VRS vr, size_t n, const fmi2String v[]),
        (c, vr, n, v))
FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))
FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *size),
        (c, s, size))
FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte out[],
                                size_t size), (c, s, out, size))
FORWARD(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte in[], size_t size,
                                  fmi2FMUstate *s), (c, in, size, s))
FORWARD(fmi2GetDirectionalDerivative, (fmi2Component c, VRS unknown, size_t nu, VRS known,
                                       size_t nk, const fmi2Real dv[], fmi2Real df[]),
        (c, unknown, nu, known, nk, dv, df))
FORWARD(fmi2SetRealInputDerivatives, (fmi2Component c, VRS vr, size_t n,
                                      const fmi2Integer order[], const fmi2Real v[]),
        (c, vr, n, order, v))
FORWARD(fmi2GetRealOutputDerivatives, (fmi2Component c, VRS vr, size_t n,
                                       const fmi2Integer order[], fmi2Real v[]),
        (c, vr, n, order, v))
FORWARD(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior),
        (c, t, h, noPrior))
FORWARD(fmi2CancelStep, (fmi2Component c), (c))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Status *v), (c, s, v))
FORWARD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Real *v), (c, s, v))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Integer *v),
        (c, s, v))
FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v),
        (c, s, v))
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind s, fmi2String *v),
        (c, s, v))
