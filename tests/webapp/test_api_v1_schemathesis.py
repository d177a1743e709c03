"""Property-based tests of /api/v1/ from its own OpenAPI document (schemathesis over the WSGI
application, in this process): every operation with generated parameters and bodies, as an
engineer of a site with a finished assessment and a loop, answers no 500 and nothing that
contradicts the document. A fixed seed and a few examples per operation keep it bounded."""

from __future__ import annotations

import pytest
import schemathesis
from django.core.signals import request_finished, request_started
from django.db import close_old_connections
from hypothesis import HealthCheck, Phase, settings
from rest_framework.authtoken.models import Token
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import response_schema_conformance

from tests.webapp.harness import make_done_assessment, purge_queue
from webapp.wsgi import application

pytestmark = [pytest.mark.redis, pytest.mark.django_db]

schema = schemathesis.openapi.from_wsgi("/api/v1/schema/?format=json", application)


@pytest.fixture
def token(people):
    # Django's test client keeps the test's database connection open between requests; the
    # WSGI handler that schemathesis calls would close it at the start and end of each.
    for signal in (request_started, request_finished):
        signal.disconnect(close_old_connections)
    from webapp.loops import records

    make_done_assessment(people.site_a, people.engineer)
    records.create(
        {"name": "AHU-1 pump", "system": "fopdt", "kp": 2, "ti": 300, "y_point": "T"},
        people.site_a,
        people.engineer,
    )
    yield Token.objects.create(user=people.engineer).key
    for signal in (request_started, request_finished):
        signal.connect(close_old_connections)
    purge_queue()  # an assessment created with start=true queues its plan


@schema.parametrize()
@settings(
    max_examples=3,
    derandomize=True,
    deadline=None,
    database=None,
    phases=[Phase.explicit, Phase.generate],
    suppress_health_check=list(HealthCheck),
)
def test_api_v1_answers_no_500_and_what_its_document_says(case, token):
    case.call_and_validate(
        headers={"Authorization": f"Token {token}"},
        checks=[not_a_server_error, response_schema_conformance],
    )
