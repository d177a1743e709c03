/* First-order plant, started steady: T dx/dt = K u + d - x, y = y_offset + x. */
#include "model.h"

#define V (m->v)

int model_initialize(Model *m, double time, char *msg, size_t msg_size) {
    (void)time;
    REQUIRE(V[VR_T] > 0, "the time constant T = %g s must be positive", V[VR_T]);
    V[VR_x] = V[VR_K] * V[VR_u] + V[VR_d];
    return 0;
}

void model_evaluate(Model *m, double time) {
    (void)time;
    V[VR_der_x] = (V[VR_K] * V[VR_u] + V[VR_d] - V[VR_x]) / V[VR_T];
    V[VR_y] = V[VR_y_offset] + V[VR_x];
}

int model_record_inputs(Model *m, double time) {
    (void)m;
    (void)time;
    return 0;
}
