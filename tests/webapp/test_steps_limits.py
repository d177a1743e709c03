"""Measured steps are bounded: a page of at most MAX_STEPS steps (limit, offset, the count and
the next page's offset), a window of at most a week, both in the API's schema; a page's steps
are those of the engine's assessment of the whole trend."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest

from assessment.measured.steps import assess_steps
from tests.webapp.harness import fmu_bytes, make_system_model
from tests.webapp.test_measured import api_for, client_for, mapped, upload
from webapp.measured import steps, trendfile

OPTIONS = {"timezone": "UTC", "step": 1.0, "max_gap": 60.0}
MAPPING = {
    "r": {"variable": "T_air_out", "unit": "degC"},
    "y": {"variable": "T_air_out", "unit": "degC"},
    "u": {"variable": "pump_speed", "unit": "%"},
}
LOOP = {"r": "r", "y": "y", "u": "u", "window": 60, "min_size": 0.5}
N_STEPS = 359  # r toggles every 10 s for an hour


@pytest.fixture
def trend(people, tmp_path):
    t0 = datetime(2026, 3, 2, 8, 0, tzinfo=UTC).timestamp()
    lines = ["time;r [degC];y [degC];u [%]"]
    for k in range(3600):
        r = 20.0 + (k // 10) % 2
        stamp = datetime.fromtimestamp(t0 + k, UTC).strftime("%Y-%m-%d %H:%M:%S")
        lines.append(f"{stamp};{r};{20.0 + 0.001 * (k % 7)};50")
    path = tmp_path / "toggling.csv"
    path.write_text("\n".join(lines) + "\n")
    model = make_system_model(people.site_a, people.engineer, data=fmu_bytes("reheater"))
    return mapped(upload(people.site_a, model, people.engineer, path, OPTIONS), MAPPING)


def test_the_steps_come_in_pages_with_the_count(people, trend):
    api = api_for(people.viewer)
    first = api.get(f"/api/trends/{trend.pk}/steps/", LOOP).json()
    assert first["count"] == N_STEPS and len(first["steps"]) == steps.MAX_STEPS
    assert first["offset"] == 0 and first["next_offset"] == steps.MAX_STEPS
    second = api.get(
        f"/api/trends/{trend.pk}/steps/", {**LOOP, "offset": first["next_offset"]}
    ).json()
    assert len(second["steps"]) == N_STEPS - steps.MAX_STEPS and second["next_offset"] is None
    # The engine on the whole trend, sliced: the same steps and KPIs.
    series = trendfile.mapped_series(trend)
    every = assess_steps(series, r="r", y="y", u="u", window=60.0, min_size=0.5)
    assert len(every) == N_STEPS
    got = first["steps"] + second["steps"]
    assert [s["t_step"] for s in got] == [s["t_step"] for s in every]
    assert [s["kpis"]["iae"] for s in got] == pytest.approx([s["kpis"]["iae"] for s in every])
    small = api.get(f"/api/trends/{trend.pk}/steps/", {**LOOP, "limit": 5, "offset": 7}).json()
    assert [s["t_step"] for s in small["steps"]] == [s["t_step"] for s in every[7:12]]


@pytest.mark.parametrize(
    "query, field",
    [
        ({"window": 1e9}, "window"),
        ({"window": 0}, "window"),
        ({"min_size": 0}, "min_size"),
        ({"limit": steps.MAX_STEPS + 1}, "limit"),
        ({"limit": 0}, "limit"),
        ({"offset": -1}, "offset"),
    ],
)
def test_a_request_past_the_limits_is_refused_naming_the_field(people, trend, query, field):
    r = api_for(people.viewer).get(f"/api/trends/{trend.pk}/steps/", {**LOOP, **query})
    assert r.status_code == 400 and field in r.json()


def test_the_page_caps_the_steps_and_names_the_window_limit(people, trend):
    page = client_for(people.viewer).get(f"/measured/trends/{trend.pk}/steps/", LOOP)
    assert len(page.context["steps"]) == steps.MAX_STEPS and page.context["total"] == N_STEPS
    assert f"{N_STEPS} step(s), the first {steps.MAX_STEPS} shown" in page.content.decode()
    page = client_for(people.viewer).get(
        f"/measured/trends/{trend.pk}/steps/", {**LOOP, "window": 1e9}
    )
    assert "window: at most 604800 s" in page.context["error"]


def test_the_limits_are_in_the_api_schema(people):
    r = api_for(people.viewer).get("/api/schema/?format=json")
    params = {
        p["name"]: p for p in r.json()["paths"]["/api/trends/{id}/steps/"]["get"]["parameters"]
    }
    assert params["limit"]["schema"]["maximum"] == steps.MAX_STEPS
    assert params["window"]["schema"]["maximum"] == steps.MAX_WINDOW_S
    assert "offset" in params
