/* A room heated by a radiator on a valve.
 *
 * The valve sets the water flow (installed characteristic with authority). The radiator is
 * three cells of water and steel along the flow; each gives K/3 (T_cell - T_air)^n (EN 442),
 * a share to the walls by radiation and the rest to the air. The air (with furniture) and the
 * building mass exchange heat; the mass loses heat through the envelope, the air by
 * ventilation. The radiator constant K comes from the datasheet point at initialization.
 */
#include <math.h>

#include "model.h"

#define V (m->v)
#define RHO_W 995.0 /* kg/m3 */
#define CP_W 4180.0 /* J/(kg K) */
#define N_RAD 3

static const int RAD[N_RAD] = {VR_T_rad_1, VR_T_rad_2, VR_T_rad_3};
static const int DRAD[N_RAD] = {VR_der_T_rad_1, VR_der_T_rad_2, VR_der_T_rad_3};

static double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* Radiator output of one cell: sign-preserving power law, W. */
static double cell_heat(double k, double n, double dt) {
    return dt >= 0 ? k / N_RAD * pow(dt, n) : -k / N_RAD * pow(-dt, n);
}

/* Relative flow at position pos (%): inherent characteristic f (linear or equal percentage
 * closing tightly) installed with authority N: q = f / sqrt(N + (1 - N) f^2). */
static double valve_flow_fraction(const Model *m, double pos) {
    double x = clamp(pos / 100.0, 0.0, 1.0);
    double f = x;
    if (V[VR_valve_characteristic] >= 0.5) {
        double r = fmax(V[VR_valve_rangeability], 1.0001);
        f = (pow(r, x - 1.0) - 1.0 / r) / (1.0 - 1.0 / r);
    }
    double n = clamp(V[VR_valve_authority], 1e-3, 1.0);
    return f / sqrt(n + (1.0 - n) * f * f);
}

/* Steady output (W) of the cell chain with constant k at flow m_w (kg/s), inlet t_in, room
 * t_room: each cell's temperature by bisection (its balance is monotone in it). */
static double radiator_steady_heat(double k, double n, double m_w, double t_in, double t_room) {
    double up = t_in;
    for (int i = 0; i < N_RAD; i++) {
        double lo = t_room, hi = up;
        for (int it = 0; it < 100; it++) {
            double mid = 0.5 * (lo + hi);
            if (m_w * CP_W * (up - mid) > cell_heat(k, n, mid - t_room)) lo = mid;
            else hi = mid;
        }
        up = 0.5 * (lo + hi);
    }
    return m_w * CP_W * (t_in - up);
}

int model_initialize(Model *m, double time, char *msg, size_t msg_size) {
    (void)time;
    REQUIRE(V[VR_Q_rad_nom] > 0, "Q_rad_nom must be positive");
    REQUIRE(V[VR_T_rad_in_nom] > V[VR_T_rad_out_nom] && V[VR_T_rad_out_nom] > V[VR_T_room_nom],
            "the datasheet point needs T_rad_in_nom > T_rad_out_nom > T_room_nom");
    REQUIRE(V[VR_n_rad] >= 1.0 && V[VR_n_rad] <= 2.0, "n_rad must lie in [1, 2]");
    REQUIRE(V[VR_V_rad] > 0 && V[VR_C_rad_metal] >= 0 && V[VR_C_air] > 0 && V[VR_C_mass] > 0,
            "heat capacities and V_rad must be positive");
    REQUIRE(V[VR_V_flow_max] > 0, "V_flow_max must be positive");
    REQUIRE(V[VR_UA_air_mass] > 0 && V[VR_UA_mass_out] >= 0 && V[VR_UA_air_out] >= 0,
            "conductances must not be negative (UA_air_mass positive)");
    REQUIRE(V[VR_valve_time_constant] > 0 && V[VR_tau_sensor] > 0,
            "time constants must be positive");
    REQUIRE(V[VR_radiative_share] >= 0 && V[VR_radiative_share] <= 1,
            "radiative_share must lie in [0, 1]");
    /* K by bisection in log space so that the cell chain gives Q_rad_nom at nominal flow */
    double m_nom = V[VR_Q_rad_nom] / (CP_W * (V[VR_T_rad_in_nom] - V[VR_T_rad_out_nom]));
    double lo = log(1e-6), hi = log(1e6);
    for (int i = 0; i < 200 && hi - lo > 1e-13; i++) {
        double mid = 0.5 * (lo + hi);
        double q = radiator_steady_heat(exp(mid), V[VR_n_rad], m_nom, V[VR_T_rad_in_nom],
                                        V[VR_T_room_nom]);
        if (q < V[VR_Q_rad_nom]) lo = mid;
        else hi = mid;
    }
    V[VR_K_rad] = exp(0.5 * (lo + hi));
    double t0 = V[VR_T_start];
    V[VR_T_air] = V[VR_T_mass] = V[VR_T_sensor] = t0;
    for (int i = 0; i < N_RAD; i++) V[RAD[i]] = t0;
    V[VR_valve_actual] = clamp(V[VR_valve_position], 0.0, 100.0);
    return 0;
}

void model_evaluate(Model *m, double time) {
    (void)time;
    double cmd = clamp(V[VR_valve_position], 0.0, 100.0);
    V[VR_der_valve_actual] = (cmd - V[VR_valve_actual]) / V[VR_valve_time_constant];
    double v_flow = V[VR_V_flow_max] * valve_flow_fraction(m, V[VR_valve_actual]);
    double m_w = RHO_W * v_flow;

    double c_cell = (RHO_W * CP_W * V[VR_V_rad] + V[VR_C_rad_metal]) / N_RAD;
    double q_rad = 0.0, up = V[VR_T_supply];
    for (int i = 0; i < N_RAD; i++) {
        double q = cell_heat(V[VR_K_rad], V[VR_n_rad], V[RAD[i]] - V[VR_T_air]);
        V[DRAD[i]] = (m_w * CP_W * (up - V[RAD[i]]) - q) / c_cell;
        q_rad += q;
        up = V[RAD[i]];
    }
    double share = V[VR_radiative_share];
    double q_am = V[VR_UA_air_mass] * (V[VR_T_air] - V[VR_T_mass]);
    double q_ao = V[VR_UA_air_out] * (V[VR_T_air] - V[VR_T_out]);
    double q_mo = V[VR_UA_mass_out] * (V[VR_T_mass] - V[VR_T_out]);
    V[VR_der_T_air] = ((1.0 - share) * q_rad + V[VR_Q_gains] - q_am - q_ao) / V[VR_C_air];
    V[VR_der_T_mass] = (share * q_rad + q_am - q_mo) / V[VR_C_mass];
    V[VR_der_T_sensor] = (V[VR_T_air] - V[VR_T_sensor]) / V[VR_tau_sensor];

    V[VR_T_room] = V[VR_T_sensor];
    V[VR_T_return] = V[RAD[N_RAD - 1]];
    V[VR_Q_flow] = q_rad;
    V[VR_V_flow] = v_flow;
    V[VR_Q_loss] = q_ao + q_mo;
    V[VR_Q_water] = m_w * CP_W * (V[VR_T_supply] - V[RAD[N_RAD - 1]]);
}

int model_record_inputs(Model *m, double time) {
    (void)m;
    (void)time;
    return 0;
}
