"""The new-assessment form and the JSON view: variables from the model description, every
error of load_config shown at the field it concerns, the same validation in both views, clone."""

from __future__ import annotations

import html
import json
import re

import pytest
from django.test import Client

from assessment.config.loading import load_config
from assessment.errors import ConfigError
from tests.webapp.harness import fopdt_config, make_done_assessment, make_system_model
from webapp.assessments.models import Assessment, Status
from webapp.assessments.sources import engine_config_of


@pytest.fixture
def eng(people):
    c = Client()
    c.force_login(people.engineer)
    people.client = c
    people.model = make_system_model(people.site_a, people.engineer, name="Uploaded FOPDT")
    return people


def form_url(w) -> str:
    return f"/assessments/new/?site={w.site_a.pk}&system=model:{w.model.pk}"


def options(page: str, field: str) -> list[str]:
    select = re.search(rf'<select name="{field}"[^>]*>(.*?)</select>', page, re.S).group(1)
    return re.findall(r'<option value="([^"]*)"', select)


def initial_post(w) -> dict:
    """The form's own initial values, as a browser would submit them unchanged."""
    page = w.client.get(form_url(w)).content.decode()
    data = {}
    for name, value in re.findall(
        r'<input type="(?:text|number)" name="([^"]+)" value="([^"]*)"', page
    ):
        data[name] = value
    for name in re.findall(r'<select name="([^"]+)"', page):
        select = re.search(
            rf'<select name="{re.escape(name)}"[^>]*>(.*?)</select>', page, re.S
        ).group(1)
        chosen = re.search(r'<option value="([^"]*)"[^>]*selected', select)
        data[name] = chosen.group(1) if chosen else ""
    for name, value in re.findall(r'<input type="hidden" name="([^"]+)" value="([^"]*)"', page):
        data[name] = value
    data.pop("csrfmiddlewaretoken", None)
    return data


def test_variables_are_listed_from_the_model_description(eng):
    page = eng.client.get(form_url(eng)).content.decode()
    assert options(page, "y") == ["y"]
    assert options(page, "u") == ["u", "d"] or set(options(page, "u")) == {"u", "d"}
    assert set(options(page, "z-0-variable")) == {"", "u", "d"}


def test_valid_form_creates_a_draft_whose_config_validates(eng):
    data = initial_post(eng)
    data.update(
        {
            "name": "Form-made",
            "y": "y",
            "u": "u",
            "kp": "2.5",
            "ti": "80",
            "n_scenarios": "5",
            "sp-function": "step",
            "sp-initial_0": "10",
            "sp-final_0": "15",
            "sp-final_1": "25",
            "z-0-variable": "d",
            "z-0-function": "constant",
            "z-0-value_0": "-1",
            "z-0-value_1": "1",
            "save": "1",
        }
    )
    response = eng.client.post("/assessments/new/", data)
    assert response.status_code == 302, response.content.decode()[:3000]
    a = Assessment.objects.get(name="Form-made")
    assert a.status == Status.DRAFT and a.system_model == eng.model
    assert a.config["controller"]["kp"] == 2.5 and a.config["controller"]["ti"] == 80
    assert a.config["doe"]["setpoint"] == {
        "function": "step",
        "initial": 10.0,
        "final": {"min": 15.0, "max": 25.0},
    }
    assert a.config["doe"]["disturbances"] == [
        {"function": "constant", "variable": "d", "value": {"min": -1.0, "max": 1.0}}
    ]
    assert "fmu" not in a.config["system"]  # the server path is filled in at run time only
    load_config(engine_config_of(a))  # the engine accepts what the form stored


def _errors_by_field(page: str) -> dict[str, str]:
    """Field name -> the error text shown inside that field's box."""
    out = {}
    for chunk in page.split('<div class="field')[1:]:
        if not chunk.startswith(" has-error"):
            continue
        ident = re.search(r'data-field-name="([^"]+)"', chunk).group(1)
        out[ident] = re.search(r"data-pointer-error>(.*?)</div>", chunk, re.S).group(1)
    return out


FIELD_OF = {
    "/controller/kp": "kp",
    "/doe/n_scenarios": "n_scenarios",
    "/doe/setpoint/final": "sp-final",
    "/doe/setpoint/final/min": "sp-final",  # a range without its lower end
    "/simulation/initialization_time": "initialization_time",
}


def _engine_issues(w, *, kp, n, final, time_, init) -> dict[str, str]:
    """What load_config itself says about the same config (the independent expectation)."""
    config = {
        "name": "Bad",
        "system": {"y": "y", "u": "u", "fmu": w.model.file.path},
        "controller": {"type": "pid", "kp": kp, "ti": 80.0},
        "doe": {
            "n_scenarios": n,
            "setpoint": {"function": "step", "initial": 10.0, "final": final},
        },
        "simulation": {"time": time_, "initialization_time": init, "step": 1.0},
    }
    with pytest.raises(ConfigError) as err:
        load_config(config)
    return {i.pointer: i.message for i in err.value.issues}


@pytest.mark.parametrize(
    "kp, n, final_lo, final_hi, time_, init",
    [
        ("-1", "0", "", "25", "900", "300"),  # schema errors
        ("2", "3", "15", "25", "900", "1200"),  # a semantic error: init after the end
    ],
)
def test_every_engine_error_is_shown_at_its_field(eng, kp, n, final_lo, final_hi, time_, init):
    data = initial_post(eng)
    data.update(
        {
            "name": "Bad",
            "y": "y",
            "u": "u",
            "kp": kp,
            "ti": "80",
            "n_scenarios": n,
            "sim_time": time_,
            "initialization_time": init,
            "step": "1",
            "sp-function": "step",
            "sp-initial_0": "10",
            "sp-initial_1": "",
            "sp-final_0": final_lo,
            "sp-final_1": final_hi,
            "save": "1",
        }
    )
    response = eng.client.post("/assessments/new/", data)
    assert response.status_code == 200
    shown = _errors_by_field(response.content.decode())
    final = (
        {"min": float(final_lo), "max": float(final_hi)} if final_lo else {"max": float(final_hi)}
    )
    expected = _engine_issues(
        eng, kp=float(kp), n=int(n), final=final, time_=float(time_), init=float(init)
    )
    assert expected, "the config should be invalid"
    assert {FIELD_OF[p] for p in expected} == set(shown), (expected, shown)
    for pointer, message in expected.items():
        assert html.unescape(shown[FIELD_OF[pointer]]) == message
    assert not Assessment.objects.filter(name="Bad").exists()


def test_json_view_uses_the_same_validation(eng):
    config = fopdt_config(2)
    config["doe"]["n_scenarios"] = 0
    config["controller"]["kp"] = -3
    response = eng.client.post(
        f"/assessments/new/json/?site={eng.site_a.pk}",
        {"site": eng.site_a.pk, "config": json.dumps(config), "save": "1"},
    )
    page = response.content.decode()
    assert response.status_code == 200
    assert "<code>/doe/n_scenarios</code>" in page and "<code>/controller/kp</code>" in page
    bad_json = eng.client.post(
        "/assessments/new/json/", {"site": eng.site_a.pk, "config": "{not json", "save": "1"}
    )
    assert "not valid JSON" in bad_json.content.decode()
    ok = eng.client.post(
        "/assessments/new/json/",
        {"site": eng.site_a.pk, "config": json.dumps(fopdt_config(2)), "save": "1"},
    )
    assert ok.status_code == 302
    assert Assessment.objects.get(name="FOPDT loop").config == fopdt_config(2)


def test_clone_keeps_the_config_and_opens_the_form(eng):
    a = make_done_assessment(eng.site_a, eng.engineer, name="Original")
    response = eng.client.post(f"/assessments/{a.pk}/clone/")
    clone = Assessment.objects.get(cloned_from=a)
    assert response["Location"] == f"/assessments/{clone.pk}/edit/"
    assert clone.config == a.config and clone.status == Status.DRAFT
    page = eng.client.get(response["Location"]).content.decode()
    assert 'id="config-form"' in page and 'value="1.0"' in page  # kp of the original


def test_a_running_assessment_cannot_be_edited(eng):
    a = Assessment.objects.create(
        site=eng.site_a, name="busy", config=fopdt_config(2), status=Status.RUNNING
    )
    response = eng.client.get(f"/assessments/{a.pk}/edit/")
    assert response.status_code == 302 and response["Location"] == f"/assessments/{a.pk}/"
