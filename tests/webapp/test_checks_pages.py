"""The checks of the tested controller, the suggestion and the cluster choice on the results
page, and those of the tested controller and the suggestion in plain words in the facility
manager's report."""

from __future__ import annotations

import copy

from django.test import Client

from tests.webapp.harness import computed_fopdt, make_done_assessment


def pages(a, user):
    c = Client()
    c.force_login(user)
    detail = c.get(f"/assessments/{a.pk}/").content.decode()
    report = c.get(f"/assessments/{a.pk}/report/").content.decode()
    return detail, report


def test_both_pages_show_the_sets_side_by_side(people):
    a = make_done_assessment(people.site_a, people.engineer)
    summary = computed_fopdt(2)["summary"]
    held = summary["holdout"]
    detail, report = pages(a, people.viewer)
    assert 'id="checks"' in detail
    for name in ("tested controller", "robust suggestion", "cluster choice (paper)"):
        assert name in detail
    assert f"{held['n_pass']} of {held['n']}" in detail
    assert summary["suggestion"]["statement"] in detail
    # the facility manager reads the two sets that matter, in words
    assert 'id="plain-checks"' in report and 'id="checks"' not in report
    assert "<th>as it is now</th><th>suggested setting</th>" in report
    assert "cluster" not in report and "GM · PM · Ms" not in report
    assert f"<td>{held['n_pass']} of {held['n']}</td>" in report


def test_a_suggestion_that_fails_the_holdout_is_no_recommendation(people):
    a = make_done_assessment(people.site_a, people.engineer)
    summary = copy.deepcopy(a.summary)
    summary["suggestion"].update(
        recommended=False,
        status="fails_holdout",
        statement="The suggestion fails 1 of 50 holdout points (listed): it is not a recommendation.",
    )
    summary["holdout"]["failures"] = [
        {
            "parameters": {"d.value": 1.25},
            "kind": "setpoint",
            "reason": "overshoot 12.0 % above 10 %",
        }
    ]
    a.summary = summary
    a.save()
    detail, report = pages(a, people.viewer)
    assert "Keep the tested controller: best PID found, not a recommendation" in detail
    assert "d (K) = 1.25: overshoot 12.0 % above 10 %" in detail
    assert "we do not recommend a change" in report
    assert "Set the controller to" not in report
