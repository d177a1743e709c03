"""An uploaded FMU runs under the name it was uploaded with: what the engine says about it in a
run's errors names the user's file, never this host's cache name (its sha256)."""

from __future__ import annotations

import uuid
from pathlib import Path

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile

from tests.webapp.harness import fmu_bytes, fopdt_config
from webapp.assessments import blobs
from webapp.assessments.fmus import store_fmu
from webapp.assessments.models import Assessment, Status
from webapp.assessments.tasks import plan_assessment

pytestmark = pytest.mark.django_db


@pytest.fixture
def boiler(people):
    upload = SimpleUploadedFile("Boiler plant v2.fmu", fmu_bytes())
    return store_fmu(people.site_a, "Boiler", upload, people.engineer)


def test_the_hosts_copy_has_the_uploaded_name_and_the_same_bytes(boiler):
    path = Path(blobs.fmu_path(boiler))
    assert path.name == "Boiler plant v2.fmu" and boiler.sha256 in str(path.parent)
    assert path.read_bytes() == fmu_bytes()
    assert blobs.fmu_path(boiler) == str(path)  # made once


def test_a_run_error_names_the_uploaded_file(people, boiler):
    config = fopdt_config(2)
    del config["system"]["model"]  # the uploaded FMU instead of the bundled one
    config["system"]["y"] = "y_typo"
    a = Assessment.objects.create(
        site=people.site_a,
        name="typo",
        config=config,
        system_model=boiler,
        status=Status.QUEUED,
        run_token=uuid.uuid4().hex,
    )
    plan_assessment(a.pk, a.run_token)  # the worker's task body, in this process
    a.refresh_from_db()
    assert a.status == Status.FAILED
    text = str(a.error)
    assert "'y_typo' is not a variable of Boiler plant v2.fmu" in text, text
    assert boiler.sha256 not in text


@pytest.mark.parametrize(
    "original, name",
    [("../../etc/x.fmu", "x.fmu"), ("C:\\models\\AHU 3.FMU", "AHU 3.FMU"), ("", "model.fmu")],
)
def test_a_file_name_is_made_safe(original, name):
    assert blobs.upload_name(original, suffix=".fmu") == name
