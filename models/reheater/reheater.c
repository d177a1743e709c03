/* AHU reheater: a counterflow air-to-water coil on a hydraulic mixing module.
 *
 *   secondary supply --(supply pipe)--> valve port A --+
 *                                                      mix --> module volume (T_f sensor)
 *   coil return --(return pipe)--> splits: to port B --+        |
 *                                  rest back to the secondary   v
 *                                             forward pipe --> coil (pump in this circuit)
 *
 * The pump sets the primary flow (proportional to its speed, at least speed_min); the valve
 * sets the share of it drawn from the supply. Every water volume is a well-mixed cell, so a
 * pipe of n cells gives a transport delay (with dispersion) that shrinks as the flow grows.
 * Air passes the coil without storage; each coil cell heats it with the effectiveness
 * 1 - exp(-UA_cell / (m_air cp_air)). The coil's overall conductance follows the flows
 * (water side ~ m_w^n_water, air side ~ m_air^n_air) and is fitted at initialization so that
 * the cell model delivers the datasheet capacity Q_nom at the datasheet point.
 */
#include <math.h>

#include "model.h"

#define V (m->v)
#define RHO_W 995.0  /* kg/m3 */
#define CP_W 4180.0  /* J/(kg K) */
#define RHO_A 1.2    /* kg/m3 */
#define CP_A 1006.0  /* J/(kg K) */
#define N_COIL 4
#define N_SUP 2
#define N_FWD 3
#define N_RET 3
#define PI 3.14159265358979323846

static const int SUP[N_SUP] = {VR_T_sup_1, VR_T_sup_2};
static const int FWD[N_FWD] = {VR_T_fwd_1, VR_T_fwd_2, VR_T_fwd_3};
static const int COIL[N_COIL] = {VR_T_coil_1, VR_T_coil_2, VR_T_coil_3, VR_T_coil_4};
static const int RET[N_RET] = {VR_T_ret_1, VR_T_ret_2, VR_T_ret_3};
static const int DSUP[N_SUP] = {VR_der_T_sup_1, VR_der_T_sup_2};
static const int DFWD[N_FWD] = {VR_der_T_fwd_1, VR_der_T_fwd_2, VR_der_T_fwd_3};
static const int DCOIL[N_COIL] = {VR_der_T_coil_1, VR_der_T_coil_2, VR_der_T_coil_3,
                                  VR_der_T_coil_4};
static const int DRET[N_RET] = {VR_der_T_ret_1, VR_der_T_ret_2, VR_der_T_ret_3};

static double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* Relative opening of the supply port A at position pos (%): linear, or equal percentage
 * modified to close tightly. The bypass port B is linear and opens as A closes. */
static double port_a_opening(const Model *m, double pos) {
    double x = clamp(pos / 100.0, 0.0, 1.0);
    if (V[VR_valve_characteristic] < 0.5) return x;
    double r = fmax(V[VR_valve_rangeability], 1.0001);
    return (pow(r, x - 1.0) - 1.0 / r) / (1.0 - 1.0 / r);
}

/* Flows through the valve's ports (kg/s) for the pump flow m_w, from the pressure balance at
 * the valve: port A sees the supply's differential pressure dp_supply plus the pump's
 * suction, port B only the suction, each with m = k sqrt(dp) (k in kg/(s Pa^0.5)). Port A's
 * conductance includes the supply circuit's resistance, sized by the valve authority. Where
 * the supply pushes more than the pump draws, B flows backwards (*m_b < 0). */
static void valve_flows(const Model *m, double pos, double m_w, double *m_a, double *m_b) {
    double kvs = RHO_W * V[VR_valve_kvs] / 3600.0 / sqrt(1e5);
    double n = clamp(V[VR_valve_authority], 1e-3, 1.0);
    double fa = port_a_opening(m, pos), fb = 1.0 - clamp(pos / 100.0, 0.0, 1.0);
    /* valve and supply circuit in series: 1/k^2 = 1/(kvs fa)^2 + (1/N - 1)/kvs^2 */
    double ka = fa > 0 ? kvs / sqrt(1.0 / (fa * fa) + 1.0 / n - 1.0) : 0.0;
    double kb = kvs * fb;
    double dp = fmax(V[VR_dp_supply], 0.0);
    if (ka <= 0.0) { /* A closed: all through B */
        *m_a = 0.0;
        *m_b = m_w;
        return;
    }
    if (kb <= 0.0) { /* B closed: all through A */
        *m_a = m_w;
        *m_b = 0.0;
        return;
    }
    double free_a = ka * sqrt(dp); /* A's flow when the pump draws nothing */
    if (m_w >= free_a) {
        /* suction s = a^2: ka sqrt(dp + a^2) + kb a = m_w, a quadratic in a */
        double c = ka * ka * dp - m_w * m_w; /* <= 0 */
        double a = -2.0 * c / (2.0 * m_w * kb + 2.0 * ka * sqrt(fmax(m_w * m_w - (ka * ka - kb * kb) * dp, 0.0)));
        *m_b = kb * a;
        *m_a = m_w - *m_b;
    } else {
        /* over-pressure p = b^2 at the mixing point: ka sqrt(dp - b^2) - kb b = m_w */
        double c = m_w * m_w - ka * ka * dp; /* < 0 */
        double b = -2.0 * c / (2.0 * m_w * kb + 2.0 * ka * sqrt(fmax((ka * ka + kb * kb) * dp - m_w * m_w, 0.0)));
        *m_b = -kb * b;
        *m_a = m_w - *m_b;
    }
}

/* Primary volume flow (m3/s) at pump speed `speed` (%). By the affinity laws the pump's
 * pressure rise at speed s (share of full speed) and flow Q is s^2 H0 - a Q^2 (H0 =
 * dp_pump_max, the pressure rise at full speed and zero flow); the circuit takes r Q^2 plus
 * the opening pressure dp_check_open of the gravity brake in the forward line. So the flow
 * starts only when s^2 H0 exceeds dp_check_open: Q = Q_max sqrt(x), x = (s^2 - c) / (1 - c),
 * c = dp_check_open / H0, and a + r follows from Q_max = V_flow_max at full speed. The
 * brake's plate lifts over the first BRAKE_LIFT of x (its flow there grows linearly with
 * the excess pressure: sqrt(x) -> x sqrt((1 + BRAKE_LIFT) / (x + BRAKE_LIFT)), still
 * V_flow_max at full speed), so the flow has no infinite slope at the opening, which no
 * integrator resolves. */
#define BRAKE_LIFT 1e-4
static double primary_flow(const Model *m, double speed) {
    double s = clamp(speed / 100.0, 0.0, 1.0);
    double c = V[VR_dp_check_open] / V[VR_dp_pump_max];
    double x = fmax(s * s - c, 0.0) / (1.0 - c);
    if (c <= 0.0) return V[VR_V_flow_max] * sqrt(x);
    return V[VR_V_flow_max] * x / sqrt(x + BRAKE_LIFT) * sqrt(1.0 + BRAKE_LIFT);
}

static double nominal_water_flow(const Model *m) { /* kg/s */
    return V[VR_Q_nom] / (CP_W * (V[VR_T_w_in_nom] - V[VR_T_w_out_nom]));
}

#define STAGNANT_SHARE 0.01
/* Overall coil conductance (W/K) at water flow m_w and air flow m_a (kg/s), given UA_nom. */
static double coil_conductance(const Model *m, double ua_nom, double m_w, double m_a) {
    double r = V[VR_hA_ratio];
    /* stagnant water still conducts: the water side keeps STAGNANT_SHARE of its nominal
     * conductance at zero flow */
    double hw = ua_nom * (r + 1.0) *
                fmax(pow(fmax(m_w, 0.0) / nominal_water_flow(m), V[VR_n_water]), STAGNANT_SHARE);
    double ha = ua_nom * (r + 1.0) / r *
                pow(fmax(m_a, 0.0) / (RHO_A * V[VR_V_air_nom]), V[VR_n_air]);
    if (hw <= 0.0 || ha <= 0.0) return 0.0;
    return 1.0 / (1.0 / hw + 1.0 / ha);
}

/* Steady heat flow (W) of the cell model with conductance ua, flows m_w, m_a (kg/s), water
 * inlet tw_in, air inlet ta_in. The cell chain is affine in the water outlet temperature, so
 * two sweeps from the water outlet backwards give it exactly. */
static double coil_steady_heat(double ua, double m_w, double m_a, double tw_in, double ta_in) {
    double e = exp(-ua / N_COIL / (m_a * CP_A));
    double c_w = m_w * CP_W, c_a = m_a * CP_A;
    double inlet_of[2], guess[2] = {ta_in, tw_in};
    for (int k = 0; k < 2; k++) {
        double tw = guess[k], ta = ta_in; /* water outlet cell, its air inlet */
        for (int i = N_COIL - 1; i >= 0; i--) {
            double q = c_a * (1.0 - e) * (tw - ta);
            ta += q / c_a;
            tw += q / c_w; /* the water upstream of cell i */
        }
        inlet_of[k] = tw;
    }
    double slope = (inlet_of[1] - inlet_of[0]) / (guess[1] - guess[0]);
    double tw_out = guess[0] + (tw_in - inlet_of[0]) / slope;
    return c_w * (tw_in - tw_out);
}

/* UA_nom (W/K) such that the cell model gives Q_nom at the datasheet point, by bisection in
 * log(UA). Returns a negative number when Q_nom is out of reach. */
static double fit_nominal_conductance(const Model *m) {
    double m_w = nominal_water_flow(m), m_a = RHO_A * V[VR_V_air_nom];
    double tw = V[VR_T_w_in_nom], ta = V[VR_T_air_in_nom], q = V[VR_Q_nom];
    double lo = log(1e-3), hi = log(1e8);
    if (coil_steady_heat(exp(hi), m_w, m_a, tw, ta) < q) return -1.0;
    for (int i = 0; i < 200 && hi - lo > 1e-13; i++) {
        double mid = 0.5 * (lo + hi);
        if (coil_steady_heat(exp(mid), m_w, m_a, tw, ta) < q) lo = mid;
        else hi = mid;
    }
    return exp(0.5 * (lo + hi));
}

int model_initialize(Model *m, double time, char *msg, size_t msg_size) {
    (void)time;
    REQUIRE(V[VR_Q_nom] > 0, "Q_nom = %g W must be positive", V[VR_Q_nom]);
    REQUIRE(V[VR_T_w_in_nom] > V[VR_T_w_out_nom] && V[VR_T_w_out_nom] > V[VR_T_air_in_nom],
            "the datasheet point needs T_w_in_nom > T_w_out_nom > T_air_in_nom");
    REQUIRE(V[VR_V_air_nom] > 0 && V[VR_hA_ratio] > 0, "V_air_nom and hA_ratio must be positive");
    REQUIRE(V[VR_V_coil] > 0 && V[VR_C_coil_metal] >= 0, "V_coil must be positive");
    REQUIRE(V[VR_V_flow_max] > 0, "V_flow_max = %g m3/s must be positive", V[VR_V_flow_max]);
    REQUIRE(V[VR_speed_min] > 0 && V[VR_speed_min] <= 100, "speed_min must be in (0, 100] %%");
    REQUIRE(V[VR_dp_check_open] >= 0 && V[VR_dp_pump_max] > V[VR_dp_check_open],
            "dp_pump_max = %g Pa must exceed dp_check_open = %g Pa >= 0", V[VR_dp_pump_max],
            V[VR_dp_check_open]);
    REQUIRE(V[VR_pipe_diameter] > 0 && V[VR_L_supply] > 0 && V[VR_L_forward] > 0 &&
                V[VR_L_return] > 0 && V[VR_V_module] > 0,
            "pipe diameter, lengths and V_module must be positive");
    REQUIRE(V[VR_pump_ramp_time] > 0 && V[VR_valve_running_time] > 0,
            "pump_ramp_time and valve_running_time must be positive");
    REQUIRE(V[VR_pump_time_constant] > 0 && V[VR_valve_time_constant] > 0 &&
                V[VR_tau_air_sensor] > 0 && V[VR_tau_water_sensor] > 0,
            "actuator and sensor time constants must be positive");
    REQUIRE(V[VR_pump_kp] > 0 && V[VR_pump_ti] > 0 && V[VR_valve_kp] > 0 && V[VR_valve_ti] > 0,
            "the internal PI gains and integral times must be positive");
    double ua = fit_nominal_conductance(m);
    REQUIRE(ua > 0,
            "Q_nom = %g W cannot be reached at the datasheet point (water %g -> %g K, air %g K)",
            V[VR_Q_nom], V[VR_T_w_in_nom], V[VR_T_w_out_nom], V[VR_T_air_in_nom]);
    V[VR_UA_nom] = ua;
    double t0 = V[VR_T_start];
    for (int i = 0; i < N_SUP; i++) V[SUP[i]] = t0;
    for (int i = 0; i < N_FWD; i++) V[FWD[i]] = t0;
    for (int i = 0; i < N_COIL; i++) V[COIL[i]] = t0;
    for (int i = 0; i < N_RET; i++) V[RET[i]] = t0;
    V[VR_T_mix] = V[VR_T_air_sensor] = V[VR_T_f_sensor] = V[VR_T_return_sensor] = t0;
    V[VR_pump_actual] = clamp(V[VR_pump_speed], 0.0, 100.0);
    V[VR_valve_actual] = clamp(V[VR_valve_position], 0.0, 100.0);
    /* The internal PIs start from the commanded inputs (bumpless). */
    V[VR_pump_integral] = V[VR_pump_actual] * V[VR_pump_ti] / V[VR_pump_kp];
    V[VR_valve_integral] = V[VR_valve_actual] * V[VR_valve_ti] / V[VR_valve_kp];
    return 0;
}

/* PI with clamping anti-windup: the output (%) and the integrator's derivative. While the
 * steady start iterates, an output beyond its limit drives the integral back to the value at
 * which the unclamped output equals the limit (tracking with the time constant
 * STEADY_TRACKING * ti): the steady state of a saturated PI then has its integral at the
 * limit (the output a hair beyond it), not wherever the iteration left it, and the output
 * leaves the limit as soon as the error falls. */
#define STEADY_TRACKING 1e-6
static double pi_output(const Model *m, double kp, double ti, double e, double integral,
                        double *d_integral) {
    double u = kp * (e + integral / ti);
    double u_sat = clamp(u, 0.0, 100.0);
    if (m->solving_steady) {
        *d_integral = e + (u_sat - u) / kp / STEADY_TRACKING;
        return u_sat;
    }
    int wound = (u > 100.0 && e > 0.0) || (u < 0.0 && e < 0.0);
    *d_integral = wound ? 0.0 : e;
    return u_sat;
}

/* One pipe of n cells with inflow m_w (kg/s) at t_in; returns the heat loss (W). */
static double pipe(Model *m, const int *cell, const int *der, int n, double length, double m_w,
                   double t_in) {
    double area = PI * V[VR_pipe_diameter] * V[VR_pipe_diameter] / 4.0;
    double c = RHO_W * CP_W * area * length / n;
    double ua = V[VR_UA_pipe] * length / n;
    double loss = 0.0, up = t_in;
    for (int i = 0; i < n; i++) {
        double t = V[cell[i]], l = ua * (t - V[VR_T_env]);
        V[der[i]] = (m_w * CP_W * (up - t) - l) / c;
        loss += l;
        up = t;
    }
    return loss;
}

void model_evaluate(Model *m, double time) {
    (void)time;
    /* controllers and actuators */
    double d_int;
    double pump_cmd = clamp(V[VR_pump_speed], 0.0, 100.0);
    V[VR_der_pump_integral] = 0.0;
    if (V[VR_pump_control] != 0) {
        pump_cmd = pi_output(m, V[VR_pump_kp], V[VR_pump_ti],
                             V[VR_T_air_set] - V[VR_T_air_sensor], V[VR_pump_integral], &d_int);
        V[VR_der_pump_integral] = d_int;
    }
    double valve_cmd = clamp(V[VR_valve_position], 0.0, 100.0);
    V[VR_der_valve_integral] = 0.0;
    if (V[VR_valve_control] != 0) {
        valve_cmd = pi_output(m, V[VR_valve_kp], V[VR_valve_ti],
                              V[VR_T_f_set] - V[VR_T_f_sensor], V[VR_valve_integral], &d_int);
        V[VR_der_valve_integral] = d_int;
    }
    V[VR_pump_command] = pump_cmd;
    V[VR_valve_command] = valve_cmd;
    /* actuators: a first-order lag, no faster than their ramp (the frequency converter's
     * acceleration ramp, the valve motor's running time for the full stroke) */
    double pump_rate = m->solving_steady ? INFINITY : 100.0 / V[VR_pump_ramp_time];
    double valve_rate = m->solving_steady ? INFINITY : 100.0 / V[VR_valve_running_time];
    V[VR_der_pump_actual] = clamp((pump_cmd - V[VR_pump_actual]) / V[VR_pump_time_constant],
                                  -pump_rate, pump_rate);
    V[VR_der_valve_actual] = clamp((valve_cmd - V[VR_valve_actual]) / V[VR_valve_time_constant],
                                   -valve_rate, valve_rate);

    /* hydraulics */
    double v_flow = primary_flow(m, fmax(V[VR_pump_actual], V[VR_speed_min]));
    double m_w = RHO_W * v_flow;
    double m_s, m_b; /* through the supply port A and the bypass port B */
    valve_flows(m, V[VR_valve_actual], m_w, &m_s, &m_b);
    double t_sup = V[SUP[N_SUP - 1]], t_ret = V[RET[N_RET - 1]];
    V[VR_V_flow_primary] = v_flow;
    V[VR_V_flow_supply] = m_s / RHO_W;
    V[VR_supply_fraction] = m_b < 0.0 ? 1.0 : (m_w > 0.0 ? m_s / m_w : 0.0);

    /* water: supply pipe, mixing volume, forward pipe */
    double loss = pipe(m, SUP, DSUP, N_SUP, V[VR_L_supply], m_s, V[VR_T_supply]);
    /* B flowing backwards carries supply water straight to the return */
    double t_mix_in = m_b < 0.0 ? t_sup : (m_w > 0.0 ? (m_s * t_sup + m_b * t_ret) / m_w : t_sup);
    double c_mix = RHO_W * CP_W * V[VR_V_module];
    V[VR_der_T_mix] = m_w * CP_W * (t_mix_in - V[VR_T_mix]) / c_mix;
    loss += pipe(m, FWD, DFWD, N_FWD, V[VR_L_forward], m_w, V[VR_T_mix]);

    /* coil: water cells 1 -> 4, air the other way */
    double m_a = RHO_A * fmax(V[VR_V_air], 0.0);
    double ua = coil_conductance(m, V[VR_UA_nom], m_w, m_a);
    double c_cell = (RHO_W * CP_W * V[VR_V_coil] + V[VR_C_coil_metal]) / N_COIL;
    double q_air = 0.0, ta = V[VR_T_air_in];
    double q_cell[N_COIL];
    if (m_a > 1e-9) {
        double e = exp(-ua / N_COIL / (m_a * CP_A));
        for (int i = N_COIL - 1; i >= 0; i--) {
            q_cell[i] = m_a * CP_A * (1.0 - e) * (V[COIL[i]] - ta);
            ta += q_cell[i] / (m_a * CP_A);
            q_air += q_cell[i];
        }
    } else { /* no air flow: the air in the coil takes the temperature of the water */
        for (int i = 0; i < N_COIL; i++) q_cell[i] = 0.0;
        ta = V[COIL[0]];
    }
    double up = V[FWD[N_FWD - 1]];
    for (int i = 0; i < N_COIL; i++) {
        V[DCOIL[i]] = (m_w * CP_W * (up - V[COIL[i]]) - q_cell[i]) / c_cell;
        up = V[COIL[i]];
    }
    loss += pipe(m, RET, DRET, N_RET, V[VR_L_return], m_w, V[COIL[N_COIL - 1]]);

    /* sensors */
    V[VR_der_T_air_sensor] = (ta - V[VR_T_air_sensor]) / V[VR_tau_air_sensor];
    V[VR_der_T_f_sensor] = (V[FWD[N_FWD - 1]] - V[VR_T_f_sensor]) / V[VR_tau_water_sensor];
    V[VR_der_T_return_sensor] =
        (V[RET[N_RET - 1]] - V[VR_T_return_sensor]) / V[VR_tau_water_sensor];

    /* outputs and the energy balance */
    V[VR_T_air_out_true] = ta;
    V[VR_T_air_out] = V[VR_T_air_sensor];
    V[VR_T_f_out] = V[VR_T_f_sensor];
    V[VR_T_return] = V[VR_T_return_sensor];
    V[VR_Q_flow] = q_air;
    V[VR_UA_coil] = ua;
    V[VR_Q_water] = m_w * CP_W * (V[FWD[N_FWD - 1]] - V[COIL[N_COIL - 1]]);
    /* back to the secondary: the coil return not taken by B, plus B's backflow */
    V[VR_Q_supply] = m_s * CP_W * V[VR_T_supply] -
                     (m_b >= 0.0 ? m_s * CP_W * t_ret : CP_W * (m_w * t_ret - m_b * t_sup));
    V[VR_Q_loss] = loss;
    double area = PI * V[VR_pipe_diameter] * V[VR_pipe_diameter] / 4.0;
    double du = c_mix * V[VR_der_T_mix];
    for (int i = 0; i < N_SUP; i++)
        du += RHO_W * CP_W * area * V[VR_L_supply] / N_SUP * V[DSUP[i]];
    for (int i = 0; i < N_FWD; i++)
        du += RHO_W * CP_W * area * V[VR_L_forward] / N_FWD * V[DFWD[i]];
    for (int i = 0; i < N_RET; i++)
        du += RHO_W * CP_W * area * V[VR_L_return] / N_RET * V[DRET[i]];
    for (int i = 0; i < N_COIL; i++) du += c_cell * V[DCOIL[i]];
    V[VR_dU_dt] = du;
}

int model_record_inputs(Model *m, double time) {
    (void)m;
    (void)time;
    return 0;
}
