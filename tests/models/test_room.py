"""Radiator-heated room: hand-computed steady states and the heat balance."""

from __future__ import annotations

import pytest

from .conftest import Slave

UA_AO, UA_AM, UA_MO = 15.0, 150.0, 30.0  # the defaults of the model table


@pytest.fixture
def room(fmus):
    s = Slave(fmus["room", "2.0"])
    yield s
    s.free()


def test_closed_valve_with_gains_settles_at_the_conductance_balance(room):
    """No water flow: the gains leave through ventilation and (air-mass-envelope in series)."""
    room.init(inputs={"valve_position": 0.0, "T_out": 270.0, "Q_gains": 500.0})
    ua = UA_AO + 1.0 / (1.0 / UA_AM + 1.0 / UA_MO)
    assert room.get("T_room")[0] == pytest.approx(270.0 + 500.0 / ua, abs=1e-6)
    assert room.get("Q_flow")[0] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("valve", [10.0, 40.0, 100.0])
def test_steady_heat_balance(room, valve):
    room.init(inputs={"valve_position": valve, "T_out": 268.15, "Q_gains": 0.0})
    q_rad, q_water, q_loss = room.get("Q_flow", "Q_water", "Q_loss")
    assert q_rad > 0
    assert q_water == pytest.approx(q_rad, rel=1e-6)
    assert q_loss == pytest.approx(q_rad, rel=1e-6)
    room.step(10.0, 360)  # and it stays there
    assert room.get("Q_flow")[0] == pytest.approx(q_rad, rel=1e-6)


def test_more_valve_gives_a_warmer_room(room):
    temps = []
    for valve in (0.0, 20.0, 40.0, 60.0, 80.0, 100.0):
        room.init(inputs={"valve_position": valve, "T_out": 268.15})
        temps.append(room.get("T_room")[0])
    assert temps == sorted(temps) and len(set(temps)) == len(temps)


def test_radiator_meets_its_datasheet_point(room):
    """Nominal flow and inlet temperature with the room held at 20 degC (a huge, well coupled
    air capacity): the radiator gives Q_rad_nom."""
    q_nom, dt_nom = 2500.0, 10.0
    v_nom = q_nom / (4180.0 * dt_nom) / 995.0
    room.init(
        parameters={
            "V_flow_max": v_nom,
            "valve_characteristic": 0,
            "valve_authority": 1.0,
            "UA_air_out": 1e9,
            "steady_start": 1,
        },
        inputs={"valve_position": 100.0, "T_out": 293.15, "T_supply": 348.15},
    )
    assert room.get("Q_flow")[0] == pytest.approx(q_nom, rel=1e-4)
    assert room.get("T_return")[0] == pytest.approx(338.15, abs=0.01)
