"""Two workers that share nothing but the database and Redis (their own working folders,
caches, media roots and node names) complete one assessment of an uploaded FMU together: the
FMU comes from the database, not from the web host's disk."""

from __future__ import annotations

import os
import re

import pytest

from tests.webapp.harness import (
    TMP,
    Worker,
    fopdt_config,
    make_system_model,
    purge_queue,
    wait_ended,
)
from webapp.assessments import workflow
from webapp.assessments.models import Assessment, ScenarioResult, Status

pytestmark = [pytest.mark.redis, pytest.mark.slow, pytest.mark.django_db(transaction=True)]


def host(name: str) -> Worker:
    root = TMP / f"host-{name}"
    env = {"LOOPCHECK_VAR_DIR": str(root / "var"), "LOOPCHECK_CACHE_DIR": str(root / "cache")}
    return Worker(concurrency=1, extra_env=env, cwd=root / "work")


def scenarios_run(log: str) -> int:
    return sum(
        int(n) for n in re.findall(r"run_scenarios\[[^\]]+\] succeeded in [\d.]+s: (\d+)", log)
    )


def test_two_hosts_complete_one_assessment_from_the_database_alone(people_tx):
    purge_queue()
    sm = make_system_model(people_tx.site_a, people_tx.engineer, name="uploaded")
    os.unlink(sm.file.path)  # the web host's copy is gone: workers must read the database
    n = 12
    config = fopdt_config(n, evaluations=150)
    a = Assessment.objects.create(
        site=people_tx.site_a, name="two hosts", config=config, system_model=sm
    )
    workers = [host("a"), host("b")]
    try:
        for w in workers:
            w.start()
        workflow.start(a)
        a = wait_ended(a, timeout=180)
        logs = [w.log() for w in workers]
    finally:
        for w in workers:
            w.stop()
    assert a.status == Status.DONE, (a.error, logs[0][-2000:], logs[1][-2000:])
    assert ScenarioResult.objects.filter(assessment=a, status="ok").count() == n
    ran = [scenarios_run(log) for log in logs]
    assert sum(ran) >= n and min(ran) > 0, ran  # both hosts ran scenarios
    for name in ("a", "b"):
        assert (TMP / f"host-{name}" / "cache" / "uploads" / f"{sm.sha256}.fmu").is_file()
