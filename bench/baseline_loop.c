/* Baseline for bench_cosim.py: a C program that loads an FMI 2.0 co-simulation FMU's shared
 * library with dlopen and runs closed-loop simulations with a PID in C, the limit any master
 * loop built around the same FMU can reach.
 *
 * Usage: baseline_loop LIB GUID RESOURCE_URI VR_U VR_Y N_INIT N_STEPS REPEATS U_SS R_STEP
 *                      KP TI TD N [VR=VALUE ...]
 * Initialises the FMU with the parameters VR=VALUE and u = U_SS, runs N_INIT steps of 1 s open
 * loop, saves the FMU state there, then REPEATS times: restores the state and runs N_STEPS steps
 * with a PID (clamping anti-windup, derivative on the measurement with filter Td/N, limits
 * 0-100 %, bumpless start at U_SS) on the setpoint R_STEP. Prints the median and minimum time
 * per closed-loop run in ms and y at the end of the last run.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list args;
    (void)env;
    (void)category;
    fprintf(stderr, "[%s:%d] ", name, (int)status);
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void *load(void *lib, const char *name)
{
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "missing %s\n", name);
        exit(2);
    }
    return f;
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    if (argc < 15) {
        fprintf(stderr, "usage: see the comment at the top of baseline_loop.c\n");
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "%s\n", dlerror());
        return 2;
    }
    fmi2InstantiateTYPE *instantiate = load(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = load(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter_init = load(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_init = load(lib, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE *set_real = load(lib, "fmi2SetReal");
    fmi2GetRealTYPE *get_real = load(lib, "fmi2GetReal");
    fmi2DoStepTYPE *do_step = load(lib, "fmi2DoStep");
    fmi2GetFMUstateTYPE *get_state = load(lib, "fmi2GetFMUstate");
    fmi2SetFMUstateTYPE *set_state = load(lib, "fmi2SetFMUstate");

    const fmi2ValueReference vr_u = (fmi2ValueReference)atoi(argv[4]);
    const fmi2ValueReference vr_y = (fmi2ValueReference)atoi(argv[5]);
    const long n_init = atol(argv[6]), n = atol(argv[7]);
    const int repeats = atoi(argv[8]);
    const double u_ss = atof(argv[9]), r = atof(argv[10]);
    const double kp = atof(argv[11]), ti = atof(argv[12]), td = atof(argv[13]);
    const double nf = atof(argv[14]), h = 1.0, u_min = 0.0, u_max = 100.0;

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("baseline", fmi2CoSimulation, argv[2], argv[3], &cb,
                                  fmi2False, fmi2False);
    if (!c)
        return 3;
    for (int i = 15; i < argc; i++) {
        fmi2ValueReference vr = (fmi2ValueReference)atoi(argv[i]);
        const char *eq = strchr(argv[i], '=');
        double v = eq ? atof(eq + 1) : 0.0;
        if (set_real(c, &vr, 1, &v) > fmi2Warning)
            return 4;
    }
    if (setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning || enter_init(c) > fmi2Warning)
        return 4;
    set_real(c, &vr_u, 1, &u_ss);
    if (exit_init(c) > fmi2Warning)
        return 4;
    for (long k = 0; k < n_init; k++)
        if (do_step(c, k * h, h, fmi2False) > fmi2Warning)
            return 5;
    fmi2FMUstate saved = NULL;
    if (get_state(c, &saved) > fmi2Warning)
        return 6;

    double *y = malloc((n + 1) * sizeof(double)), *u = malloc((n + 1) * sizeof(double));
    double *times = malloc(repeats * sizeof(double));
    const double t0 = n_init * h;
    const double ci = kp * h / ti, ad = td / (td + nf * h), bd = kp * td * nf / (td + nf * h);
    for (int rep = 0; rep < repeats; rep++) {
        double start = now();
        if (set_state(c, saved) > fmi2Warning)
            return 6;
        get_real(c, &vr_y, 1, &y[0]);
        /* bumpless: the first output at (r, y0) equals u_ss */
        double integral = u_ss - kp * (r - y[0]), d = 0.0, y_prev = y[0];
        for (long k = 0;; k++) {
            double e = r - y[k];
            d = ad * d - bd * (y[k] - y_prev);
            double v = kp * e + integral + d;
            double uk = v > u_max ? u_max : v < u_min ? u_min : v;
            if (!((v > u_max && e > 0) || (v < u_min && e < 0)))
                integral += ci * e;
            y_prev = y[k];
            u[k] = uk;
            if (k == n)
                break;
            set_real(c, &vr_u, 1, &uk);
            if (do_step(c, t0 + k * h, h, fmi2False) > fmi2Warning)
                return 5;
            get_real(c, &vr_y, 1, &y[k + 1]);
        }
        times[rep] = now() - start;
    }
    qsort(times, repeats, sizeof(double), cmp);
    printf("%.6f %.6f %.17g %.17g\n", 1e3 * times[repeats / 2], 1e3 * times[0], y[n], u[n]);
    return 0;
}
