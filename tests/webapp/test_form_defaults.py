"""The form proposes a setpoint from an uploaded model's description and warns when a range
lies far from the model's typical values."""

from __future__ import annotations

import re

from django.test import Client

from tests.webapp.harness import fmu_bytes, make_system_model
from tests.webapp.test_forms import initial_post


class Room:
    def __init__(self, people):
        self.client = Client()
        self.client.force_login(people.engineer)
        self.site_a = people.site_a
        self.model = make_system_model(
            people.site_a, people.engineer, name="Room", data=fmu_bytes("room")
        )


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
