/* Delay line: the history of one signal as change points (time, value), zero-order hold.
 *
 * Co-simulation inputs are held constant over a communication step, so a history of change
 * points reproduces u(t - L) exactly. The history belongs to the FMU state: the glue copies it
 * with fmi2GetFMUstate/fmi3GetFMUState and frees it on reset.
 */
#ifndef LOOPCHECK_DELAY_H
#define LOOPCHECK_DELAY_H

#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    double *t;    /* change times, s, ascending */
    double *u;    /* value from t[i] on */
    size_t head;  /* index of the oldest entry still needed */
    size_t count; /* live entries t[head .. head+count-1] */
    size_t cap;   /* allocated entries */
    double lag;   /* the dead time L this line is read with, s (set by the model) */
} DelayLine;

static inline void delay_free(DelayLine *d) {
    free(d->t);
    free(d->u);
    memset(d, 0, sizeof(*d));
}

/* Room for one more entry at the end; returns 0 on success, -1 when out of memory. */
static inline int delay_make_room(DelayLine *d) {
    if (d->head + d->count < d->cap) return 0;
    if (d->head > 0) { /* compact: the pruned front is free again */
        memmove(d->t, d->t + d->head, d->count * sizeof(double));
        memmove(d->u, d->u + d->head, d->count * sizeof(double));
        d->head = 0;
        if (d->count < d->cap) return 0;
    }
    size_t cap = d->cap ? 2 * d->cap : 64;
    double *t = realloc(d->t, cap * sizeof(double));
    if (!t) return -1;
    d->t = t;
    double *u = realloc(d->u, cap * sizeof(double));
    if (!u) return -1;
    d->u = u;
    d->cap = cap;
    return 0;
}

/* Record that the signal has the value u from time t on. Entries at or after t are replaced
 * (a value set again at the same instant wins); an unchanged value adds nothing. */
static inline int delay_push(DelayLine *d, double t, double u) {
    while (d->count > 1 && d->t[d->head + d->count - 1] >= t) d->count--;
    if (d->count == 1 && d->t[d->head] >= t) {
        d->t[d->head] = t;
        d->u[d->head] = u;
        return 0;
    }
    if (d->count > 0 && d->u[d->head + d->count - 1] == u) return 0;
    if (delay_make_room(d) != 0) return -1;
    d->t[d->head + d->count] = t;
    d->u[d->head + d->count] = u;
    d->count++;
    return 0;
}

/* The value at time t (the last change at or before t; before the first entry: its value).
 * A tolerance of 1e-9 s relative keeps t = t_change + L from falling on the old side by
 * rounding. */
static inline double delay_value(const DelayLine *d, double t) {
    if (d->count == 0) return 0.0;
    const double *ts = d->t + d->head;
    double tq = t + 1e-9 * (1.0 + fabs(t));
    if (tq < ts[0]) return d->u[d->head];
    size_t lo = 0, hi = d->count - 1; /* invariant: ts[lo] <= tq */
    while (lo < hi) {
        size_t mid = lo + (hi - lo + 1) / 2;
        if (ts[mid] <= tq) lo = mid;
        else hi = mid - 1;
    }
    return d->u[d->head + lo];
}

/* The first change strictly after t (INFINITY if none): where a delayed signal jumps. */
static inline double delay_next_change(const DelayLine *d, double t) {
    double tq = t + 1e-9 * (1.0 + fabs(t));
    for (size_t i = 0; i < d->count; i++) { /* few entries lie ahead of t - L: scan */
        size_t k = d->head + d->count - 1 - i;
        if (d->t[k] <= tq) return i == 0 ? INFINITY : d->t[k + 1];
    }
    return d->count ? d->t[d->head] : INFINITY;
}

/* Forget the changes that no lookup at or after t_min can need. */
static inline void delay_prune(DelayLine *d, double t_min) {
    while (d->count > 1 && d->t[d->head + 1] <= t_min) {
        d->head++;
        d->count--;
    }
}

/* Deep copy of the live entries; dst must not own memory. Returns 0 or -1 (out of memory). */
static inline int delay_copy(DelayLine *dst, const DelayLine *src) {
    memset(dst, 0, sizeof(*dst));
    if (src->count == 0) return 0;
    dst->t = malloc(src->count * sizeof(double));
    dst->u = malloc(src->count * sizeof(double));
    if (!dst->t || !dst->u) {
        delay_free(dst);
        return -1;
    }
    memcpy(dst->t, src->t + src->head, src->count * sizeof(double));
    memcpy(dst->u, src->u + src->head, src->count * sizeof(double));
    dst->count = dst->cap = src->count;
    dst->lag = src->lag;
    return 0;
}

#endif
