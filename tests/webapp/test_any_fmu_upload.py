"""An uploaded FMU from another tool's kind (tests/fmus/overwrite: a Boolean _activate input,
Float32 and Int32 ports): the form checks the mapping with the engine's one rule."""

from __future__ import annotations

import html

import pytest
from django.test import Client

from tests.fmus import build_test_fmu
from tests.webapp.harness import make_system_model
from tests.webapp.test_forms import _errors_by_field, initial_post, options


@pytest.fixture
def eng(people, tmp_path):
    c = Client()
    c.force_login(people.engineer)
    people.client = c
    data = build_test_fmu("overwrite", tmp_path, fmi_version="3.0").read_bytes()
    people.model = make_system_model(people.site_a, people.engineer, name="Overwrite", data=data)
    return people


def post(eng, **fields):
    data = initial_post(eng)
    data.update(
        {
            "name": "Overwrite loop",
            "kp": "2",
            "ti": "80",
            "n_scenarios": "2",
            "sp-function": "step",
            "sp-initial_0": "293",
            "sp-final_0": "296",
            "sp-final_1": "",
            "save": "1",
            **fields,
        }
    )
    return eng.client.post("/assessments/new/", data)


def test_the_form_offers_every_input_and_refuses_a_boolean_u_by_the_engines_rule(eng):
    page = eng.client.get(
        f"/assessments/new/?site={eng.site_a.pk}&system=model:{eng.model.pk}"
    ).content.decode()
    assert "u_ove_activate" in options(page, "u")
    response = post(eng, y="y", u="u_ove_activate")
    assert response.status_code == 200
    shown = html.unescape(_errors_by_field(response.content.decode())["u"])
    assert shown.startswith("'u_ove_activate' is a discrete input of type Boolean")
    assert "an input of this type can be held constant under system.inputs" in shown


def test_the_form_accepts_float32_ports(eng):
    response = post(eng, y="y_f32", u="u_f32")
    assert response.status_code == 302, response.content.decode()[:2000]


def test_the_plain_report_speaks_the_units_of_the_model():
    # The report page's sentences (webapp.assessments.wording) come from assessment.report.narrative.
    from assessment.report.narrative import report_text

    results = {
        "config": {"controller": {"type": "pid", "kp": 20.0, "ti": 300.0}},
        "summary": {
            "units": {"y": "m", "u": "%", "kp": "%/m"},
            "suggestion": {"kp": 50.0, "ti": 60.0, "td": 0.0, "vendor": {"xp": 2.0, "tn": 60.0}},
        },
        "scenarios": [],
        "parameter_names": [],
    }
    text = report_text(results, system_label="a tank")
    assert "Kp = 20.0 %/m" in text["what"]
    assert "Kp = 50.0 %/m" in text["change"] and "Xp = 2.00 m" in text["change"]
