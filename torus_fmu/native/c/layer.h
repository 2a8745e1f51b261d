/* The shared FMI layer of the project's native FMUs (FMI 2.0 and 3.0, Model Exchange and
 * Co-Simulation): the instance, the variable table, the call-state table, logging and
 * FMU states. fmi2.c and fmi3.c map the FMI API onto it; each model's model.c supplies
 * the physics through the model_* functions below. config.h (generated from the
 * project's Python Var tables) declares the value references and the variable table. */
#ifndef LAYER_H
#define LAYER_H

#include <stddef.h>

#include "config.h"
#include "model.h"

#ifndef MODEL_NEEDS_RESOURCES
#define MODEL_NEEDS_RESOURCES 0   /* model.h: 1 when Instantiate needs the resources folder */
#endif

/* FMI statuses; S_REFUSED (model_do_step only): refused up front, state and phase kept */
typedef enum { S_OK = 0, S_WARNING = 1, S_DISCARD = 2, S_ERROR = 3, S_FATAL = 4, S_REFUSED = 10
} Status;

/* variable kinds (what may be set when) */
enum { KIND_PARAMETER, KIND_INPUT, KIND_STATE, KIND_OUTPUT, KIND_LOCAL };
/* FMI types: every value lives as a double in FmuState.v (a Boolean as 0.0 or 1.0) */
enum { T_REAL, T_BOOLEAN };

typedef struct {
    const char *name;
    int kind;
    int type;
    double start;
    /* the values the FMU accepts (from the Var's check): lo < v (lo_open) or lo <= v, ... */
    int has_lo, lo_open, has_hi, hi_open;
    double lo, hi;
    const char *check_message;   /* the Python check's message for a refused value (for a
                                  * calculated state output: which parameter to set) */
} VarInfo;

extern const VarInfo VARS[N_VARS];

/* lifecycle phases (one bit each, for the call-state table) */
enum {
    P_INSTANTIATED = 1 << 0,
    P_INIT = 1 << 1,
    P_STEP = 1 << 2,        /* CS: step complete (FMI 3: step mode) */
    P_EVENT = 1 << 3,       /* ME: event mode */
    P_CONT = 1 << 4,        /* ME: continuous-time mode */
    P_STEP_FAILED = 1 << 5, /* CS: a step ended at a terminal event (fmi2Discard) */
    P_TERMINATED = 1 << 6,  /* after fmi2Terminate */
    P_ERROR = 1 << 7,
    P_FATAL = 1 << 8,
};

/* the FMI functions of the call-state table */
typedef enum {
    F_GET, F_SET, F_SETUP, F_ENTER_INIT, F_EXIT_INIT, F_DO_STEP, F_TERMINATE, F_RESET,
    F_GET_STATE, F_SET_STATE, F_STATUS, F_ENTER_EVENT, F_NEW_DISCRETE, F_ENTER_CONT,
    F_COMPLETED_STEP, F_SET_TIME, F_SET_STATES, F_GET_DERIVATIVES, F_GET_INDICATORS,
    F_GET_STATES, F_GET_NOMINALS, F_DEBUG_LOGGING, F_N
} FmiFunction;

/* log categories (as in modelDescription.xml, torus_fmu.fmu.base.LOG_CATEGORIES) */
enum { LOG_EVENTS, LOG_WARNING, LOG_DISCARD, LOG_ERROR, LOG_FATAL, LOG_ALL, LOG_N };
extern const char *LOG_CATEGORY_NAMES[LOG_N];

/* everything an FMU state holds: plain data, copied byte for byte */
typedef struct {
    unsigned phase;
    double time;
    double v[N_VARS];
    int outputs_dirty;
    int tolerance_defined;
    double tolerance;
    double last_successful_time;
    int terminated;              /* a terminal event ended the simulation */
    /* 1: the last value set for this variable was refused (or, before initialization
     * ends, a state output was set); it blocks ExitInitializationMode / DoStep until a
     * valid value of the same variable is set (FmuSlaveBase's rule) or the FMU is reset */
    unsigned char refused[N_VARS];
    int n_refused;               /* how many of refused[] are set */
    ModelData m;
} FmuState;

struct Instance;
typedef void (*Emit)(struct Instance *in, Status status, const char *category,
                     const char *message);

typedef struct Instance {
    FmuState s;
    int fmi_version;             /* 2 or 3 */
    int model_exchange;          /* 1: ME, 0: CS */
    int early_return_allowed;    /* FMI 3 CS */
    char *name;
    char *resources;             /* resource directory as a file system path (or NULL) */
    void *env;
    void *logger;                /* the importer's callback (type per FMI version) */
    Emit emit;
    int logging_on;
    int categories[LOG_N];
    ModelCache cache;            /* derived from the parameters; rebuilt after a state set */
} Instance;

/* ---------------------------------------------------------------- layer.c */
Instance *layer_new(const char *name, const char *token, const char *resources, int me,
                    int fmi_version, int logging_on, void *env, void *logger, Emit emit);
void layer_free(Instance *in);
void layer_log(Instance *in, Status status, int category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
/* x as Python's repr(float) writes it (messages identical to the pythonfmu FMU's) */
const char *py_repr(double x, char buf[32]);
/* check that `function` may be called now; logs and returns S_ERROR otherwise */
Status layer_allowed(Instance *in, FmiFunction f, const char *function);
Status layer_set_debug_logging(Instance *in, const char *function, int on, size_t n,
                               const char *const cats[]);
void layer_reset(Instance *in);
/* Get/Set of the variables of one FMI type (T_REAL, T_BOOLEAN), values as doubles;
 * `function` names the FMI call in messages */
Status layer_get(Instance *in, int type, const char *function, const unsigned vr[], size_t n,
                 double value[]);
Status layer_set(Instance *in, int type, const char *function, const unsigned vr[], size_t n,
                 const double value[]);
/* Get/Set of Boolean variables in the FMI version's own Boolean type, `width` bytes each
 * (sizeof(fmi2Boolean) = sizeof(int), or sizeof(fmi3Boolean) = sizeof(bool)); a Set is all
 * or nothing, so it takes at most LAYER_BOOLEAN_CHUNK values per call */
#define LAYER_BOOLEAN_CHUNK 64
Status layer_get_booleans(Instance *in, const char *function, const unsigned vr[], size_t n,
                          void *values, size_t width);
Status layer_set_booleans(Instance *in, const char *function, const unsigned vr[], size_t n,
                          const void *values, size_t width);
Status layer_enter_init(Instance *in, int tolerance_defined, double tolerance,
                        double start_time);
Status layer_exit_init(Instance *in);
/* CS: one communication step; *event_time: the time a terminal event stopped it */
Status layer_do_step(Instance *in, double t, double h, int *terminal);
/* FMU states */
Status layer_get_state(Instance *in, void **state);
Status layer_set_state(Instance *in, const void *state);
Status layer_free_state(Instance *in, void **state);
size_t layer_serialized_size(void);
Status layer_serialized_size_of(Instance *in, const void *state, size_t *size);
Status layer_serialize(Instance *in, const void *state, char *buf, size_t size);
Status layer_deserialize(Instance *in, const char *buf, size_t size, void **state);
/* NULL when variable vr may hold x (the range a set call checks), else why not */
const char *layer_value_problem(unsigned vr, double x);
/* NULL when s is a state this instance could have produced, else why not (in buf) */
const char *layer_state_problem(const Instance *in, const FmuState *s, char *buf, size_t len);
/* ME */
Status layer_set_time(Instance *in, double t);
Status layer_set_states(Instance *in, const double x[], size_t n);
Status layer_get_states(Instance *in, double x[], size_t n);
Status layer_get_derivatives(Instance *in, double dx[], size_t n);
Status layer_get_indicators(Instance *in, double z[], size_t n);
Status layer_event_update(Instance *in, const char *function, int *terminate);
/* the shapes the FMI 2.0 and 3.0 wrappers share (`function` names the call in messages) */
int layer_null(Instance *in, const void *p, const char *function, const char *what);
Status layer_no_variables(Instance *in, size_t n, const char *function);
Status layer_unsupported(Instance *in, const char *function, const char *why);
/* Get{Directional,Adjoint}Derivative's checks the models share (the state machine, not
 * before Initialization Mode, no NULL array with a non-zero length): 1 when refused
 * (logged) */
int layer_directional_refused(Instance *in, const char *function, const unsigned unknowns[],
                              size_t n_unknown, const unsigned knowns[], size_t n_known,
                              const double seed[], const double sensitivity[], int adjoint);
/* sensitivity = J seed, or (adjoint) J^T seed, for the unknowns' rows and the knowns'
 * columns of a model's Jacobian, J(i, k) = J[i * row_stride + k * col_stride] with
 * n_rows x n_cols <= LAYER_MAX_JACOBIAN entries; row(in, vr) and col(in, vr) give the
 * indices (every one already checked valid) */
#define LAYER_MAX_JACOBIAN 64
void layer_directional_product(Instance *in, const double *J, int n_rows, int n_cols,
                               int row_stride, int col_stride,
                               int (*row)(Instance *, unsigned), int (*col)(Instance *, unsigned),
                               const unsigned unknowns[], size_t n_unknown,
                               const unsigned knowns[], size_t n_known, const double seed[],
                               double sensitivity[], int adjoint);
Status layer_enter_phase(Instance *in, FmiFunction f, const char *function, unsigned phase);
Status layer_reset_call(Instance *in, const char *function);
/* CompletedIntegratorStep: its two out-flags (`width` bytes each: the FMI Boolean) */
Status layer_completed_step(Instance *in, const char *function, void *enter_event,
                            void *terminate, size_t width);
Status layer_get_nominals(Instance *in, const char *function, double x[], size_t n);
Status layer_get_count(Instance *in, const char *function, size_t *out, size_t value);

/* ---------------------------------------------------------------- model.c */
/* model data after the start values are set (fmi*Instantiate, fmi*Reset) */
void model_defaults(Instance *in);
/* validate the parameters and start values, prepare stepping (exit initialization);
 * returns S_OK or S_ERROR with a logged message */
Status model_initialize(Instance *in);
/* compute the calculated outputs into in->s.v (from the start values before
 * initialization ends, when they are valid) */
void model_outputs(Instance *in);
/* CS: integrate [t0, t1]; S_OK, S_DISCARD (terminal event: in->s.time = event time,
 * outputs at the event) or S_ERROR (failed: state of t0 kept) */
Status model_do_step(Instance *in, double t0, double t1);
/* release what the model allocated in the cache (fmi*FreeInstance) */
void model_free(Instance *in);
/* after an FMU state was restored: rebuild the cache for its parameters */
Status model_restored(Instance *in);
/* the model's part of validating an FMU state before it is restored (layer_state_problem
 * checked the layer's fields and the parameters' and inputs' ranges): NULL, or why the
 * state is not one this FMU could have produced (written to buf) */
const char *model_state_problem(const Instance *in, const FmuState *s, char *buf, size_t len);
/* ME (N_STATES continuous states, N_EVENT_INDICATORS indicators) */
void model_get_states(Instance *in, double x[]);
void model_set_states(Instance *in, const double x[]);
void model_derivatives(Instance *in, double dx[]);
void model_indicators(Instance *in, double z[]);
/* ME event (NewDiscreteStates): *terminate = 1 when the simulation must terminate (a
 * terminal event); returns the call's status (S_WARNING when a warning was logged) */
Status model_event(Instance *in, int *terminate);
/* exact directional (adjoint = 0) or adjoint (adjoint = 1) derivatives of the unknowns
 * with respect to the knowns, times seed (models with PROVIDES_DIRECTIONAL_DERIVATIVES:
 * RollingTorus/jacobian.c, SteeringController/model.c); function names the FMI call in
 * messages */
Status model_directional(Instance *in, const char *function, const unsigned unknowns[],
                         size_t n_unknown, const unsigned knowns[], size_t n_known,
                         const double seed[], double sensitivity[], int adjoint);

#endif
