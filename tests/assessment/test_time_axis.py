"""The fit plot of a trend across the end of daylight saving time draws the repeated hour once,
in order: x in UTC, the ticks labelled in local time with the zone's abbreviation."""

from __future__ import annotations

from datetime import UTC, datetime
from zoneinfo import ZoneInfo

import numpy as np
import pytest

from assessment.measured import synthetic, time_axis
from assessment.measured.calibration_config import load_calibration
from assessment.measured.calibration_report import fit_figure

BERLIN = ZoneInfo("Europe/Berlin")


def _instant(text: str) -> float:
    return datetime.strptime(text, "%Y-%m-%d %H:%M:%S").replace(tzinfo=UTC).timestamp()


@pytest.fixture(scope="module")
def figure(tmp_path_factory):
    # 00:00 CEST to 03:00 CET on 25 October 2026: 02:00-03:00 comes twice on the wall clock
    problem = synthetic.reheater_problem(tmp_path_factory.mktemp("dst"), hours=4.0, step=60.0)
    setup = load_calibration(problem["config"])
    simulated = {g.simulated: np.asarray(setup.series.values[g.measured]) for g in setup.goals}
    result = {"name": "dst", "nrmse": {"calibration": {}}}
    return setup, fit_figure(setup, simulated, result, zone="Europe/Berlin").to_plotly_json()


def test_the_fit_plots_each_instant_once_in_order_across_the_end_of_dst(figure):
    setup, fig = figure
    t = setup.series.t
    wall = [datetime.fromtimestamp(x, UTC).astimezone(BERLIN).replace(tzinfo=None) for x in t]
    assert len(set(wall)) < len(wall)  # the trend's wall-clock times do repeat
    for trace in fig["data"]:
        x = np.array([_instant(s) for s in trace["x"]])
        assert np.all(np.diff(x) > 0)  # drawn once, in order: no fold back
        assert x == pytest.approx(t)
        assert trace["customdata"][0] == "2026-10-25 00:00:00 CEST"
        assert trace["customdata"][-1].endswith("CET")


def test_the_ticks_are_local_hours_that_name_their_offset(figure):
    setup, fig = figure
    axis = fig["layout"]["xaxis"]
    text = [s.split("<br>")[0] for s in axis["ticktext"]]
    hours = [s for s in text if s[3:5] == "00"]
    assert hours == ["00:00 CEST", "01:00 CEST", "02:00 CEST", "02:00 CET", "03:00 CET"]
    values = np.diff([_instant(s) for s in axis["tickvals"]])
    assert np.all(values == values[0])  # evenly spaced instants, labelled in local time
    assert "2026-10-25" in axis["ticktext"][0]
    shapes = fig["layout"]["shapes"]  # the classes and the validation, in UTC too
    assert _instant(shapes[0]["x0"]) == pytest.approx(setup.classes[0].start)


def test_ticks_fall_on_local_midnight_for_days_and_skip_the_missing_spring_hour():
    start = datetime(2026, 3, 28, 12, tzinfo=UTC).timestamp()
    days = time_axis.ticks(start, start + 6 * 86400, BERLIN)
    local = [datetime.fromtimestamp(t, UTC).astimezone(BERLIN) for t in days]
    assert all((d.hour, d.minute) == (0, 0) for d in local) and len(local) == 6
    spring = datetime(2026, 3, 29, 0, tzinfo=UTC).timestamp()  # 01:00 CET
    hours = time_axis.ticks(spring, spring + 3 * 3600, BERLIN, target=4)
    labels = [time_axis.local_label(t, BERLIN)[11:] for t in hours]
    assert labels == ["01:00:00 CET", "03:00:00 CEST", "04:00:00 CEST", "05:00:00 CEST"]
