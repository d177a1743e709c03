/* Evaporator pressure: tau dp/dt = p_eq(u) - p, y = p / 1e5; its medium properties cannot be
 * evaluated more than dp_max away from the last completed step (model exchange). */
#include <math.h>

#include "model.h"

#define V (m->v)

static double p_eq(const Model *m) {
    return V[VR_p_high] - (V[VR_p_high] - V[VR_p_low]) * V[VR_u] / 100.0;
}

int model_initialize(Model *m, double time, char *msg, size_t msg_size) {
    (void)time;
    REQUIRE(V[VR_tau] > 0, "the time constant tau = %g s must be positive", V[VR_tau]);
    if (V[VR_steady_start] != 0) V[VR_p] = p_eq(m);
    V[VR_p_guess] = V[VR_p];
    return 0;
}

void model_evaluate(Model *m, double time) {
    (void)time;
    V[VR_der_p] = (p_eq(m) - V[VR_p]) / V[VR_tau];
    V[VR_y] = V[VR_p] / 1e5;
}

/* Called at every completed integrator step (and where inputs change): the iteration's next
 * start. */
int model_record_inputs(Model *m, double time) {
    (void)time;
    V[VR_p_guess] = V[VR_p];
    return 0;
}

int model_check_derivatives(const Model *m, char *msg, size_t msg_size) {
    REQUIRE(fabs(V[VR_p] - V[VR_p_guess]) <= V[VR_dp_max],
            "the medium's property iteration from p = %.6g Pa did not converge at p = %.6g Pa",
            V[VR_p_guess], V[VR_p]);
    return 0;
}
