/* Static plant without continuous states: y = y_offset + K u + d. */
#include "model.h"

#define V (m->v)

int model_initialize(Model *m, double time, char *msg, size_t msg_size) {
    (void)m;
    (void)time;
    (void)msg;
    (void)msg_size;
    return 0;
}

void model_evaluate(Model *m, double time) {
    (void)time;
    V[VR_y] = V[VR_y_offset] + V[VR_K] * V[VR_u] + V[VR_d];
}

int model_record_inputs(Model *m, double time) {
    (void)m;
    (void)time;
    return 0;
}
