/* Water tank with an outlet valve: A dh/dt = q_in - c (u/100) h, level = h (m). */
#include "model.h"

#define V (m->v)

int model_initialize(Model *m, double time, char *msg, size_t msg_size) {
    (void)time;
    REQUIRE(V[VR_A] > 0, "the cross-section A = %g m2 must be positive", V[VR_A]);
    double drain = V[VR_c] * V[VR_u] / 100.0;
    V[VR_h] = V[VR_steady_start] != 0 && drain > 0 ? V[VR_q_in] / drain : V[VR_h_start];
    return 0;
}

void model_evaluate(Model *m, double time) {
    (void)time;
    V[VR_der_h] = (V[VR_q_in] - V[VR_c] * V[VR_u] / 100.0 * V[VR_h]) / V[VR_A];
    V[VR_level] = V[VR_h];
}

int model_record_inputs(Model *m, double time) {
    (void)m;
    (void)time;
    return 0;
}

int model_check_outputs(const Model *m, char *msg, size_t msg_size) {
    REQUIRE(m->v[VR_h] <= m->v[VR_h_max], "the tank overflows: level %g m above its height %g m",
            m->v[VR_h], m->v[VR_h_max]);
    return 0;
}
