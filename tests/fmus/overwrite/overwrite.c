/* First-order plant whose actuator is overwritten while a Boolean input is true. */
#include <math.h>

#include "model.h"

#define V (m->v)

/* What u_ove does while not activated: nothing, up to a leak (numerical noise). */
static double leak(const Model *m) {
    return m->v[VR_u_ove_activate] != 0 ? 0.0 : m->v[VR_leak] * m->v[VR_u_ove];
}

static double actuator(const Model *m) {
    const double *v = m->v;
    return v[VR_u_ove_activate] != 0 ? v[VR_u_ove] : v[VR_u_int] + v[VR_u_f32] + v[VR_u_i32];
}

int model_initialize(Model *m, double time, char *msg, size_t msg_size) {
    (void)time;
    REQUIRE(V[VR_T] > 0, "time constant T = %g s must be positive", V[VR_T]);
    V[VR_x] = V[VR_K] * actuator(m) + leak(m) + V[VR_d];
    return 0;
}

void model_evaluate(Model *m, double time) {
    (void)time;
    V[VR_der_x] = (V[VR_K] * actuator(m) + leak(m) + V[VR_d] - V[VR_x]) / V[VR_T];
    V[VR_y] = V[VR_y_offset] + V[VR_x];
    V[VR_y_f32] = (float)V[VR_y];
    V[VR_y_i32] = round(V[VR_y]);
}

int model_record_inputs(Model *m, double time) {
    (void)m;
    (void)time;
    return 0;
}
