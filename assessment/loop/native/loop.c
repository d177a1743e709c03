/* The master loop of one closed-loop (or open-loop) co-simulation run, compiled.
 *
 * Python hands over the FMU's own fmi2DoStep/fmi2SetReal/fmi2GetReal (or fmi3DoStep/
 * fmi3SetFloat64/fmi3GetFloat64) function pointers and instance pointer, as loaded by fmpy, the
 * value reference arrays and preallocated arrays; this file steps the FMU and runs the PID of
 * assessment/loop/controllers.py with the same equations in the same order of operations:
 *
 *   e_j = s (r_j - y_j)
 *   D_j = ad D_{j-1} - bd s (y_j - y_{j-1})
 *   v_j = Kp e_j + I_j + D_j,  u_j = min(max(v_j, u_min), u_max)
 *   I_{j+1} = I_j + ci e_j          (none; clamping skips it while saturated further;
 *                                    conditional integration while saturated at all)
 *   I_{j+1} = I_j + ci e_j + bt (u_j - v_j)   (back calculation)
 *
 * Step k: u[k] from y[k], r[k]; set all inputs (u * u_scale, r, z) in one call; step from
 * t = t0 + k h (time from the step counter, never accumulated); get all outputs in one call.
 * After the last step u[n] is computed from y[n] as well, so every array holds n + 1 values.
 * doStep gets noSetFMUStatePriorToCurrentPoint = false: every run of a scenario restores the
 * FMU state saved at the start of the window, an earlier point.
 *
 * Early abandonment: with kpi set (1 IAE, 2 ITAE, 3 ISE, 4 ITSE), the loop sums that KPI of
 * e = r - y over tau = k h by the trapezoidal rule as the samples come in; its integrand is
 * never negative, so the running sum only grows, and once it exceeds limit the final KPI does
 * too: the run stops there (LC_ABANDONED, running = the sum, done = samples computed).
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>

typedef int (*fmi2DoStepFn)(void *, double, double, int);
typedef int (*fmi2SetRealFn)(void *, const unsigned int *, size_t, const double *);
typedef int (*fmi2GetRealFn)(void *, const unsigned int *, size_t, double *);
typedef int (*fmi3DoStepFn)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*fmi3SetFloat64Fn)(void *, const unsigned int *, size_t, const double *, size_t);
typedef int (*fmi3GetFloat64Fn)(void *, const unsigned int *, size_t, double *, size_t);

/* Keep in sync with assessment/loop/native/__init__.py (_Fmu, _Pid, _Io, _Result). */
typedef struct {
    int fmi_version; /* 2 or 3 */
    void *instance;
    void *do_step;
    void *set_real;
    void *get_real;
} lc_fmu;

typedef struct {
    double kp, ci, ad, bd, bt, u_min, u_max, sign;
    int anti_windup; /* 0 none, 1 clamping, 2 back calculation, 3 conditional integration */
    int ratio;       /* communication steps per controller sample */
    int enabled;     /* 0: open loop, u[] is given */
    /* state */
    double integral, derivative, y_prev, u_hold;
    long counter;
} lc_pid;

typedef struct {
    long n_steps;
    double t0, h, u_scale;
    size_t n_in;             /* u, then r if the FMU takes it, then the z inputs */
    const unsigned int *vr_in;
    int has_r;
    size_t n_z;
    const double *r;         /* (n_steps + 1) */
    const double *z;         /* (n_z, n_steps + 1), row-major */
    size_t n_out;            /* y, then the recorded outputs */
    const unsigned int *vr_out;
    double *y;               /* (n_steps + 1) */
    double *u;               /* (n_steps + 1); input when the PID is disabled */
    double *extra;           /* (n_out - 1, n_steps + 1), row-major */
    double *in_buf;          /* (n_in) scratch */
    double *out_buf;         /* (n_out) scratch */
    int kpi;                 /* 0: no running KPI; 1 iae, 2 itae, 3 ise, 4 itse */
    double limit;            /* stop once the running KPI exceeds it */
    double running;          /* out: the running KPI */
    long done;               /* out: samples computed (n_steps + 1 when the run completed) */
} lc_io;

enum {
    LC_OK = 0,
    LC_DO_STEP = 1,
    LC_SET = 2,
    LC_GET = 3,
    LC_NOT_FINITE = 4,
    LC_TERMINATED = 5,
    LC_ABANDONED = 6
};

typedef struct {
    int reason;      /* LC_* */
    int status;      /* the FMU's status code of the failing call */
    long step;       /* the step k at which it failed */
    double time;     /* t0 + k h */
} lc_result;

static double pid_step(lc_pid *c, double r, double y)
{
    long k = c->counter;
    c->counter = k + 1;
    if (k % c->ratio != 0)
        return c->u_hold;
    double e = c->sign * (r - y);
    double d = c->ad * c->derivative - c->bd * (c->sign * (y - c->y_prev));
    double v = c->kp * e + c->integral + d;
    double u = v;
    if (u > c->u_max)
        u = c->u_max;
    else if (u < c->u_min)
        u = c->u_min;
    if (c->anti_windup == 1) {
        if (!((v > c->u_max && e > 0.0) || (v < c->u_min && e < 0.0)))
            c->integral = c->integral + c->ci * e;
    } else if (c->anti_windup == 2) {
        c->integral = c->integral + c->ci * e + c->bt * (u - v);
    } else if (c->anti_windup == 3) {
        if (v <= c->u_max && v >= c->u_min)
            c->integral = c->integral + c->ci * e;
    } else {
        c->integral = c->integral + c->ci * e;
    }
    c->derivative = d;
    c->y_prev = y;
    c->u_hold = u;
    return u;
}

static int set_inputs(const lc_fmu *f, const lc_io *io)
{
    if (f->fmi_version == 3)
        return ((fmi3SetFloat64Fn)f->set_real)(f->instance, io->vr_in, io->n_in, io->in_buf,
                                               io->n_in);
    return ((fmi2SetRealFn)f->set_real)(f->instance, io->vr_in, io->n_in, io->in_buf);
}

static int get_outputs(const lc_fmu *f, const lc_io *io)
{
    if (f->fmi_version == 3)
        return ((fmi3GetFloat64Fn)f->get_real)(f->instance, io->vr_out, io->n_out, io->out_buf,
                                               io->n_out);
    return ((fmi2GetRealFn)f->get_real)(f->instance, io->vr_out, io->n_out, io->out_buf);
}

static void store_outputs(const lc_io *io, long k)
{
    long stride = io->n_steps + 1;
    io->y[k] = io->out_buf[0];
    for (size_t j = 1; j < io->n_out; j++)
        io->extra[(j - 1) * stride + k] = io->out_buf[j];
}

/* The integrand of the running KPI at sample k (tau = k h). */
static double integrand(int kpi, double e, double tau)
{
    switch (kpi) {
    case 1:
        return fabs(e);
    case 2:
        return tau * fabs(e);
    case 3:
        return e * e;
    default:
        return tau * e * e;
    }
}

static int fail(lc_result *res, int reason, int status, long k, const lc_io *io)
{
    res->reason = reason;
    res->status = status;
    res->step = k;
    res->time = io->t0 + (double)k * io->h;
    return reason;
}

/* Runs io->n_steps steps; returns LC_OK or the reason of the failure (details in res). */
int loopcheck_run(const lc_fmu *f, lc_pid *pid, lc_io *io, lc_result *res)
{
    long n = io->n_steps, stride = n + 1;
    size_t i0 = io->has_r ? 2 : 1;
    int status;

    res->reason = LC_OK;
    res->status = 0;
    res->step = -1;
    res->time = io->t0;

    status = get_outputs(f, io);
    if (status > 1)
        return fail(res, LC_GET, status, 0, io);
    store_outputs(io, 0);
    io->done = 1;
    io->running = 0.0;
    double g_prev = io->kpi ? integrand(io->kpi, io->r[0] - io->y[0], 0.0) : 0.0;

    for (long k = 0; k < n; k++) {
        double t = io->t0 + (double)k * io->h;
        if (!isfinite(io->y[k]))
            return fail(res, LC_NOT_FINITE, 0, k, io);
        if (pid->enabled)
            io->u[k] = pid_step(pid, io->r[k], io->y[k]);
        io->in_buf[0] = io->u[k] * io->u_scale;
        if (io->has_r)
            io->in_buf[1] = io->r[k];
        for (size_t j = 0; j < io->n_z; j++)
            io->in_buf[i0 + j] = io->z[j * stride + k];
        status = set_inputs(f, io);
        if (status > 1)
            return fail(res, LC_SET, status, k, io);
        if (f->fmi_version == 3) {
            bool event = false, terminate = false, early = false;
            double last = t;
            status = ((fmi3DoStepFn)f->do_step)(f->instance, t, io->h, false, &event,
                                                &terminate, &early, &last);
            if (status > 1)
                return fail(res, LC_DO_STEP, status, k, io);
            if (terminate)
                return fail(res, LC_TERMINATED, status, k, io);
        } else {
            status = ((fmi2DoStepFn)f->do_step)(f->instance, t, io->h, 0);
            if (status > 1)
                return fail(res, LC_DO_STEP, status, k, io);
        }
        status = get_outputs(f, io);
        if (status > 1)
            return fail(res, LC_GET, status, k + 1, io);
        store_outputs(io, k + 1);
        io->done = k + 2;
        if (io->kpi) {
            double g = integrand(io->kpi, io->r[k + 1] - io->y[k + 1], (double)(k + 1) * io->h);
            io->running += 0.5 * io->h * (g_prev + g);
            g_prev = g;
            if (io->running > io->limit)
                return fail(res, LC_ABANDONED, 0, k + 1, io);
        }
    }
    if (!isfinite(io->y[n]))
        return fail(res, LC_NOT_FINITE, 0, n, io);
    if (pid->enabled)
        io->u[n] = pid_step(pid, io->r[n], io->y[n]);
    return LC_OK;
}
