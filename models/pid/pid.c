/* A sampled PID in a vendor's terms: proportional band Xp, reset time Tn, derivative time Tv.
 *
 * The difference equations are those of the built-in PID (assessment/controllers.py), sample
 * time Ts = the communication step, s = +1 direct / -1 reverse action, j counts samples:
 *
 *   Kp    = 100 / Xp                                            %/K
 *   e_j   = s (r_j - y_j)
 *   D_j   = ad D_{j-1} - bd s (y_j - y_{j-1}),  ad = Tv / (Tv + N Ts), bd = Kp Tv N / (Tv + N Ts)
 *   v_j   = Kp e_j + I_j + D_j + K_z (z_j - z_start)
 *   u_j   = min(max(v_j, u_min), u_max)
 *   I_j+1 = I_j + ci e_j (+ anti-windup),  ci = Kp Ts / Tn (0 when Tn = 0)
 *
 * u_j follows directly from r_j, y_j, z_j (model_evaluate: readable as soon as the inputs are
 * set); doStep then moves I, D and y to the next sample (model_sample). Bumpless start:
 * I_0 = u_start - Kp s (r_0 - y_0) with r_0, y_0 the inputs at initialization.
 */
#include <math.h>

#include "model.h"

#define V (m->v)

typedef struct {
    double kp; /* %/K */
    double ci; /* %/K per sample */
    double ad; /* 1 */
    double bd; /* %/K */
    double bt; /* 1 */
    double sign;
    int anti_windup; /* 0 none, 1 clamping, 2 back-calculation */
} Coefficients;

/* The per-sample coefficients, computed in the same order of operations as the built-in PID
 * so that both give the same numbers. */
static Coefficients coefficients(const Model *m) {
    Coefficients c;
    double ts = V[VR_Ts], tn = V[VR_Tn], tv = V[VR_Tv], n = V[VR_N];
    c.kp = 100.0 / V[VR_Xp];
    c.ci = tn > 0 ? c.kp * ts / tn : 0.0;
    if (tv > 0) {
        c.ad = tv / (tv + n * ts);
        c.bd = c.kp * tv * n / (tv + n * ts);
    } else {
        c.ad = c.bd = 0.0;
    }
    c.anti_windup = tn > 0 ? (int)V[VR_anti_windup] : 0; /* a constant bias cannot wind up */
    c.bt = 0.0;
    if (c.anti_windup == 2) {
        double tt = V[VR_Tt] > 0 ? V[VR_Tt] : (tv > 0 ? sqrt(tn * tv) : tn);
        c.bt = ts / tt;
    }
    c.sign = V[VR_reverse_action] != 0 ? -1.0 : 1.0;
    return c;
}

static double clamp(const Model *m, double x) {
    if (x > V[VR_u_max]) return V[VR_u_max];
    if (x < V[VR_u_min]) return V[VR_u_min];
    return x;
}

/* Returns 0, or -1 with the reason in msg. */
static int check_parameters(const Model *m, char *msg, size_t msg_size) {
    if (!(V[VR_Xp] > 0) || !isfinite(V[VR_Xp])) {
        snprintf(msg, msg_size, "proportional band Xp = %g K must be a positive number", V[VR_Xp]);
        return -1;
    }
    if (!(V[VR_Tn] >= 0)) {
        snprintf(msg, msg_size, "reset time Tn = %g s must not be negative", V[VR_Tn]);
        return -1;
    }
    if (!(V[VR_Tv] >= 0)) {
        snprintf(msg, msg_size, "derivative time Tv = %g s must not be negative", V[VR_Tv]);
        return -1;
    }
    if (!(V[VR_N] > 0)) {
        snprintf(msg, msg_size, "derivative filter N = %g must be positive", V[VR_N]);
        return -1;
    }
    if (!(V[VR_u_max] > V[VR_u_min])) {
        snprintf(msg, msg_size, "u_max = %g %% must be above u_min = %g %%", V[VR_u_max],
                 V[VR_u_min]);
        return -1;
    }
    if (!(V[VR_Ts] > 0)) {
        snprintf(msg, msg_size, "sample time Ts = %g s must be positive", V[VR_Ts]);
        return -1;
    }
    double aw = V[VR_anti_windup];
    if (aw != 0 && aw != 1 && aw != 2) {
        snprintf(msg, msg_size, "anti_windup = %g must be 0 (none), 1 (clamping) or 2 "
                 "(back-calculation)", aw);
        return -1;
    }
    if (V[VR_reverse_action] != 0 && V[VR_reverse_action] != 1) {
        snprintf(msg, msg_size, "reverse_action = %g must be 0 (direct) or 1 (reverse)",
                 V[VR_reverse_action]);
        return -1;
    }
    if (!(V[VR_Tt] >= 0)) {
        snprintf(msg, msg_size, "tracking time Tt = %g s must not be negative", V[VR_Tt]);
        return -1;
    }
    return 0;
}

int model_initialize(Model *m, double time, char *msg, size_t msg_size) {
    (void)time;
    if (check_parameters(m, msg, msg_size) != 0) return -1;
    Coefficients c = coefficients(m);
    double u0 = clamp(m, V[VR_u_start]);
    V[VR_I] = u0 - c.kp * (c.sign * (V[VR_r] - V[VR_y]));
    V[VR_D_prev] = 0.0;
    V[VR_y_prev] = V[VR_y];
    V[VR_z_start] = V[VR_z];
    return 0;
}

void model_evaluate(Model *m, double time) {
    (void)time;
    Coefficients c = coefficients(m);
    V[VR_Kp] = c.kp;
    V[VR_e] = c.sign * (V[VR_r] - V[VR_y]);
    V[VR_P] = c.kp * V[VR_e];
    V[VR_D] = c.ad * V[VR_D_prev] - c.bd * (c.sign * (V[VR_y] - V[VR_y_prev]));
    V[VR_v] = V[VR_P] + V[VR_I] + V[VR_D] + V[VR_K_z] * (V[VR_z] - V[VR_z_start]);
    V[VR_u] = clamp(m, V[VR_v]);
}

int model_record_inputs(Model *m, double time) {
    (void)m;
    (void)time;
    return 0;
}

int model_sample(Model *m, double time, double h, char *msg, size_t msg_size) {
    (void)time;
    if (check_parameters(m, msg, msg_size) != 0) return -1;
    if (fabs(h - V[VR_Ts]) > 1e-9 * V[VR_Ts]) {
        snprintf(msg, msg_size,
                 "the communication step %g s differs from the sample time Ts = %g s; set Ts "
                 "to the communication step",
                 h, V[VR_Ts]);
        return -1;
    }
    Coefficients c = coefficients(m);
    double e = V[VR_e], v = V[VR_v], u = V[VR_u];
    if (c.anti_windup == 1) {
        /* conditional integration: no increment that drives a saturated output further */
        if (!((v > V[VR_u_max] && e > 0.0) || (v < V[VR_u_min] && e < 0.0)))
            V[VR_I] = V[VR_I] + c.ci * e;
    } else if (c.anti_windup == 2) {
        V[VR_I] = V[VR_I] + c.ci * e + c.bt * (u - v);
    } else {
        V[VR_I] = V[VR_I] + c.ci * e;
    }
    V[VR_D_prev] = V[VR_D];
    V[VR_y_prev] = V[VR_y];
    return 0;
}
