"""The reheater: heat balances, the datasheet point, the hydraulics, the internal PIs and the
paper's closed-loop behaviours (section 3, Fig. 4, 5, 10, 11; Table 4)."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from .closed_loop import step_response
from .conftest import Slave

AIR = 7500.0 / 3600.0  # m3/s
PUMP_LOOP = {"pump_control": 0, "valve_control": 1}  # the valve held by the internal PI
VALVE_LOOP = {"pump_control": 1, "valve_control": 0}  # the pump held by the internal PI
INPUTS = {"T_air_in": 289.15, "T_supply": 333.15, "V_air": AIR}
BRAKE = {"dp_pump_max": 200000.0, "dp_check_open": 2000.0}  # Pa: shut at 10 % speed


@pytest.fixture
def reheater(fmus):
    s = Slave(fmus["reheater", "2.0"])
    yield s
    s.free()


@pytest.mark.parametrize(
    ("pump", "valve"), [(15.0, 20.0), (40.0, 30.0), (70.0, 60.0), (100.0, 100.0)]
)
def test_steady_state_heat_balance_within_one_percent(reheater, pump, valve):
    reheater.init(inputs={**INPUTS, "pump_speed": pump, "valve_position": valve})
    q_air, q_water, q_supply, q_loss = reheater.get("Q_flow", "Q_water", "Q_supply", "Q_loss")
    assert q_air > 1000.0
    assert abs(q_water - q_air) <= 0.01 * q_air  # water in the coil -> air
    assert abs(q_supply - q_loss - q_air) <= 0.01 * q_air  # secondary supply -> air + pipes
    # and it is a steady state: an hour later nothing has moved
    reheater.step(10.0, 360)
    assert reheater.get("Q_flow")[0] == pytest.approx(q_air, rel=1e-6)


def test_heat_balance_holds_in_every_transient_instant(reheater):
    """supply = air + pipe losses + rate of stored heat, at any time (the cells conserve
    energy)."""
    reheater.init(inputs={**INPUTS, "pump_speed": 20.0, "valve_position": 20.0})
    reheater.set(pump_speed=80.0, valve_position=70.0)
    for _ in range(20):
        reheater.step(5.0)
        q_air, q_supply, q_loss, du = reheater.get("Q_flow", "Q_supply", "Q_loss", "dU_dt")
        assert abs(du) > 1.0  # really a transient
        assert q_supply == pytest.approx(q_air + q_loss + du, rel=1e-9, abs=1e-6)


def test_coil_delivers_its_datasheet_capacity(reheater):
    """At the datasheet point (water 333.15 K at the nominal flow, air 283.15 K at
    V_air_nom, no pipe losses, valve fully open) the heat flow is Q_nom."""
    q_nom = 45000.0
    m_nom = q_nom / (4180.0 * 20.0)
    reheater.init(
        parameters={"UA_pipe": 0.0, "V_flow_max": m_nom / 995.0, "dp_supply": 0.0},
        inputs={
            "pump_speed": 100.0,
            "valve_position": 100.0,
            "T_supply": 333.15,
            "T_air_in": 283.15,
            "V_air": AIR,
        },
    )
    q_air, t_ret = reheater.get("Q_flow", "T_return")
    assert q_air == pytest.approx(q_nom, rel=1e-6)
    assert t_ret == pytest.approx(313.15, abs=1e-3)


def _start(slave, name: str) -> float:
    return float(slave.description.modelVariables[slave.vr[name]].start)


@pytest.mark.parametrize(("command", "share"), [(0.0, 0.1), (5.0, 0.1), (10.0, 0.1), (55.0, 0.55)])
def test_pump_runs_at_least_at_minimum_speed(reheater, command, share):
    """Without a gravity brake (the default) the flow follows the speed (affinity law on a
    quadratic circuit), and a command below the minimum runs the pump at its minimum."""
    reheater.init(inputs={**INPUTS, "pump_speed": command})
    v_max = _start(reheater, "V_flow_max")
    assert reheater.get("V_flow_primary")[0] == pytest.approx(share * v_max, rel=1e-12)


@pytest.mark.parametrize("command", [0.0, 10.0, 30.0, 55.0, 100.0])
def test_gravity_brake_takes_its_opening_pressure_from_the_pump_head(reheater, command):
    """The pump's pressure rise at zero flow is s^2 dp_pump_max; the flow is what is left
    above the brake's opening pressure over the circuit's quadratic resistance, sized by
    V_flow_max at full speed: V = V_max sqrt((s^2 dp_max - dp_open) / (dp_max - dp_open)).
    A 20 mbar brake on a 20 m pump shuts at the minimum speed of 10 %. (The brake's
    progressive lift just above the opening changes the flow by less than 0.1 % from 30 % speed
    on.)"""
    reheater.init(parameters=BRAKE, inputs={**INPUTS, "pump_speed": command})
    v_max = _start(reheater, "V_flow_max")
    dp_max, dp_open = BRAKE["dp_pump_max"], BRAKE["dp_check_open"]
    s = max(command, 10.0) / 100.0
    head = s * s * dp_max  # Pa, the pump's rise at zero flow
    expected = v_max * np.sqrt(max(head - dp_open, 0.0) / (dp_max - dp_open))
    assert reheater.get("V_flow_primary")[0] == pytest.approx(expected, rel=1e-3, abs=1e-12)


def test_coil_gives_no_heat_at_the_minimum_speed_behind_a_gravity_brake(reheater):
    """With the brake shut the air leaves the coil at its inlet temperature: the lowest
    outlet temperature is the inlet's, for any air inlet (the paper's Fig. 8 scenario starts
    at 291.5 K with the air at 291.55 K)."""
    for t_in in (285.0, 291.55, 295.0):
        reheater.init(
            parameters={**PUMP_LOOP, **BRAKE}, inputs={**INPUTS, "T_air_in": t_in, "pump_speed": 0}
        )
        assert reheater.get("T_air_out")[0] == pytest.approx(t_in, abs=1e-3)


def test_valve_end_positions(reheater):
    """Fully open: every drop from the supply (T_f = supply after the supply pipe); closed:
    nothing from the supply."""
    reheater.init(
        parameters={"UA_pipe": 0.0}, inputs={**INPUTS, "valve_position": 100.0, "pump_speed": 50.0}
    )
    assert reheater.get("supply_fraction")[0] == 1.0
    assert reheater.get("T_f_out")[0] == pytest.approx(333.15, abs=1e-9)
    reheater.init(inputs={**INPUTS, "valve_position": 0.0, "pump_speed": 50.0})
    assert reheater.get("supply_fraction", "V_flow_supply") == [0.0, 0.0]


def test_more_pump_speed_heats_the_air_more(reheater):
    temps = []
    for pump in (11.0, 20.0, 40.0, 60.0, 80.0, 100.0):
        reheater.init(parameters=PUMP_LOOP, inputs={**INPUTS, "pump_speed": pump})
        temps.append(reheater.get("T_air_out")[0])
    assert temps == sorted(temps) and len(set(temps)) == len(temps)


@pytest.mark.parametrize("pump", [15.0, 50.0, 90.0])
def test_internal_valve_pi_holds_its_setpoint(reheater, pump):
    reheater.init(
        parameters={**PUMP_LOOP, "T_f_set": 318.15}, inputs={**INPUTS, "pump_speed": pump}
    )
    assert reheater.get("T_f_out")[0] == pytest.approx(318.15, abs=1e-6)
    assert 0.0 < reheater.get("valve_command")[0] < 100.0


def test_internal_pump_pi_holds_its_setpoint(reheater):
    reheater.init(
        parameters={**VALVE_LOOP, "T_air_set": 292.15}, inputs={**INPUTS, "valve_position": 15.0}
    )
    assert reheater.get("T_air_out")[0] == pytest.approx(292.15, abs=1e-6)
    reheater.set(valve_position=25.0)  # hotter water: the PI takes the pump back
    reheater.step(2.0, 1800)
    assert reheater.get("T_air_out")[0] == pytest.approx(292.15, abs=0.05)
    assert reheater.get("pump_command")[0] < 60.0


@pytest.mark.parametrize(
    ("parameters", "inputs", "pi", "limit"),
    [
        # the pump PI of the valve-loop set-up, the supply too hot: the pump rests at 0 %
        (VALVE_LOOP, {"T_supply": 338.06}, "pump", 0.0),
        # the valve PI asked for a forward temperature above the supply: fully open
        ({**PUMP_LOOP, "T_f_set": 340.0}, {}, "valve", 100.0),
    ],
)
def test_steady_start_leaves_a_saturated_pi_at_its_limit(reheater, parameters, inputs, pi, limit):
    """From the default inputs, an internal PI that cannot reach its setpoint starts with the
    integral where the unclamped output equals the limit: I = Ti (u_lim / Kp - e), from the
    error it sees (the measured output against its setpoint)."""
    reheater.init(parameters=parameters, inputs=inputs)
    y_name, r_name = {"pump": ("T_air_out", "T_air_set"), "valve": ("T_f_out", "T_f_set")}[pi]
    e = _parameter(reheater, parameters, r_name) - reheater.get(y_name)[0]
    kp, ti = (_start(reheater, f"{pi}_{k}") for k in ("kp", "ti"))
    integral, command = reheater.get(f"{pi}_integral", f"{pi}_command")
    assert command == limit
    assert abs(e) > 1.0  # really out of reach
    assert integral == pytest.approx(ti * (limit / kp - e), rel=1e-4)


def test_a_standing_circuit_behind_a_closed_valve_stays_finite(reheater):
    """Brake shut and valve closed: nothing flows through the module, the outputs are numbers
    (no 0/0 in the mixing point) and the air leaves at its inlet temperature. The brake opens
    at 10.25 % here, so the flow at the minimum speed is exactly zero."""
    shut = {**BRAKE, "dp_check_open": 2100.0}
    reheater.init(parameters=shut, inputs={**INPUTS, "pump_speed": 0.0, "valve_position": 0.0})
    assert reheater.get("V_flow_primary")[0] == 0.0
    reheater.step(10.0, 60)
    values = reheater.get("T_air_out", "T_f_out", "T_return", "supply_fraction", "Q_supply")
    assert np.all(np.isfinite(values))
    assert values[0] == pytest.approx(INPUTS["T_air_in"], abs=1e-3)


def test_pump_pi_leaves_its_limit_once_the_outlet_falls(reheater):
    """Stepped from its steady start at 0 % (default inputs, supply 338.06 K), the pump PI
    takes the pump off 0 % within 10 min once the valve closes to 15 % (a wound-up integral
    of -2540 K s kept it there for 3.4 h)."""
    reheater.init(parameters=VALVE_LOOP, inputs={"T_supply": 338.06})
    assert reheater.get("pump_command")[0] == 0.0
    reheater.set(valve_position=15.0)
    commands = []
    for _ in range(600):
        reheater.step(1.0)
        commands.append(reheater.get("pump_command")[0])
    assert max(commands) > 0.0


def _parameter(slave, given: dict, name: str) -> float:
    return float(given.get(name, _start(slave, name)))


def test_unreachable_datasheet_point_fails_initialization(reheater):
    with pytest.raises(FMICallException, match="ExitInitializationMode"):
        reheater.init(parameters={"Q_nom": 1e6})


# The paper's behaviours. The pump loop: the valve loop at T_f_set = 320.65 K (internal PI),
# air inlet 289.15 K, supply 333.15 K; the step 292.15 -> 297.55 K of Fig. 4.


def _pump_step(kp: float, ti: float):
    return step_response(
        "reheater",
        y="T_air_out",
        u="pump_speed",
        r0=292.15,
        r1=297.55,
        kp=kp,
        ti=ti,
        parameters=PUMP_LOOP,
        inputs=INPUTS,
    )


def _valve_step(kp: float, ti: float):
    return step_response(
        "reheater",
        y="T_f_out",
        u="valve_position",
        r0=295.5,
        r1=300.5,
        kp=kp,
        ti=ti,
        parameters=VALVE_LOOP,
        inputs=INPUTS,
    )


def test_tested_pump_pid_misses_the_setpoint_within_30_min():
    s = _pump_step(1.2, 130.0)
    assert s.error_at_end > 0.05 * s.step  # still outside the 5 % band after 30 min
    assert np.all(s.y < s.r)  # never reached
    assert s.u.max() < 60.0  # the pump output stays well below 100 %


def test_improved_pump_pid_reaches_the_setpoint_in_about_ten_minutes():
    s = _pump_step(11.25, 300.0)
    assert s.settling_time <= 660.0
    assert s.overshoot < 5.0
    assert s.u[0] > 60.0  # reacts at once with more than 60 % (paper, Fig. 8)
    assert s.itae < 0.2 * _pump_step(1.2, 130.0).itae  # the paper: 85 % better


def test_tested_valve_pid_misses_the_setpoint_within_30_min():
    s = _valve_step(1.5, 850.0)
    assert s.error_at_end > 0.05 * s.step  # still outside the 5 % band after 30 min
    assert np.all(s.y < s.r)
    assert s.u.max() < 50.0  # the valve output does not use its range


def test_improved_valve_pid_settles():
    s = _valve_step(1.0, 180.0)
    assert s.settling_time < 1200.0
    assert s.overshoot < 5.0
    assert s.itae < 0.37 * _valve_step(1.5, 850.0).itae  # the paper: 63 % better
