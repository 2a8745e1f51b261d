/* BenchTrivial: the cheapest FMU the shared layer can make -- one input u, one state x
 * that is also the one output, dx/dt = u - x (exact step in Co-Simulation). It measures
 * the cost floor of a native FMU of this project in `torus-fmu bench`. */
#include <math.h>
#include <string.h>

#include "layer.h"

void model_free(Instance *in) { (void)in; }
void model_defaults(Instance *in) { (void)in; }
Status model_initialize(Instance *in) { (void)in; return S_OK; }

void model_outputs(Instance *in) { in->s.v[VR_der_x] = in->s.v[VR_u] - in->s.v[VR_x]; }

Status model_do_step(Instance *in, double t0, double t1) {
    double u = in->s.v[VR_u];
    in->s.v[VR_x] = u + (in->s.v[VR_x] - u) * exp(-(t1 - t0));
    return S_OK;
}

Status model_restored(Instance *in) { (void)in; return S_OK; }
const char *model_state_problem(const Instance *in, const FmuState *s, char *buf,
                                size_t len) {
    (void)in; (void)len;
    return isfinite(s->v[VR_x]) ? NULL : strcpy(buf, "x is not finite");
}
void model_get_states(Instance *in, double x[]) { x[0] = in->s.v[VR_x]; }
void model_set_states(Instance *in, const double x[]) { in->s.v[VR_x] = x[0]; }
void model_derivatives(Instance *in, double dx[]) { dx[0] = in->s.v[VR_u] - in->s.v[VR_x]; }
void model_indicators(Instance *in, double z[]) { (void)in; (void)z; }
Status model_event(Instance *in, int *terminate) {
    (void)in;
    *terminate = 0;
    return S_OK;
}
