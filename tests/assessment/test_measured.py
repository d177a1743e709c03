"""KPIs of measured step tests: a simulated step written as a BMS trend and read back gives the
simulation's own KPIs; step finding, before/after and replay against hand computations."""

from __future__ import annotations

from datetime import UTC, datetime
from zoneinfo import ZoneInfo

import numpy as np
import pytest

from assessment import pipeline
from assessment.advice import kpi
from assessment.measured.replay import replay_step
from assessment.measured.steps import assess_steps, compare, find_steps, nrmse
from assessment.measured.synthetic import step_test
from assessment.measured.trends import Series, read_trend, resample

# 25 Oct 2026 01:50 UTC = 02:50 CEST; the window crosses the end of DST (03:00 CEST -> 02:00 CET)
T_START = datetime(2026, 10, 25, 0, 50, tzinfo=UTC).timestamp()
BERLIN = ZoneInfo("Europe/Berlin")
PRE = 300  # s of the steady state logged before the step


def pump_loop_config(kp: float = 6.0, ti: float = 200.0) -> dict:
    return {
        "name": "measured pump loop",
        "system": {"type": "reheater-pump-loop"},
        "controller": {"type": "pid", "kp": kp, "ti": ti, "td": 0.0},
        "doe": {
            "n_scenarios": 1,
            "setpoint": {"function": "step", "initial": 292.15, "final": 297.55},
            "disturbances": [{"variable": "T_air_in", "function": "constant", "value": 289.15}],
        },
        "simulation": {"time": 3600.0, "initialization_time": 1800.0, "step": 1.0},
    }


def simulated_step(config: dict) -> dict:
    planned = pipeline.plan(config)
    result = pipeline.run_tested(planned["config"], planned["scenarios"][0])
    assert result["status"] == "ok", result["error"]
    return result


def write_trend_csv(path, result: dict, r_before: float) -> None:
    """The tested run as a BMS would log it: local Berlin time, degC with a decimal comma,
    semicolons, PRE seconds of the steady state before the step."""
    traj = result["tested"]["trajectory"]
    t = np.asarray(traj["t"]) - traj["t"][0]
    pre = np.arange(-PRE, 0, 1.0)
    times = np.concatenate([pre, t])
    r = np.concatenate([np.full(PRE, r_before), traj["r"]])
    y = np.concatenate([np.full(PRE, result["start"]["y"]), traj["y"]])
    u = np.concatenate([np.full(PRE, result["start"]["u"]), traj["u"]])
    lines = ["Zeit;Sollwert [degC];Ist [degC];Pumpe [%]"]
    for ti, ri, yi, ui in zip(times, r, y, u, strict=True):
        local = datetime.fromtimestamp(T_START + ti, UTC).astimezone(BERLIN)
        stamp = local.replace(tzinfo=None).isoformat(sep=" ")
        cells = [f"{ri - 273.15:.5f}", f"{yi - 273.15:.5f}", f"{ui:.5f}"]
        lines.append(stamp + ";" + ";".join(c.replace(".", ",") for c in cells))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    config = pump_loop_config()
    result = simulated_step(config)
    path = tmp_path_factory.mktemp("trend") / "pump_step.csv"
    write_trend_csv(path, result, r_before=292.15)
    trend = read_trend(
        path,
        timezone="Europe/Berlin",
        target_units={"Sollwert": "K", "Ist": "K", "Pumpe": "%"},
    )
    series = resample(trend, step=1.0, max_gap=60.0)
    return config, result, trend, series


def test_the_trend_crosses_the_repeated_hour_without_a_jump(measured):
    _, _, trend, series = measured
    assert any("repeats" in note for note in trend.notes)
    assert np.all(np.diff(series.t) == 1.0) and series.valid.all()


def test_a_measured_step_gives_the_simulated_kpis_within_1_percent(measured):
    _, result, _, series = measured
    steps = assess_steps(series, r="Sollwert", y="Ist", u="Pumpe", window=1800.0)
    assert len(steps) == 1 and steps[0]["status"] == "ok"
    assert steps[0]["t_step"] == T_START
    got, want = steps[0]["kpis"], result["tested"]["kpis"]
    for name in kpi.ALL_NAMES:
        if want[name] is None or want[name] == 0:
            assert got[name] == pytest.approx(want[name], abs=1e-6), name
        else:
            assert got[name] == pytest.approx(want[name], rel=0.01), name


def test_a_step_marked_by_the_user_is_the_step_found(measured):
    _, _, _, series = measured
    found = assess_steps(series, r="Sollwert", y="Ist", u="Pumpe", window=1800.0)
    marked = assess_steps(
        series, r="Sollwert", y="Ist", u="Pumpe", window=1800.0, steps=[T_START - 0.5]
    )
    assert marked == found


def test_replay_of_the_measured_step_on_the_same_model_fits(measured):
    config, _, _, series = measured
    step = assess_steps(series, r="Sollwert", y="Ist", u="Pumpe", window=1800.0)[0]
    replay = replay_step(config, series, step, r="Sollwert", y="Ist", u="Pumpe")
    assert replay["nrmse_y"] < 1e-3
    assert replay["kpis_simulated"]["itae"] == pytest.approx(step["kpis"]["itae"], rel=0.01)


def test_replay_of_a_different_controller_does_not_fit(measured):
    _, _, _, series = measured
    step = assess_steps(series, r="Sollwert", y="Ist", u="Pumpe", window=1800.0)[0]
    other = pump_loop_config(kp=1.2, ti=130.0)
    assert replay_step(other, series, step, r="Sollwert", y="Ist", u="Pumpe")["nrmse_y"] > 0.05


# -- hand computations -------------------------------------------------------------------------


def series_of(r, y, u, *, valid=None, h=1.0) -> Series:
    n = len(r)
    return Series(
        t=h * np.arange(n),
        values={"r": np.asarray(r, float), "y": np.asarray(y, float), "u": np.asarray(u, float)},
        valid=np.ones(n, bool) if valid is None else np.asarray(valid),
        step=h,
        units={},
    )


def test_find_steps_ignores_small_changes_and_nan():
    r = [20, 20, 20.2, 22, 22, np.nan, 25, 25, 24]
    assert find_steps(np.asarray(r), min_size=0.5) == [3, 8]


def test_step_kpis_by_hand():
    # r steps 0 -> 1 at t = 2; y follows one sample late: e = 1 at tau = 0, then 0.
    s = series_of([0, 0, 1, 1, 1, 1], [0, 0, 0, 1, 1, 1], [5, 5, 7, 7, 7, 7])
    (step,) = assess_steps(s, r="r", y="y", u="u", window=3.0)
    assert step["window"] == 3.0
    assert step["kpis"]["iae"] == pytest.approx(0.5)  # trapezoid of 1, 0 over 1 s
    assert step["kpis"]["itae"] == pytest.approx(0.0)  # tau * |e| is 0 at both ends
    assert step["kpis"]["actuator_travel"] == pytest.approx(2.0)


def test_a_step_whose_window_has_a_gap_gets_no_kpis():
    valid = [True, True, True, False, True, True]
    s = series_of([0, 0, 1, 1, 1, 1], [0, 0, 0, 1, 1, 1], [5] * 6, valid=valid)
    (step,) = assess_steps(s, r="r", y="y", u="u", window=3.0)
    assert step["status"] == "gap" and step["kpis"]["iae"] is None


def test_the_window_stops_at_the_next_step():
    s = series_of([0, 1, 1, 1, 0, 0, 0], [0] * 7, [0] * 7)
    first, second = assess_steps(s, r="r", y="y", u="u", window=100.0)
    assert (first["window"], second["window"]) == (2.0, 2.0)


def test_compare_gives_the_measured_improvement():
    before = [{"status": "ok", "kpis": {"itae": 100.0}}, {"status": "ok", "kpis": {"itae": 300.0}}]
    after = [{"status": "ok", "kpis": {"itae": 30.0}}, {"status": "gap", "kpis": {"itae": None}}]
    out = compare(before, after, names=["itae"])
    assert out["itae"] == {"before": 200.0, "after": 30.0, "improvement": pytest.approx(0.85)}


def test_nrmse_is_eq_5():
    y = np.array([0.0, 2.0, 4.0])
    s = np.array([1.0, 2.0, 3.0])
    assert nrmse(y, s) == pytest.approx(np.sqrt(2.0 / 3.0) / 4.0)


# -- replay with measured disturbances on the synthetic plant -----------------------------------


def disturbed_step(folder, **kwargs):
    """The true plant's pump loop stepped while T_air_in falls 6 K over 20 min, logged with
    noise (``assessment.measured.synthetic.step_test``): the trend resampled, its step, the noise floor
    (eq. 5 of the measured y against the noise-free y over the window)."""
    made = step_test(folder, **kwargs)
    p = made["points"]
    trend = read_trend(
        made["trend"],
        timezone="Europe/Berlin",
        target_units={p["r"]: "K", p["y"]: "K", p["u"]: "%", p["T_air_in"]: "K"},
    )
    series = resample(trend, step=1.0, max_gap=60.0)
    (step,) = assess_steps(series, r=p["r"], y=p["y"], u=p["u"], window=1800.0)
    k = int(np.searchsorted(series.t, step["t_step"]))
    floor = nrmse(series.values[p["y"]][k : k + 1801], made["clean"][-1801:])
    return made, series, step, floor


@pytest.fixture(scope="module")
def disturbed(tmp_path_factory):
    """0.1 K noise on the air outlet and the air inlet temperature."""
    return disturbed_step(tmp_path_factory.mktemp("disturbed"))


def replay_of(made, series, step, **kwargs):
    p = made["points"]
    return replay_step(made["config"], series, step, r=p["r"], y=p["y"], u=p["u"], **kwargs)


def with_disturbance(made) -> dict:
    return {"disturbances": {"T_air_in": made["points"]["T_air_in"]}}


@pytest.mark.slow
def test_replay_with_an_exact_disturbance_log_is_at_the_noise_floor(tmp_path):
    # only y is noisy: the replay of the true plant leaves the measurement noise alone
    made, series, step, floor = disturbed_step(tmp_path, disturbance_noise=0.0)
    assert 0.01 < floor < 0.03
    assert replay_of(made, series, step, **with_disturbance(made))["nrmse_y"] <= 1.01 * floor


@pytest.mark.slow
def test_replay_with_the_measured_disturbance_matches_within_the_noise(disturbed):
    # the logged air inlet temperature carries 0.1 K noise too, which the replay feeds to the
    # plant: its response to that noise (about 0.06 K RMS) adds to the floor of y's own noise
    made, series, step, floor = disturbed
    replay = replay_of(made, series, step, **with_disturbance(made))
    assert replay["disturbances"] == {"T_air_in": "Aussenluft"}
    assert replay["nrmse_y"] <= 1.2 * floor


@pytest.mark.slow
def test_replay_that_ignores_the_disturbance_does_not_match(disturbed):
    made, series, step, floor = disturbed
    assert replay_of(made, series, step)["nrmse_y"] > 5.0 * floor
