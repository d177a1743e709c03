/* First-order room with a two-stage ventilation (state event) and a sampling sensor (time
 * events): T dx/dt = K u + d - x - loss stage, y = y_offset + x_sampled. */
#include <math.h>

#include "model.h"

#define V (m->v)

static double threshold(const Model *m) {
    return V[VR_stage] != 0 ? V[VR_x_switch] - V[VR_band] : V[VR_x_switch];
}

int model_initialize(Model *m, double time, char *msg, size_t msg_size) {
    REQUIRE(V[VR_T] > 0, "the time constant T = %g s must be positive", V[VR_T]);
    REQUIRE(V[VR_sample_period] > 0, "sample_period = %g s must be positive",
            V[VR_sample_period]);
    if (V[VR_steady_start] != 0) {
        double x = V[VR_K] * V[VR_u] + V[VR_d];
        V[VR_stage] = x > V[VR_x_switch] ? 1.0 : 0.0;
        V[VR_x] = x - V[VR_loss] * V[VR_stage];
    }
    V[VR_x_sampled] = V[VR_x];
    V[VR_next_sample] = time + V[VR_sample_period];
    V[VR_events] = 0.0;
    return 0;
}

void model_evaluate(Model *m, double time) {
    (void)time;
    V[VR_der_x] = (V[VR_K] * V[VR_u] + V[VR_d] - V[VR_x] - V[VR_loss] * V[VR_stage]) / V[VR_T];
    V[VR_y] = V[VR_y_offset] + V[VR_x_sampled];
    V[VR_z_stage] = V[VR_x] - threshold(m);
}

void model_event_indicators(const Model *m, double *z) { z[0] = V[VR_x] - threshold(m); }

double model_event_update(Model *m, double time) {
    double before = V[VR_stage];
    if (V[VR_stage] == 0 && V[VR_x] >= V[VR_x_switch]) V[VR_stage] = 1.0;
    else if (V[VR_stage] != 0 && V[VR_x] <= V[VR_x_switch] - V[VR_band]) V[VR_stage] = 0.0;
    int changed = V[VR_stage] != before;
    double period = V[VR_sample_period];
    if (time >= V[VR_next_sample] - 1e-9 * (1.0 + fabs(time))) {
        V[VR_x_sampled] = V[VR_x];
        V[VR_next_sample] = (floor(time / period + 1e-9) + 1.0) * period;
        changed = 1;
    }
    if (changed) V[VR_events] += 1.0;
    return V[VR_next_sample];
}

int model_record_inputs(Model *m, double time) {
    (void)m;
    (void)time;
    return 0;
}
