"""The loops' scheduler against the real Redis and a real worker: the periodic check, sent
as Celery beat sends it with the clock moved on, starts the re-assessment of a loop that is
due; the run finishes on the worker with the loop's current parameters; the next check
stores what changed since the run before."""

from __future__ import annotations

from datetime import timedelta

import pytest
from django.conf import settings
from django.utils import timezone

from tests.webapp.harness import Worker, make_done_assessment, purge_queue, wait_ended
from webapp.assessments.models import Status
from webapp.loops import records
from webapp.loops.models import LoopAssessment, Trigger
from webapp.loops.tasks import check_loops

pytestmark = [pytest.mark.redis, pytest.mark.django_db(transaction=True)]


def test_the_periodic_check_reassesses_a_due_loop_on_the_worker(people_tx):
    people = people_tx
    loop = records.create(
        {
            "name": "Heating circuit 2",
            "kp": "1.0",
            "ti": "100",
            "y_point": "HC2.T",
            "r_point": "HC2.Tsp",
            "every_days": "7",
        },
        people.site_a,
        people.engineer,
    )
    first = make_done_assessment(people.site_a, people.engineer, name="first")
    LoopAssessment.objects.create(loop=loop, assessment=first)
    loop.controller = {**loop.controller, "kp": 2.0}  # changed in the BMS since the first run
    loop.save()
    assert settings.CELERY_BEAT_SCHEDULE["loops-check"]["task"] == check_loops.name
    purge_queue()
    worker = Worker(concurrency=2).start()
    try:
        soon = timezone.now() + timedelta(days=3)
        result = check_loops.apply_async(kwargs={"now": soon.isoformat()})
        assert result.get(timeout=60) == {"started": [], "recorded": 1}  # not due yet
        later = timezone.now() + timedelta(days=8)
        result = check_loops.apply_async(kwargs={"now": later.isoformat()})
        started = result.get(timeout=60)["started"]
        assert len(started) == 1
        run = LoopAssessment.objects.get(assessment_id=started[0])
        assert run.trigger == Trigger.SCHEDULE and run.created_at == later
        assessment = wait_ended(run.assessment, timeout=240)
        assert assessment.status == Status.DONE, assessment.error
        assert assessment.config["controller"]["kp"] == 2.0
        assert assessment.config["doe"] == first.config["doe"]
        result = check_loops.apply_async(kwargs={"now": (later + timedelta(hours=1)).isoformat()})
        assert result.get(timeout=60) == {"started": [], "recorded": 1}
        run.refresh_from_db()
        assert run.changes["since"] == first.pk
        assert run.changes["controller"][0]["kp"] == 1.0
        assert run.changes["controller"][1]["kp"] == 2.0
        assert run.changes["eta_mean"][1] == assessment.summary["eta"]["mean"]
    finally:
        worker.stop()
