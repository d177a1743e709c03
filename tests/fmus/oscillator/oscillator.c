/* Lightly damped second-order plant: x'' + 2 zeta w x' + w^2 x = w^2 (K u + d). */
#include "model.h"

#define V (m->v)

int model_initialize(Model *m, double time, char *msg, size_t msg_size) {
    (void)time;
    REQUIRE(V[VR_w] > 0, "the natural frequency w = %g rad/s must be positive", V[VR_w]);
    V[VR_x] = V[VR_x_start];
    V[VR_v] = 0.0;
    return 0;
}

void model_evaluate(Model *m, double time) {
    (void)time;
    double w = V[VR_w];
    V[VR_der_x] = V[VR_v];
    V[VR_der_v] = w * w * (V[VR_K] * V[VR_u] + V[VR_d] - V[VR_x]) - 2.0 * V[VR_zeta] * w * V[VR_v];
    V[VR_y] = V[VR_y_offset] + V[VR_x];
}

int model_record_inputs(Model *m, double time) {
    (void)m;
    (void)time;
    return 0;
}
