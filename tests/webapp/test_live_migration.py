"""Moving LiveSession and ScenarioPart into the live app changed no table: a database at
assessments 0007 with live rows keeps every row through the migrations that move them, and
back. Runs on the database of DATABASE_URL (SQLite or PostgreSQL)."""

from __future__ import annotations

import pytest
from django.contrib.contenttypes.models import ContentType
from django.db import connection
from django.db.migrations.executor import MigrationExecutor

from webapp.assessments.models import Assessment
from webapp.live.models import LiveSession, ScenarioPart

pytestmark = pytest.mark.django_db(transaction=True)

BEFORE = [("assessments", "0007_scenario_infeasible_reason"), ("live", None)]


def migrate(targets) -> MigrationExecutor:
    executor = MigrationExecutor(connection)
    executor.loader.build_graph()
    executor.migrate(targets)
    return executor


def leaves() -> list[tuple[str, str]]:
    return MigrationExecutor(connection).loader.graph.leaf_nodes()


def test_live_rows_written_before_the_move_are_the_live_apps_rows_after_it(people):
    latest = leaves()
    old = migrate(BEFORE).loader.project_state(BEFORE[:1]).apps
    try:
        OldAssessment = old.get_model("assessments", "Assessment")
        OldSession = old.get_model("assessments", "LiveSession")
        OldPart = old.get_model("assessments", "ScenarioPart")
        a = OldAssessment.objects.create(site_id=people.site_a.pk, name="live before", config={})
        OldSession.objects.create(assessment=a, index=0, token="t0", state="done", step=601)
        OldSession.objects.create(assessment=a, index=1, token="t1", state="failed", step=7)
        OldPart.objects.create(assessment=a, index=0, kind="reference", data=b"\x01\x02")
        # As a database of before the move has it: the content type in the assessments app.
        ContentType.objects.get_or_create(app_label="assessments", model="livesession")
        assert not ContentType.objects.filter(app_label="live", model="livesession").exists()
    finally:
        migrate(latest)

    sessions = list(LiveSession.objects.filter(assessment_id=a.pk).order_by("index"))
    assert [(s.index, s.token, s.state, s.step) for s in sessions] == [
        (0, "t0", "done", 601),
        (1, "t1", "failed", 7),
    ]
    (part,) = ScenarioPart.objects.filter(assessment_id=a.pk)
    assert (part.index, part.kind, bytes(part.data)) == (0, "reference", b"\x01\x02")
    # The rows are reached from the assessment as before, and deleted with it.
    assert Assessment.objects.get(pk=a.pk).live_sessions.count() == 2
    ContentType.objects.clear_cache()
    assert ContentType.objects.get_for_model(LiveSession).app_label == "live"
    assert not ContentType.objects.filter(app_label="assessments", model="livesession").exists()
    Assessment.objects.filter(pk=a.pk).delete()
    assert not LiveSession.objects.filter(assessment_id=a.pk).exists()


def test_the_move_is_reversible_with_the_rows_kept(people):
    latest = leaves()
    a = Assessment.objects.create(site=people.site_a, name="live after", config={})
    LiveSession.objects.create(assessment=a, index=0, token="t-after", state="queued")
    old = migrate(BEFORE).loader.project_state(BEFORE[:1]).apps
    try:
        OldSession = old.get_model("assessments", "LiveSession")
        assert list(OldSession.objects.values_list("token", flat=True)) == ["t-after"]
    finally:
        migrate(latest)
    assert LiveSession.objects.get(assessment=a).token == "t-after"
