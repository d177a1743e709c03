/* The step guard of the simulation sandbox (assessment/loop/sandbox.py).
 *
 * The compiled loop and the Python loop call an FMU's doStep through a function address; in a
 * sandboxed process that address is one of the guards below instead. A guard writes the
 * communication point into the slots the supervising parent shares with this process, counts
 * the step (the parent's measure of progress) and marks that the FMU's code runs, then calls
 * the FMU's own doStep. After a crash or a hang the parent reads where it happened.
 *
 * slots[0]: t of the last doStep (s); slots[1]: steps so far; slots[2]: 2 or 3 while
 * fmi2DoStep or fmi3DoStep runs, 0 otherwise.
 */
#include <stdbool.h>
#include <stddef.h>

typedef int (*do_step2)(void *, double, double, int);
typedef int (*do_step3)(void *, double, double, bool, bool *, bool *, bool *, double *);

#define LC_GUARD_MAX 64
#define LC_FATAL 4

static volatile double *slots;
static struct {
    void *instance;
    void *real;
} table[LC_GUARD_MAX];

void lc_guard_attach(double *shared) { slots = shared; }

/* Remember the FMU's own doStep of an instance; 0, or -1 when the table is full. */
int lc_guard_register(void *instance, void *real) {
    for (int i = 0; i < LC_GUARD_MAX; i++) {
        if (table[i].instance == instance || table[i].instance == NULL) {
            table[i].instance = instance;
            table[i].real = real;
            return 0;
        }
    }
    return -1;
}

static void *lookup(void *instance) {
    for (int i = 0; i < LC_GUARD_MAX && table[i].instance != NULL; i++)
        if (table[i].instance == instance) return table[i].real;
    return NULL;
}

static void enter(double t, int version) {
    if (slots) {
        slots[0] = t;
        slots[1] += 1;
        slots[2] = version;
    }
}

static void leave(void) {
    if (slots) slots[2] = 0;
}

int lc_guard_do_step2(void *c, double t, double h, int no_prior) {
    do_step2 real = (do_step2)lookup(c);
    if (real == NULL) return LC_FATAL;
    enter(t, 2);
    int status = real(c, t, h, no_prior);
    leave();
    return status;
}

int lc_guard_do_step3(void *c, double t, double h, bool no_prior, bool *event, bool *term,
                      bool *early, double *last) {
    do_step3 real = (do_step3)lookup(c);
    if (real == NULL) return LC_FATAL;
    enter(t, 3);
    int status = real(c, t, h, no_prior, event, term, early, last);
    leave();
    return status;
}
