"""The form: a setpoint proposed from an uploaded model's description, a warning when a range
lies far from the model's typical values, every problem in one pass, decimal commas."""

from __future__ import annotations

import re

import pytest
from django.test import Client

from tests.webapp.harness import fmu_bytes, make_system_model
from tests.webapp.test_forms import initial_post
from webapp.assessments.models import Assessment


class Room:
    def __init__(self, people):
        self.client = Client()
        self.client.force_login(people.engineer)
        self.site_a = people.site_a
        self.model = make_system_model(
            people.site_a, people.engineer, name="Room", data=fmu_bytes("room")
        )


@pytest.fixture
def eng_fopdt(people):
    people.client = Client()
    people.client.force_login(people.engineer)
    people.model = make_system_model(people.site_a, people.engineer, name="Uploaded FOPDT")
    return people


def value_of(page: str, name: str) -> str:
    return re.search(rf'name="{re.escape(name)}" value="([^"]*)"', page).group(1)


def test_an_uploaded_room_model_starts_with_a_setpoint_near_its_temperature(people):
    w = Room(people)
    page = w.client.get(f"/assessments/new/?site={w.site_a.pk}&system=model:{w.model.pk}")
    page = page.content.decode()
    assert 'id="id_y"' in page
    assert float(value_of(page, "sp-initial_0")) == 293.15
    assert float(value_of(page, "sp-final_0")) == 294.15
    assert 'id="far-ranges"' not in page


def test_a_setpoint_far_from_the_model_is_saved_with_a_warning(people):
    w = Room(people)
    data = initial_post(w)
    data.update({"name": "far", "sp-initial_0": "0", "sp-final_0": "1", "sp-final_1": "2"})
    data["save"] = "1"
    response = w.client.post("/assessments/new/", data, follow=True)
    page = response.content.decode()
    assert "/doe/setpoint/initial: 0 K lies far from T_room" in page
    assert "293.15 K" in page


def test_every_problem_is_reported_in_one_pass_with_a_focused_summary(eng_fopdt):
    w = eng_fopdt
    data = initial_post(w)
    data.update(
        {
            "name": "all at once",
            "kp": "abc",
            "ti": "-5",
            "n_scenarios": "0",
            "ref_kp_0": "60",
            "ref_kp_1": "50",
            "save": "1",
        }
    )
    page = w.client.post("/assessments/new/", data).content.decode()
    summary = re.search(r'<div class="errors" id="form-errors"([^>]*)>(.*?)</div>', page, re.S)
    assert summary and "data-focus-on-load" in summary.group(1)
    text = summary.group(2)
    assert "4 problems" in text
    assert 'href="#id_kp"' in text and "Enter a number" in text
    assert 'href="#id_ti"' in text and "greater than 0" in text
    assert 'href="#id_n_scenarios"' in text and "at least 1" in text
    assert 'href="#id_ref_kp_0"' in text and "lower bound 60.0 exceeds upper bound 50.0" in text


def test_a_decimal_comma_is_refused_with_a_hint_not_read_as_15(eng_fopdt):
    w = eng_fopdt
    data = initial_post(w)
    data.update({"name": "comma", "kp": "1,5", "save": "1"})
    page = w.client.post("/assessments/new/", data).content.decode()
    assert "write 1.5 with a point" in page
    assert not Assessment.objects.filter(name="comma").exists()


def test_a_decimal_comma_is_read_as_a_decimal_where_the_locale_writes_one(eng_fopdt, settings):
    from webapp.assessments.configform import NumberField

    settings.LANGUAGE_CODE = "de"  # German writes 1,5
    assert NumberField().clean("1,5") == 1.5


def test_both_boxes_of_a_range_have_a_name(eng_fopdt):
    w = eng_fopdt
    page = w.client.get(f"/assessments/new/?site={w.site_a.pk}&system=model:{w.model.pk}")
    page = page.content.decode()
    assert 'aria-label="reference Kp bounds (%/K): maximum"' in page
    boxes = re.findall(r"<input[^>]*class=\"num\"[^>]*>", page)
    assert boxes and all("aria-label=" in b for b in boxes)
