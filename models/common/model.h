/* The interface between a model's equations and the FMI glue (written once for every model).
 *
 * A model is a set of Real variables addressed by value reference (v[vr]), a list of
 * continuous states with their derivatives, and optional delay lines. The table of variables
 * lives in the model's model.json; the build generates model_vars.h (VR_* constants, start
 * values, kinds) and modelDescription.xml from that one table, so they cannot drift apart.
 *
 * A model's C file implements the three functions below and nothing of FMI; a sampled model
 * (MODEL_SAMPLED: no continuous states, co-simulation only) also implements model_sample.
 */
#ifndef LOOPCHECK_MODEL_H
#define LOOPCHECK_MODEL_H

#include <stddef.h>
#include <stdio.h>

#include "delay.h"
#include "model_vars.h"

typedef struct {
    double v[N_VARS]; /* every variable by value reference; v[0] is the time */
    /* The time at which held (zero-order hold) signals are read, s: the middle of the current
     * solver piece in co-simulation, so that every RK4 stage of a piece sees the same delayed
     * input; the current time otherwise. */
    double t_hold;
    /* 1 while the steady start iterates: rate limits may be left out then (they do not change
     * the steady state, and their flat regions stall the iteration) */
    int solving_steady;
#if N_DELAYS > 0
    DelayLine delay[N_DELAYS];
#endif
} Model;

#if N_DELAYS > 0
/* The output of delay line i: its signal at t_hold - lag. */
static inline double model_delayed(const Model *m, int i) {
    return delay_value(&m->delay[i], m->t_hold - m->delay[i].lag);
}
#endif

/* Called when leaving initialization mode: parameters and inputs hold their start values.
 * Sets the initial states (and delay lines). Returns 0, or -1 with a reason in msg. */
int model_initialize(Model *m, double time, char *msg, size_t msg_size);

/* In model_initialize (or model_sample): unless cond holds, write the reason into msg and
 * return -1. */
#define REQUIRE(cond, ...)                                                                   \
    do {                                                                                     \
        if (!(cond)) {                                                                       \
            snprintf(msg, msg_size, __VA_ARGS__);                                            \
            return -1;                                                                       \
        }                                                                                    \
    } while (0)

/* From parameters, inputs and states at `time`: the state derivatives and every calculated
 * variable (outputs, locals). Must not change states or inputs. */
void model_evaluate(Model *m, double time);

/* Inputs may have changed at `time`: note them in the delay lines (empty for models without
 * delays). Returns 0, or -1 when out of memory. */
int model_record_inputs(Model *m, double time);

#ifdef MODEL_CHECKS_OUTPUTS
/* Called before outputs are read: returns 0, or -1 with a reason in msg when the model's
 * state is outside what it can represent (the read then fails with that reason logged). */
int model_check_outputs(const Model *m, char *msg, size_t msg_size);
#endif

#ifdef MODEL_CHECKS_DERIVATIVES
/* Called before the derivatives are read in model exchange: returns 0, or -1 with a reason
 * in msg when the model cannot evaluate them at the current states (the read then returns an
 * error with that reason logged, and the instance stays usable). */
int model_check_derivatives(const Model *m, char *msg, size_t msg_size);
#endif

#ifdef MODEL_EVENTS
#if N_EVENT_INDICATORS > 0
/* The N_EVENT_INDICATORS event indicators at the current values: a change of sign of one of
 * them is a state event. */
void model_event_indicators(const Model *m, double *z);
#endif
/* Event mode at `time` (after initialization, at state and time events; in co-simulation at
 * every communication point): update the discrete variables. Returns the time of the next
 * time event, or INFINITY. */
double model_event_update(Model *m, double time);
#endif

#ifdef MODEL_SAMPLED
/* A sampled (discrete-time) model, e.g. a controller: called by doStep from `time` to
 * `time + h` after model_evaluate has computed the outputs at `time` from the inputs set
 * before the step. Moves the discrete states to their values for the next sample. Returns 0,
 * or -1 with a reason in msg. */
int model_sample(Model *m, double time, double h, char *msg, size_t msg_size);
#endif

#endif
