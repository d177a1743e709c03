"""One unit per quantity: a pump-loop step test of the bundled reheater, exported in degC, K
and degF by BMSs of different locales, gives the same measured step KPIs and the same replay
once each point is converted from its own unit; points that do not convert are named."""

from __future__ import annotations

from datetime import UTC, datetime
from zoneinfo import ZoneInfo

import numpy as np
import pytest

from assessment.advice import kpi
from assessment.measured.replay import replay_step
from assessment.measured.steps import assess_steps, compare
from assessment.measured.trends import Series, read_trend, resample
from assessment.measured.units import UnitError
from tests.assessment.test_measured import PRE, T_START, pump_loop_config, simulated_step

BERLIN = ZoneInfo("Europe/Berlin")
POWERS = {"iae": 1, "itae": 1, "ise": 2, "itse": 2, "steady_state_error": 1}  # of y's unit


def _loop(result: dict) -> dict[str, np.ndarray]:
    """The tested run with PRE s of its steady state before the step (K, %)."""
    traj = result["tested"]["trajectory"]
    t = np.asarray(traj["t"]) - traj["t"][0]
    start = result["start"]
    valve = np.asarray(traj["outputs"]["valve_command"])
    return {
        "t": np.concatenate([np.arange(-PRE, 0, 1.0), t]),
        "r": np.concatenate([np.full(PRE, 292.15), traj["r"]]),
        "y": np.concatenate([np.full(PRE, start["y"]), traj["y"]]),
        "u": np.concatenate([np.full(PRE, start["u"]), traj["u"]]),
        "valve": np.round(np.concatenate([np.full(PRE, valve[0]), valve])),
    }


def _german(loop: dict) -> str:
    """';', decimal comma, dd.mm.yyyy HH:MM:SS in Europe/Berlin (the window crosses the end
    of DST), degC, the valve logged on change of value."""
    lines = ["Zeit;Sollwert [°C];Zuluft [°C];Pumpe [%];Ventil [%]"]
    last = None
    for k, ti in enumerate(loop["t"]):
        local = datetime.fromtimestamp(T_START + ti, UTC).astimezone(BERLIN)
        v = loop["valve"][k]
        cells = [
            f"{loop['r'][k] - 273.15:.6f}",
            f"{loop['y'][k] - 273.15:.6f}",
            f"{loop['u'][k]:.6f}",
            "" if v == last else f"{v:.0f}",
        ]
        last = v
        lines.append(local.strftime("%d.%m.%Y %H:%M:%S;") + ";".join(cells).replace(".", ","))
    return "\n".join(lines) + "\n"


def _english(loop: dict) -> str:
    """',', decimal point, ISO 8601 in UTC, K."""
    lines = ["time,setpoint [K],supply air [K],pump [%]"]
    for k, ti in enumerate(loop["t"]):
        stamp = datetime.fromtimestamp(T_START + ti, UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        lines.append(f"{stamp},{loop['r'][k]:.6f},{loop['y'][k]:.6f},{loop['u'][k]:.6f}")
    return "\n".join(lines) + "\n"


def _fahrenheit(loop: dict) -> str:
    """Tab, decimal point, ISO 8601 with the local offset, degF, the output as a ratio 0-1."""
    lines = ["timestamp\tSP (degF)\tSAT (degF)\tpump (1)"]
    for k, ti in enumerate(loop["t"]):
        stamp = datetime.fromtimestamp(T_START + ti, UTC).astimezone(BERLIN).isoformat()
        r, y = ((loop[n][k] - 273.15) * 1.8 + 32.0 for n in ("r", "y"))
        lines.append(f"{stamp}\t{r:.6f}\t{y:.6f}\t{loop['u'][k] / 100:.8f}")
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """The same step test in three exports, read as the web app reads a mapped trend: the
    process variable and the pump converted to the FMU's units (K, %), the setpoint (no FMU
    variable) left in the unit of the file."""
    result = simulated_step(pump_loop_config())
    loop = _loop(result)
    folder = tmp_path_factory.mktemp("exports")
    out = {"result": result}
    for key, text, names, tz in (
        ("degC", _german(loop), ("Sollwert", "Zuluft", "Pumpe"), "Europe/Berlin"),
        ("K", _english(loop), ("setpoint", "supply air", "pump"), None),
        ("degF", _fahrenheit(loop), ("SP", "SAT", "pump"), None),
    ):
        path = folder / f"step_{key}.csv"
        path.write_text(text, encoding="utf-8")
        r, y, u = names
        trend = read_trend(path, timezone=tz, target_units={y: "K", u: "%"})
        cov = ["Ventil"] if key == "degC" else []
        series = resample(trend, step=1.0, max_gap=60.0, change_of_value=cov)
        out[key] = {"series": series, "r": r, "y": y, "u": u, "trend": trend}
    return out


def steps_of(e: dict, **kw) -> list[dict]:
    return assess_steps(e["series"], r=e["r"], y=e["y"], u=e["u"], window=1800.0, **kw)


def test_the_setpoint_in_degc_beside_y_in_k_gives_the_kpis_of_the_k_trend(exports):
    e = exports["degC"]
    assert e["series"].units == {"Sollwert": "degC", "Zuluft": "K", "Pumpe": "%", "Ventil": "%"}
    assert e["series"].valid.all()
    assert any("repeats" in n for n in e["trend"].notes)
    (got,) = steps_of(e)  # compared in y's unit, K
    (want,) = steps_of(exports["K"])
    assert got["r_before"] == pytest.approx(292.15, abs=1e-6)
    for name in kpi.ALL_NAMES:
        assert got["kpis"][name] == pytest.approx(want["kpis"][name], rel=1e-4, abs=1e-9), name
    assert got["unit"] == want["unit"] == "K"


def test_kpis_in_the_users_degc_are_k_differences_equal_to_the_k_trend(exports):
    (got,) = steps_of(exports["degC"], unit="degC")
    (want,) = steps_of(exports["K"])
    assert (got["unit"], got["difference_unit"]) == ("degC", "K")
    assert got["r_before"] == pytest.approx(19.0, abs=1e-6)
    assert got["r_after"] == pytest.approx(24.4, abs=1e-6)
    for name in kpi.ALL_NAMES:
        assert got["kpis"][name] == pytest.approx(want["kpis"][name], rel=1e-4, abs=1e-9), name


def test_a_degf_export_gives_its_kpis_in_degf_and_the_k_kpis_in_k(exports):
    e = exports["degF"]
    (in_f,) = steps_of(e, unit="degF", min_size=0.9)
    (in_k,) = steps_of(e, unit="K")
    (want,) = steps_of(exports["K"])
    assert in_f["difference_unit"] == "degF"
    for name in kpi.ALL_NAMES:
        assert in_k["kpis"][name] == pytest.approx(want["kpis"][name], rel=1e-4, abs=1e-9), name
        scale = 1.8 ** POWERS.get(name, 0)  # a K of difference is 1.8 degF
        expected = want["kpis"][name] * scale
        assert in_f["kpis"][name] == pytest.approx(expected, rel=1e-4, abs=1e-9), name


def test_the_replay_of_the_degc_step_is_the_replay_of_the_k_step(exports):
    config = pump_loop_config()
    runs = {}
    for key, unit in (("degC", "degC"), ("K", None)):
        e = exports[key]
        (step,) = steps_of(e, unit=unit)
        runs[key] = replay_step(config, e["series"], step, r=e["r"], y=e["y"], u=e["u"])
    c, k = runs["degC"], runs["K"]
    assert c["unit"] == "degC" and k["unit"] == "K"
    assert k["nrmse_y"] < 1e-3 and c["nrmse_y"] == pytest.approx(k["nrmse_y"], rel=1e-3)
    assert np.asarray(c["simulated"]["y"]) + 273.15 == pytest.approx(k["simulated"]["y"], abs=1e-4)
    assert np.asarray(c["measured"]["y"]) + 273.15 == pytest.approx(k["measured"]["y"], abs=1e-5)
    assert c["kpis_simulated"]["itae"] == pytest.approx(k["kpis_simulated"]["itae"], rel=1e-4)


def _series(units: dict) -> Series:
    n = 20
    r = np.where(np.arange(n) < 5, 20.0, 22.0)
    values = {"r": r, "y": np.full(n, 20.0), "u": np.full(n, 50.0)}
    return Series(np.arange(n, dtype=float), values, np.ones(n, bool), 1.0, units)


def test_points_that_do_not_convert_into_each_other_are_named():
    with pytest.raises(UnitError) as info:
        assess_steps(_series({"r": "m3/h", "y": "K", "u": "%"}), r="r", y="y", u="u", window=9)
    assert "'r' (m3/h)" in info.value.message and "'y' (K)" in info.value.message


def test_a_unit_for_one_point_and_none_for_the_other_is_refused_with_a_remedy():
    with pytest.raises(UnitError) as info:
        assess_steps(_series({"r": None, "y": "degC", "u": "%"}), r="r", y="y", u="u", window=9)
    assert info.value.code == "unit_missing"
    assert "point 'r' has no unit" in info.value.message and "mapping" in info.value.message


def test_a_controller_output_that_is_no_ratio_is_refused():
    with pytest.raises(UnitError) as info:
        assess_steps(_series({"r": "K", "y": "K", "u": "kW"}), r="r", y="y", u="u", window=9)
    assert "'u' is in kW" in info.value.message


def test_before_and_after_in_different_units_are_refused(exports):
    before = steps_of(exports["degC"], unit="degC")
    after = steps_of(exports["K"])
    with pytest.raises(UnitError):
        compare(before, after)
    same = compare(before, steps_of(exports["K"], unit="degC"))
    assert same["itae"]["improvement"] == pytest.approx(0.0, abs=1e-4)
