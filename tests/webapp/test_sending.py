"""The run's lifecycle and the watchdog send tasks by name: each name is a task of tasks.py,
and each signature carries the arguments its task takes."""

from __future__ import annotations

from webapp.assessments import sending, tasks


def test_each_name_sent_is_the_name_of_a_task():
    assert sending.PLAN == tasks.plan_assessment.name
    assert sending.BATCH == tasks.run_scenarios.name
    assert sending.SUMMARY == tasks.summarize_assessment.name


def test_a_signature_resolves_to_its_task_with_its_arguments():
    cases = [
        (sending.plan(7, "tok"), tasks.plan_assessment, (7, "tok")),
        (sending.batch(7, "tok", (3, 4)), tasks.run_scenarios, (7, "tok", [3, 4])),
        (sending.summary(7, "tok"), tasks.summarize_assessment, (7, "tok")),
    ]
    for signature, task, args in cases:
        assert signature.type.name == task.name  # resolved in the registry, not only named
        assert tuple(signature.args) == args
        assert signature.immutable
