/* First-order plus dead time: T dx/dt = K u(t - L) + d - x, y = y_offset + x.
 *
 * The dead time acts on the input: a delay line of u's change points (part of the FMU
 * state) returns u(t - L) exactly for inputs held over each communication step.
 */
#include "model.h"

#define V (m->v)

int model_initialize(Model *m, double time, char *msg, size_t msg_size) {
    if (!(V[VR_T] > 0)) {
        snprintf(msg, msg_size, "time constant T = %g s must be positive", V[VR_T]);
        return -1;
    }
    if (!(V[VR_L] >= 0)) {
        snprintf(msg, msg_size, "dead time L = %g s must not be negative", V[VR_L]);
        return -1;
    }
    (void)time;
    /* Steady start: the history before the start holds the initial input. */
    V[VR_x] = V[VR_steady_start] != 0 ? V[VR_K] * V[VR_u] + V[VR_d] : V[VR_y_start] - V[VR_y_offset];
    return 0;
}

void model_evaluate(Model *m, double time) {
    (void)time;
    V[VR_u_delayed] = model_delayed(m, 0);
    V[VR_der_x] = (V[VR_K] * V[VR_u_delayed] + V[VR_d] - V[VR_x]) / V[VR_T];
    V[VR_y] = V[VR_y_offset] + V[VR_x];
}

int model_record_inputs(Model *m, double time) {
    m->delay[0].lag = V[VR_L];
    if (delay_push(&m->delay[0], time, V[VR_u]) != 0) return -1;
    delay_prune(&m->delay[0], time - V[VR_L]);
    return 0;
}
