/* The FMI-version-independent part of an FMU instance: values, modes, the steady start, the
 * co-simulation solver (fixed-step RK4 with substeps) and FMU state snapshots. Included by
 * fmi2_glue.c and fmi3_glue.c only.
 */
#ifndef LOOPCHECK_RUNTIME_H
#define LOOPCHECK_RUNTIME_H

#define LOOPCHECK_GLUE 1 /* model_vars.h: emit the tables */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

typedef enum {
    MODE_INSTANTIATED,
    MODE_INITIALIZATION,
    MODE_EVENT,
    MODE_CONTINUOUS_TIME,
    MODE_STEP,
    MODE_TERMINATED,
    MODE_ERROR
} Mode;

struct Instance;
typedef void (*LogFunction)(struct Instance *inst, int is_error, const char *category,
                            const char *message);
static const char *const LOG_CATEGORIES[N_LOG_CATEGORIES] = LOG_CATEGORY_NAMES;

typedef struct Instance {
    Model m;
    double time; /* s */
    double start_time;
    Mode mode;
    int is_cs; /* 1: co-simulation, 0: model exchange */
    int dirty; /* calculated variables are stale */
    char *name;
    LogFunction log;
    void *env; /* the importer's instance environment (FMI 3) */
    const void *callbacks;
    int logging_on;
    unsigned log_mask; /* bit i: category LOG_CATEGORIES[i] is switched on */
} Instance;

typedef struct {
    Model m;
    double time;
    Mode mode;
} Snapshot;

/* ---- housekeeping ---- */

static void rt_log(Instance *inst, int is_error, const char *fmt, ...) {
    if (!inst || !inst->log) return;
    int category = is_error ? LOG_ERROR_CATEGORY : LOG_INFO_CATEGORY;
#ifdef LOG_FILTERED
    if (!inst->logging_on || !(inst->log_mask & (1u << category))) return;
#else
    if (!is_error && !inst->logging_on) return;
#endif
    char buf[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof(buf), fmt, ap);
    va_end(ap);
    inst->log(inst, is_error, LOG_CATEGORIES[category], buf);
}

/* The importer switches logging on or off, for the named categories or (none named) all. */
static void rt_set_debug_logging(Instance *inst, int on, size_t n, const char *const names[]) {
    inst->logging_on = on ? 1 : 0;
    if (n == 0) {
        inst->log_mask = on ? ~0u : 0u;
        return;
    }
    inst->log_mask = 0;
    for (size_t i = 0; i < n; i++)
        for (int j = 0; j < N_LOG_CATEGORIES; j++)
            if (names[i] && strcmp(names[i], LOG_CATEGORIES[j]) == 0 && on)
                inst->log_mask |= 1u << j;
}

static const char *rt_mode_name(Mode mode) {
    static const char *names[] = {"instantiated", "initialization", "event",
                                  "continuous-time", "step", "terminated", "error"};
    return names[mode];
}

/* Mode bits for rt_allowed. */
#define IN_INSTANTIATED (1u << MODE_INSTANTIATED)
#define IN_INITIALIZATION (1u << MODE_INITIALIZATION)
#define IN_EVENT (1u << MODE_EVENT)
#define IN_CONTINUOUS_TIME (1u << MODE_CONTINUOUS_TIME)
#define IN_STEP (1u << MODE_STEP)
#define IN_TERMINATED (1u << MODE_TERMINATED)

/* Is function fn allowed in the current mode (a set of IN_* bits)? Like an FMU that checks the
 * standard's state machine, an illegal call is logged as such and leaves the instance in the
 * error mode, from which only reset (or free) brings it back. Returns 1 when allowed. */
static int rt_allowed(Instance *inst, const char *fn, unsigned modes) {
    if (inst->mode == MODE_ERROR) {
        rt_log(inst, 1, "%s: the instance failed before; reset or free it", fn);
        return 0;
    }
    if ((1u << inst->mode) & modes) return 1;
    rt_log(inst, 1, "%s: Illegal call sequence (not allowed in %s mode).", fn,
           rt_mode_name(inst->mode));
    inst->mode = MODE_ERROR;
    return 0;
}

/* Is the array size n of argument `what` the expected one? Else logged, and the error mode. */
static int rt_size_ok(Instance *inst, const char *fn, const char *what, size_t n,
                      size_t expected) {
    if (n == expected) return 1;
    rt_log(inst, 1, "%s: Invalid argument %s = %zu. Expected %zu.", fn, what, n, expected);
    inst->mode = MODE_ERROR;
    return 0;
}

static void rt_free_delays(Model *m) {
#if N_DELAYS > 0
    for (int i = 0; i < N_DELAYS; i++) delay_free(&m->delay[i]);
#else
    (void)m;
#endif
}

/* Deep copy; dst must not own delay memory. Returns 0 or -1. */
static int rt_copy_model(Model *dst, const Model *src) {
    memcpy(dst->v, src->v, sizeof(src->v));
    dst->t_hold = src->t_hold;
    dst->solving_steady = src->solving_steady;
#if N_DELAYS > 0
    for (int i = 0; i < N_DELAYS; i++) {
        if (delay_copy(&dst->delay[i], &src->delay[i]) != 0) {
            for (int j = 0; j < i; j++) delay_free(&dst->delay[j]);
            return -1;
        }
    }
#endif
    return 0;
}

/* Back to the start values of the model description (instantiate, reset). */
static void rt_set_defaults(Instance *inst) {
    rt_free_delays(&inst->m);
    memcpy(inst->m.v, START_VALUES, sizeof(START_VALUES));
    inst->m.t_hold = 0.0;
    inst->m.solving_steady = 0;
    inst->time = 0.0;
    inst->start_time = 0.0;
    inst->mode = MODE_INSTANTIATED;
    inst->dirty = 1;
}

static Instance *rt_new(const char *name, int is_cs) {
    Instance *inst = calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    inst->name = strdup(name ? name : MODEL_IDENTIFIER);
    if (!inst->name) {
        free(inst);
        return NULL;
    }
    inst->is_cs = is_cs;
    rt_set_defaults(inst);
    return inst;
}

static void rt_free(Instance *inst) {
    if (!inst) return;
    rt_free_delays(&inst->m);
    free(inst->name);
    free(inst);
}

/* ---- evaluation ---- */

static void rt_update(Instance *inst) {
    if (inst->dirty) {
        inst->m.v[0] = inst->time;
        inst->m.t_hold = inst->time;
        model_evaluate(&inst->m, inst->time);
        inst->dirty = 0;
    }
}

#ifndef MODEL_SAMPLED
/* The derivatives at the current values (states taken from inst->m.v). */
static void rt_derivatives_at(Instance *inst, double t, double *dx) {
    inst->m.v[0] = t;
    model_evaluate(&inst->m, t);
    for (int i = 0; i < N_STATES; i++) dx[i] = inst->m.v[DERIVATIVE_VRS[i]];
}

/* ---- steady start (models with a steady_start parameter) ---- */

#ifdef VR_steady_start
/* Solve A x = b in place (A n-by-n row-major, b -> x) by Gaussian elimination with partial
 * pivoting. Returns 0, or -1 when A is singular. */
static int rt_solve(int n, double *A, double *b) {
    for (int k = 0; k < n; k++) {
        int p = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(A[i * n + k]) > fabs(A[p * n + k])) p = i;
        if (fabs(A[p * n + k]) < 1e-300) return -1;
        if (p != k) {
            for (int j = 0; j < n; j++) {
                double t = A[k * n + j];
                A[k * n + j] = A[p * n + j];
                A[p * n + j] = t;
            }
            double t = b[k];
            b[k] = b[p];
            b[p] = t;
        }
        for (int i = k + 1; i < n; i++) {
            double f = A[i * n + k] / A[k * n + k];
            if (f == 0.0) continue;
            for (int j = k; j < n; j++) A[i * n + j] -= f * A[k * n + j];
            b[i] -= f * b[k];
        }
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = b[i];
        for (int j = i + 1; j < n; j++) s -= A[i * n + j] * b[j];
        b[i] = s / A[i * n + i];
    }
    return 0;
}

static double rt_residual(const double *f) {
    double r = 0.0;
    for (int i = 0; i < N_STATES; i++) r = fmax(r, fabs(f[i]) / STATE_NOMINALS[i]);
    return r;
}

/* The steady state of the initial inputs by pseudo-transient continuation: implicit Euler
 * steps (I/dt - J) dx = f(x) with a finite-difference Jacobian J; the step dt grows while the
 * residual falls and shrinks when it rises, so the iteration is a stable time integration far
 * from the solution and Newton's method near it. It copes
 * with states whose derivative vanishes identically (a saturated controller's integrator).
 * Leaves the best point found; returns 0 when max |dx/dt| / nominal < 1e-12 1/s. */
static int rt_steady_state(Instance *inst) {
    double J[N_STATES * N_STATES];
    double x[N_STATES], f[N_STATES], g[N_STATES], dx[N_STATES], best[N_STATES];
    double *v = inst->m.v;
    double t = inst->time;
    for (int i = 0; i < N_STATES; i++) best[i] = x[i] = v[STATE_VRS[i]];
    inst->m.solving_steady = 1;
    rt_derivatives_at(inst, t, f);
    double res = rt_residual(f), best_res = res, dt = 1.0;
    for (int it = 0; it < 600 && best_res > 1e-12; it++) {
        for (int j = 0; j < N_STATES; j++) {
            double h = 1e-7 * (STATE_NOMINALS[j] + fabs(x[j]));
            v[STATE_VRS[j]] = x[j] + h;
            rt_derivatives_at(inst, t, g);
            v[STATE_VRS[j]] = x[j];
            for (int i = 0; i < N_STATES; i++) J[i * N_STATES + j] = -(g[i] - f[i]) / h;
        }
        for (int i = 0; i < N_STATES; i++) {
            J[i * N_STATES + i] += 1.0 / dt;
            dx[i] = f[i];
        }
        double res_new = INFINITY;
        if (rt_solve(N_STATES, J, dx) == 0) {
            for (int i = 0; i < N_STATES; i++) v[STATE_VRS[i]] = x[i] + dx[i];
            rt_derivatives_at(inst, t, g);
            res_new = rt_residual(g);
        }
        if (!isfinite(res_new)) { /* no usable step: retry shorter */
            for (int i = 0; i < N_STATES; i++) v[STATE_VRS[i]] = x[i];
            dt *= 0.1;
            if (dt < 1e-6) break;
            continue;
        }
        for (int i = 0; i < N_STATES; i++) {
            x[i] += dx[i];
            f[i] = g[i];
        }
        /* linearly implicit Euler is stable for any dt on a stable plant: keep growing dt,
         * slower after a step that raised the residual. A step that left it unchanged grows
         * dt too: an integrator whose error the plant does not feel (a PI on a stagnant
         * circuit) moves at a constant rate until its output reaches a limit. */
        dt = fmin(fmax(res_new <= res ? dt * 4.0 : dt * 0.5, 1e-3), 1e12);
        res = res_new;
        if (res < best_res) {
            best_res = res;
            for (int i = 0; i < N_STATES; i++) best[i] = x[i];
        }
    }
    for (int i = 0; i < N_STATES; i++) v[STATE_VRS[i]] = best[i];
    inst->m.solving_steady = 0;
    if (best_res > 1e-12) {
        rt_log(inst, 0, "steady start: residual %g 1/s left after the iteration limit", best_res);
        return -1;
    }
    return 0;
}
#endif
#endif /* !MODEL_SAMPLED */

/* Leaving initialization: initial states from the parameters (and, with steady_start = 1,
 * the steady state of the initial inputs). Returns 0 or -1. */
static int rt_initialize(Instance *inst) {
    char msg[256] = "";
    rt_free_delays(&inst->m);
    inst->m.v[0] = inst->time;
    inst->m.t_hold = inst->time;
    if (model_initialize(&inst->m, inst->time, msg, sizeof(msg)) != 0) {
        rt_log(inst, 1, "initialization failed: %s", msg);
        return -1;
    }
    if (model_record_inputs(&inst->m, inst->time) != 0) {
        rt_log(inst, 1, "out of memory");
        return -1;
    }
#ifdef VR_steady_start
    /* Not converging is no error: the importer's own initialization run takes over. */
    if (inst->m.v[VR_steady_start] != 0) (void)rt_steady_state(inst);
#endif
    inst->dirty = 1;
    rt_update(inst);
    return 0;
}

/* ---- events ---- */

/* Event mode at the current time: the model's discrete update; the time of the next time
 * event, or INFINITY. */
static double rt_event_update(Instance *inst) {
#ifdef MODEL_EVENTS
    rt_update(inst);
    double next = model_event_update(&inst->m, inst->time);
    inst->dirty = 1;
    rt_update(inst);
    return next;
#else
    (void)inst;
    return INFINITY;
#endif
}

/* The event indicators at the current values (N_EVENT_INDICATORS of them). */
static void rt_event_indicators(Instance *inst, double *z) {
#if N_EVENT_INDICATORS > 0
    rt_update(inst);
    model_event_indicators(&inst->m, z);
#else
    (void)inst;
    (void)z;
#endif
}

/* The state derivatives at the current values into dx; 0, or -1 with the model's reason
 * logged when it cannot evaluate them there (the instance stays usable: an importer may try
 * other states, as solvers do after a failed trial step). */
static int rt_get_derivatives(Instance *inst, double *dx) {
    rt_update(inst);
#ifdef MODEL_CHECKS_DERIVATIVES
    char why[256];
    if (model_check_derivatives(&inst->m, why, sizeof why) != 0) {
        rt_log(inst, 1, "evaluating the derivatives at t = %g s: %s", inst->time, why);
        return -1;
    }
#endif
    for (int i = 0; i < N_STATES; i++) dx[i] = inst->m.v[DERIVATIVE_VRS[i]];
    return 0;
}

/* ---- get and set ---- */

static int rt_check_vr(Instance *inst, unsigned vr, const char *fn) {
    if (vr >= N_VARS) {
        rt_log(inst, 1, "%s: unknown value reference %u", fn, vr);
        return -1;
    }
    return 0;
}

/* Is vr one of `types` (characters of VAR_TYPE: r Real/Float64, f Float32, i Int32,
 * b Boolean)? Returns 0 or -1 (logged). */
static int rt_check_type(Instance *inst, unsigned vr, const char *types, const char *fn) {
    if (strchr(types, VAR_TYPE[vr]) == NULL) {
        rt_log(inst, 1, "%s: %s has another type", fn, VAR_NAMES[vr]);
        return -1;
    }
    return 0;
}

/* May the importer set variable vr in the current mode? Returns 0 or -1 (logged). */
static int rt_check_settable(Instance *inst, unsigned vr) {
    char kind = VAR_KIND[vr];
    int before_init = inst->mode == MODE_INSTANTIATED || inst->mode == MODE_INITIALIZATION;
    int alive = inst->mode != MODE_TERMINATED && inst->mode != MODE_ERROR;
    if ((kind == 'i' || kind == 't') && inst->mode == MODE_CONTINUOUS_TIME &&
        (kind == 't' || VAR_DISCRETE[vr] == '1')) {
        /* model exchange: a discrete input (or a parameter) changes in event mode only */
        rt_log(inst, 1, "setting %s: Illegal call sequence (a discrete input, not allowed in %s "
               "mode).", VAR_NAMES[vr], rt_mode_name(inst->mode));
        inst->mode = MODE_ERROR;
        return -1;
    }
    if ((kind == 'i' || kind == 't') && alive) return 0;
    if (kind == 'p' && before_init) return 0;
    if (kind == 'p')
        rt_log(inst, 1, "%s is a fixed parameter: set it before initialization", VAR_NAMES[vr]);
    else
        rt_log(inst, 1, "%s cannot be set in %s mode", VAR_NAMES[vr], rt_mode_name(inst->mode));
    return -1;
}

static int rt_set_reals(Instance *inst, const unsigned *vr, size_t n, const double *value,
                        const char *types, const char *fn) {
    int inputs_changed = 0;
    for (size_t i = 0; i < n; i++) {
        if (rt_check_vr(inst, vr[i], fn) != 0 || rt_check_type(inst, vr[i], types, fn) != 0 ||
            rt_check_settable(inst, vr[i]) != 0)
            return -1;
        if (!isfinite(value[i])) {
            rt_log(inst, 1, "%s: %s = %g is not a finite number", fn, VAR_NAMES[vr[i]],
                   value[i]);
            return -1;
        }
        if (value[i] < VAR_MIN[vr[i]] || value[i] > VAR_MAX[vr[i]]) {
            rt_log(inst, 1, "%s: %s = %g lies outside the model's validity range [%g, %g]", fn,
                   VAR_NAMES[vr[i]], value[i], VAR_MIN[vr[i]], VAR_MAX[vr[i]]);
            return -1;
        }
        inst->m.v[vr[i]] = value[i];
        if (VAR_KIND[vr[i]] == 'i') inputs_changed = 1;
    }
    inst->dirty = 1;
    /* Model exchange: the importer sets inputs at the current time; note them now. In
     * co-simulation doStep notes them at the start of the step. */
    if (inputs_changed && (inst->mode == MODE_EVENT || inst->mode == MODE_CONTINUOUS_TIME)) {
        if (model_record_inputs(&inst->m, inst->time) != 0) return -1;
    }
    return 0;
}

static int rt_get_reals(Instance *inst, const unsigned *vr, size_t n, double *value,
                        const char *types, const char *fn) {
    for (size_t i = 0; i < n; i++)
        if (rt_check_vr(inst, vr[i], fn) != 0 || rt_check_type(inst, vr[i], types, fn) != 0)
            return -1;
    if (inst->mode == MODE_INITIALIZATION) {
        /* Initial unknowns: what the values will be once initialization ends, computed on a
         * copy so that parameters may still change. */
        Instance tmp = *inst;
        tmp.log = NULL;
        if (rt_copy_model(&tmp.m, &inst->m) != 0) return -1;
        (void)rt_initialize(&tmp);
        for (size_t i = 0; i < n; i++) value[i] = vr[i] == 0 ? tmp.time : tmp.m.v[vr[i]];
        rt_free_delays(&tmp.m);
        return 0;
    }
    if (inst->mode != MODE_INSTANTIATED) rt_update(inst);
#ifdef MODEL_CHECKS_OUTPUTS
    char why[256];
    if (inst->mode != MODE_INSTANTIATED && model_check_outputs(&inst->m, why, sizeof why) != 0) {
        rt_log(inst, 1, "%s: %s", fn, why);
        return -1;
    }
#endif
    for (size_t i = 0; i < n; i++) value[i] = vr[i] == 0 ? inst->time : inst->m.v[vr[i]];
    return 0;
}

/* ---- co-simulation solver ---- */

/* A model that runs to its declared stop time only: may the time reach t? Logged if not. */
static int rt_within_stop_time(Instance *inst, double t, const char *fn) {
#ifdef MODEL_STOP_TIME
    if (t > MODEL_STOP_TIME * (1.0 + 1e-12) + 1e-12) {
        rt_log(inst, 1, "%s: t = %g s lies past the stop time of this model (%g s)", fn, t,
               MODEL_STOP_TIME);
        return 0;
    }
#else
    (void)inst;
    (void)t;
    (void)fn;
#endif
    return 1;
}

static int rt_check_step(Instance *inst, double t0, double h) {
    if (!rt_within_stop_time(inst, t0 + h, "doStep")) return -1;
    if (h < 0) {
        rt_log(inst, 1, "doStep: negative step size %g", h);
        return -1;
    }
    if (fabs(t0 - inst->time) > 1e-9 * (1.0 + fabs(t0))) {
        rt_log(inst, 1, "doStep: communication point %.17g differs from the FMU time %.17g", t0,
               inst->time);
        return -1;
    }
    return 0;
}

#ifdef MODEL_SAMPLED
/* Co-simulation of a sampled model: the outputs at t0 follow from the inputs set before the
 * step (direct feedthrough, readable without a step); the step then moves the discrete states
 * to the next sample. Returns 0 or -1. */
static int rt_do_step(Instance *inst, double t0, double h) {
    char msg[256] = "";
    if (rt_check_step(inst, t0, h) != 0) return -1;
    rt_update(inst);
    if (model_sample(&inst->m, t0, h, msg, sizeof(msg)) != 0) {
        rt_log(inst, 1, "doStep at t = %g s: %s", t0, msg);
        return -1;
    }
    inst->time = t0 + h;
    inst->dirty = 1;
    rt_update(inst);
    return 0;
}
#else
/* One classical RK4 step from t over dt; held signals are read at the middle of the piece.
 * Returns 0 or -1 when a state is no longer finite. */
static int rt_rk4(Instance *inst, double t, double dt) {
    double x0[N_STATES], k1[N_STATES], k2[N_STATES], k3[N_STATES], k4[N_STATES];
    double *v = inst->m.v;
    inst->m.t_hold = t + 0.5 * dt;
    for (int i = 0; i < N_STATES; i++) x0[i] = v[STATE_VRS[i]];
    rt_derivatives_at(inst, t, k1);
    for (int i = 0; i < N_STATES; i++) v[STATE_VRS[i]] = x0[i] + 0.5 * dt * k1[i];
    rt_derivatives_at(inst, t + 0.5 * dt, k2);
    for (int i = 0; i < N_STATES; i++) v[STATE_VRS[i]] = x0[i] + 0.5 * dt * k2[i];
    rt_derivatives_at(inst, t + 0.5 * dt, k3);
    for (int i = 0; i < N_STATES; i++) v[STATE_VRS[i]] = x0[i] + dt * k3[i];
    rt_derivatives_at(inst, t + dt, k4);
    for (int i = 0; i < N_STATES; i++) {
        double x = x0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        if (!isfinite(x)) {
            rt_log(inst, 1, "doStep: state %s is no longer finite at t = %g s",
                   VAR_NAMES[STATE_VRS[i]], t + dt);
            return -1;
        }
        v[STATE_VRS[i]] = x;
    }
    return 0;
}

/* The first jump of a delayed signal inside (ta, tb), or tb. */
static double rt_next_break(const Instance *inst, double ta, double tb) {
    double b = tb;
#if N_DELAYS > 0
    for (int i = 0; i < N_DELAYS; i++) {
        const DelayLine *d = &inst->m.delay[i];
        double tc = delay_next_change(d, ta - d->lag) + d->lag;
        if (tc > ta && tc < b) b = tc;
    }
#else
    (void)inst;
    (void)ta;
#endif
    return b;
}

/* Co-simulation: advance from t0 by h with classical RK4 on n equal substeps of at most
 * solver_step, each split where a delayed input jumps (so a dead time that is no multiple of
 * the step stays exact). Inputs are held over the step (zero-order hold). Returns 0 or -1. */
static int rt_do_step(Instance *inst, double t0, double h) {
    if (rt_check_step(inst, t0, h) != 0) return -1;
#ifdef MODEL_EVENTS
    (void)rt_event_update(inst); /* co-simulation: discrete updates at communication points */
#endif
    if (model_record_inputs(&inst->m, t0) != 0) {
        rt_log(inst, 1, "out of memory");
        return -1;
    }
    double hmax = inst->m.v[VR_solver_step];
    if (!(hmax > 0)) hmax = h;
    long n = (long)ceil(h / hmax - 1e-9);
    if (n < 1) n = 1;
    double dt = h / (double)n;
    double tiny = 1e-9 * dt;
    for (long s = 0; s < n; s++) {
        double ta = t0 + (double)s * dt; /* not accumulated: no drift over long runs */
        double tb = s == n - 1 ? t0 + h : t0 + (double)(s + 1) * dt;
        while (ta < tb - tiny) {
            double b = rt_next_break(inst, ta + tiny, tb);
            if (b > tb - tiny) b = tb;
            if (rt_rk4(inst, ta, b - ta) != 0) return -1;
            ta = b;
        }
    }
    inst->time = t0 + h;
    inst->dirty = 1;
    rt_update(inst);
    return 0;
}
#endif

/* ---- FMU state ---- */

static Snapshot *rt_snapshot(Instance *inst, Snapshot *reuse) {
    Snapshot *s = reuse;
    if (s) rt_free_delays(&s->m);
    else s = calloc(1, sizeof(Snapshot));
    if (!s) return NULL;
    if (rt_copy_model(&s->m, &inst->m) != 0) {
        if (!reuse) free(s);
        return NULL;
    }
    s->time = inst->time;
    s->mode = inst->mode;
    return s;
}

static int rt_restore(Instance *inst, const Snapshot *s) {
    Model copy;
    if (rt_copy_model(&copy, &s->m) != 0) return -1;
    rt_free_delays(&inst->m);
    inst->m = copy;
    inst->time = s->time;
    inst->mode = s->mode;
    inst->dirty = 1;
    return 0;
}

static void rt_free_snapshot(Snapshot *s) {
    if (!s) return;
    rt_free_delays(&s->m);
    free(s);
}

#endif
