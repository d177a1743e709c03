"""The measured pages without dead ends: a bundled system type offered on trend upload (with a
link to upload an FMU instead), a calibrated version of it that starts an assessment with the
type's boundaries whose scenarios are feasible, the calibration form that keeps its rows
after an error, the site's time zone on the pages, axis titles with units on every plot."""

from __future__ import annotations

import json
import re
from datetime import UTC, datetime
from zoneinfo import ZoneInfo

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile

from assessment import pipeline
from assessment.fmi import bundled
from assessment.measured import synthetic
from tests.webapp.test_measured import CAL_MAPPING, client_for, mapped
from webapp.assessments import sources, systems
from webapp.assessments.models import SystemModel
from webapp.measured import calibrations
from webapp.measured.forms import goal_rows
from webapp.measured.models import Calibration, CalibrationStatus, Trend
from webapp.sites.models import Site

TYPE = "reheater-pump-loop"
#: A calibration of the flow by V_flow_max on 4 h of the synthetic reheater (seconds).
FLOW_REQUEST = {
    "name": "flow",
    "parameters": {"pump_control": 0, "valve_control": 0},
    "goals": [{"name": "flow", "measured": "flow", "simulated": "V_flow_primary"}],
    "tuners": [{"name": "V_flow_max", "bounds": [3e-4, 1e-3]}],
    "validation": {"start": 7200.0, "stop": 14400.0},
}


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    return synthetic.reheater_problem(tmp_path_factory.mktemp("pages"), hours=4.0, step=60.0)


def upload_page_post(client, site, problem, **fields):
    data = {
        "site": site.pk,
        "name": "reheater log",
        "timezone": "Europe/Berlin",
        "step": "60",
        "max_gap": "900",
        "change_of_value": "valve",
        "file": SimpleUploadedFile("log.csv", problem["trend"].read_bytes()),
        **fields,
    }
    return client.post(f"/measured/trends/upload/?site={site.pk}", data)


def test_a_new_site_is_offered_the_bundled_types_and_an_fmu_upload(people, problem):
    c = client_for(people.engineer)
    page = c.get(f"/measured/trends/upload/?site={people.site_a.pk}").content.decode()
    assert f'<option value="{TYPE}" selected>' in page  # no FMU yet: the first bundled type
    assert 'value="reheater-valve-loop"' in page
    link = re.search(r'id="fmu-upload-link" href="([^"]+)"', page).group(1)
    assert link == f"/models/upload/?site={people.site_a.pk}"
    assert c.get(link).status_code == 200

    r = upload_page_post(c, people.site_a, problem, system_type=TYPE)
    assert r.status_code == 302, r.context and r.context["form"].errors
    trend = Trend.objects.get()
    model = trend.system_model
    assert model.system_type == TYPE and model.site == people.site_a
    assert model.sha256 == bundled_sha256()
    # the next trend of that type takes the same stored model
    upload_page_post(c, people.site_a, problem, system_type=TYPE, name="second")
    assert SystemModel.objects.filter(site=people.site_a).count() == 1
    assert Trend.objects.filter(system_model=model).count() == 2


def test_neither_or_both_of_fmu_and_type_are_named(people, problem):
    c = client_for(people.engineer)
    r = upload_page_post(c, people.site_a, problem)
    assert "choose the site&#x27;s FMU or a bundled system type" in r.content.decode()
    assert not Trend.objects.exists()


def bundled_sha256() -> str:
    import hashlib

    return hashlib.sha256(bundled.fmu_path("reheater").read_bytes()).hexdigest()


@pytest.fixture
def version(people, problem, django_capture_on_commit_callbacks):
    """A calibration of V_flow_max on a trend of the bundled type, stored as version 2, at a
    site in Europe/Berlin."""
    people.site_a.timezone = "Europe/Berlin"
    people.site_a.save()
    c = client_for(people.engineer)
    upload_page_post(c, people.site_a, problem, system_type=TYPE)
    trend = mapped(Trend.objects.get(), CAL_MAPPING)
    with django_capture_on_commit_callbacks(execute=False):
        calibration = calibrations.start(trend, FLOW_REQUEST, people.engineer)
    calibrations.run(calibration.pk)
    calibration.refresh_from_db()
    assert calibration.status == CalibrationStatus.DONE, calibration.error
    return calibrations.store_version(calibration, people.engineer), calibration


def test_a_version_keeps_the_type_and_the_held_parameters(version, problem):
    model, calibration = version
    assert model.system_type == TYPE and model.version == 2
    value = calibration.result["parameters"]["V_flow_max"]["value"]
    assert value == pytest.approx(problem["true"]["V_flow_max"], rel=0.05)
    assert model.parameters == {"pump_control": 0, "valve_control": 0, "V_flow_max": value}


@pytest.mark.slow
def test_an_assessment_on_the_version_has_the_types_boundaries_and_runs_feasible(people, version):
    model, calibration = version
    c = client_for(people.engineer)
    page = c.get(f"/measured/calibrations/{calibration.pk}/").content.decode()
    href = re.search(r'id="assess-version" href="([^"]+)"', page).group(1).replace("&amp;", "&")
    form = c.get(href)
    assert form.status_code == 200
    text = form.content.decode()
    assert "T_air_in" in text and "313.15" not in text
    choice = systems.resolve(f"model:{model.pk}", SystemModel.objects.filter(site=people.site_a))
    config = systems.user_config(systems.starter_config(choice), choice)
    preset = systems.preset(TYPE)
    assert config["doe"]["setpoint"] == preset["doe"]["setpoint"]  # 290-298 K
    assert config["doe"]["disturbances"] == preset["doe"]["disturbances"]  # T_air_in 285-295 K
    assert config["simulation"]["reference"] == preset["simulation"]["reference"]
    config["doe"]["n_scenarios"] = 4
    engine = sources.engine_config(config, site_id=people.site_a.pk, system_model=model)
    # the type's loop runs the valve's PI; the version's calibrated value stays
    assert engine["system"]["parameters"]["valve_control"] == 1
    assert engine["system"]["parameters"]["V_flow_max"] == model.parameters["V_flow_max"]
    feasible = feasibility(engine)
    # as feasible as the bundled type's own assessment of the same scenarios (its 4th has a
    # setpoint below what the coil delivers at the pump's minimum)
    own = {"system": TYPE, "controller": config["controller"], "doe": {"n_scenarios": 4}}
    assert feasible == feasibility(own) == [True, True, True, False]


def feasibility(config: dict) -> list[bool]:
    planned = pipeline.plan(config)
    runs = [pipeline.run_tested(planned["config"], s) for s in planned["scenarios"]]
    assert [r["status"] for r in runs] == ["ok"] * len(runs)
    return [r["feasible"] for r in runs]


def test_the_fit_figure_has_axis_titles_with_units_in_the_site_time(version):
    _, calibration = version
    layout = json.loads(calibration.figure)["layout"]
    axes = {k: v for k, v in layout.items() if re.fullmatch(r"[xy]axis\d*", k)}
    y_titles = [v["title"]["text"] for k, v in axes.items() if k.startswith("y")]
    assert y_titles == ["flow (m3/s)"]
    x_titles = [v.get("title", {}).get("text") for k, v in axes.items() if k.startswith("x")]
    assert "local time (Europe/Berlin)" in x_titles


def test_the_calibration_form_keeps_every_row_after_an_error(people, problem):
    c = client_for(people.engineer)
    upload_page_post(c, people.site_a, problem, system_type=TYPE)
    trend = mapped(Trend.objects.get(), CAL_MAPPING)
    post = {
        "name": "two tuners",
        "tuner-0": "V_flow_max",
        "low-0": "3e-4",
        "high-0": "1e-3",
        "tuner-1": "Q_nom",
        "low-1": "many",
        "high-1": "70000",
        "class-0": "hydraulics",
        "class-start-0": "0",
        "class-stop-0": "2",
        "class-tuners-0": "V_flow_max",
        "class-goals-0": "flow",
        "validation-start": "2",
        "validation-stop": "4",
        "held": "pump_control=0, valve_control=0",
        "warmup": "900",
        "max_evaluations": "50",
        "method": "differential_evolution",
    }
    rows = goal_rows(trend)
    post[f"goal-{rows[0]['index']}"] = "1"  # the first goal only, weight 2
    post[f"weight-{rows[0]['index']}"] = "2"
    r = c.post(f"/measured/trends/{trend.pk}/calibrate/", post)
    assert r.status_code == 200 and any("low-1" in i for i in r.context["issues"])
    assert not Calibration.objects.exists()
    page = r.content.decode()
    for key in ("low-0", "high-0", "low-1", "high-1", "class-0", "class-start-0", "class-stop-0"):
        assert re.search(rf'name="{key}" id="{key}" value="{re.escape(post[key])}"', page), key
    for key in ("class-tuners-0", "class-goals-0", "validation-start", "validation-stop"):
        assert f'id="{key}" value="{post[key]}"' in page, key
    assert '<option value="V_flow_max" selected>' in page
    assert '<option value="Q_nom" selected>' in page
    assert '<option value="differential_evolution" selected>' in page
    assert f'id="weight-{rows[0]["index"]}" value="2"' in page
    assert f'id="goal-{rows[0]["index"]}" value="1" checked' in page
    assert f'id="goal-{rows[1]["index"]}" value="1">' in page  # left unchecked
    for key in ("held", "warmup", "max_evaluations"):
        assert f'value="{post[key]}"' in page, key
    start = datetime.fromisoformat(trend.detected["start"].replace("Z", "+00:00"))
    local = start.astimezone(ZoneInfo(people.site_a.timezone)).strftime("%Y-%m-%d %H:%M:%S %Z")
    assert f'<span id="trend-start">{local}</span>' in page


def test_a_new_site_takes_the_installations_time_zone(db, settings):
    settings.TIME_ZONE = "Europe/Vienna"
    assert Site.objects.create(name="new").timezone == "Europe/Vienna"


def test_the_measured_pages_show_the_site_time_zone(people, problem):
    people.site_a.timezone = "America/New_York"
    people.site_a.save()
    c = client_for(people.engineer)
    upload_page_post(c, people.site_a, problem, system_type=TYPE)
    trend = Trend.objects.get()
    page = c.get(f"/measured/trends/{trend.pk}/").content.decode()
    assert 'id="site-zone">America/New_York<' in page
    start = datetime.fromisoformat(trend.detected["start"].replace("Z", "+00:00"))
    local = start.astimezone(ZoneInfo("America/New_York")).strftime("%Y-%m-%d %H:%M:%S %Z")
    assert f'<span data-time="start">{local}</span>' in page and local.endswith("EDT")
    gap = trend.detected["gaps"][0]["from"]
    gap_local = datetime.fromisoformat(gap.replace("Z", "+00:00")).astimezone(
        ZoneInfo("America/New_York")
    )
    assert gap_local.strftime("%Y-%m-%d %H:%M:%S %Z") in page
    assert trend.detected["start"] not in page  # not the stored UTC text
    index = c.get("/measured/").content.decode()
    assert local in index
    upload = c.get(f"/measured/trends/upload/?site={people.site_a.pk}").content.decode()
    assert 'value="America/New_York"' in upload  # the trend's local times default to the site's
    assert start.tzinfo == UTC


# --------------------------------------------------------------------------- plots


def titled_axes(figure_text: str) -> dict[str, str]:
    """Axis name -> title text of a plotly figure's JSON."""
    layout = json.loads(figure_text)["layout"]
    return {
        k: (v.get("title") or {}).get("text", "")
        for k, v in layout.items()
        if re.fullmatch(r"[xy]axis\d*", k)
    }


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """The synthetic plant's step test in degC, Berlin time (``synthetic.step_test``)."""
    return synthetic.step_test(tmp_path_factory.mktemp("plots"))


@pytest.mark.slow
def test_the_step_and_replay_plots_have_axis_titles_with_units(people, made):
    from tests.webapp.test_measured import upload
    from tests.webapp.test_measured_replay import LOOP, MAPPING, OPTIONS

    people.site_a.timezone = "Europe/Berlin"
    people.site_a.save()
    model = bundled_models_model(people)
    model.parameters = dict(made["true"])
    model.save()
    trend = mapped(upload(people.site_a, model, people.engineer, made["trend"], OPTIONS), MAPPING)
    c = client_for(people.viewer)
    r = c.get(f"/measured/trends/{trend.pk}/steps/", LOOP)
    step = r.context["steps"][0]
    axes = titled_axes(r.context["figures"][0])
    # r and y in the step's one unit (the log's: degC), as the table has them; u in %
    assert step["unit"] == "degC"
    assert axes["yaxis"] == f"{LOOP['y']} (degC)" and axes["yaxis2"] == f"{LOOP['u']} (%)"
    assert axes["xaxis2"] == "time since the step (min)"
    local = datetime.fromisoformat(step["time"].replace("Z", "+00:00")).astimezone(
        ZoneInfo("Europe/Berlin")
    )
    title = json.loads(r.context["figures"][0])["layout"]["title"]["text"]
    assert title.startswith(f"step at {local.strftime('%Y-%m-%d %H:%M:%S %Z')}")


def test_the_replay_plot_has_axis_titles_in_the_steps_units(people_tx, made):
    """The replay runs in a worker (the page answers 202 until it has): its figure's axes are
    titled in the units of the step's own figure."""
    from tests.webapp.harness import Worker, purge_queue
    from tests.webapp.test_measured import upload
    from tests.webapp.test_measured_replay import CONTROLLER, LOOP, MAPPING, OPTIONS, replayed

    model = bundled_models_model(people_tx)
    model.parameters = dict(made["true"])
    model.save()
    trend = mapped(
        upload(people_tx.site_a, model, people_tx.engineer, made["trend"], OPTIONS), MAPPING
    )
    c = client_for(people_tx.viewer)
    step_axes = titled_axes(
        c.get(f"/measured/trends/{trend.pk}/steps/", LOOP).context["figures"][0]
    )
    purge_queue()
    worker = Worker(concurrency=1).start()
    try:
        query = {**LOOP, **CONTROLLER, "step": 0}
        r = replayed(c.get, f"/measured/trends/{trend.pk}/steps/replay/", query)
    finally:
        worker.stop()
    assert r.status_code == 200, r.context["error"]
    axes = titled_axes(r.context["figure"])
    assert axes["yaxis"] == step_axes["yaxis"] and axes["yaxis2"] == f"{LOOP['u']} (%)"
    assert axes["xaxis2"] == "time since the step (min)"


def bundled_models_model(people):
    from webapp.measured.bundled_models import model_for_type

    return model_for_type(people.site_a, TYPE, people.engineer)


def test_a_time_zone_that_does_not_exist_is_refused(db):
    from django.core.exceptions import ValidationError

    with pytest.raises(ValidationError) as info:
        Site(name="moon", timezone="Moon/Base").full_clean()
    assert "'Moon/Base' is not a time zone" in str(info.value)
