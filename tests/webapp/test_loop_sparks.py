"""A sparkline of every figure on the league and on a loop's page: the health figures over the
loop's trends in the order of their data (not of their upload), eta and the improvement over
its finished assessments; the largest value on top."""

from __future__ import annotations

import re
from datetime import timedelta

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile
from django.utils import timezone

from assessment.measured import loop_synthetic
from tests.webapp.test_loops import POINTS, client_for, make_loop
from webapp.assessments.models import Assessment, Status
from webapp.loops import league, watching
from webapp.loops.models import LoopAssessment


def _attach(loop, user, tmp_path, kind: str, days_ago: int, seed: int):
    start = timezone.now().replace(second=0, microsecond=0) - timedelta(days=days_ago)
    path = loop_synthetic.write_csv(
        tmp_path / f"{kind}-{days_ago}.csv",
        loop_synthetic.simulate(kind, days=0.5, seed=seed),
        points=POINTS,
        start=start,
    )
    row = watching.attach_upload(loop, SimpleUploadedFile(path.name, path.read_bytes()), user)
    return watching.take_figures(row.pk)  # the worker's task


@pytest.fixture
def loop(people, tmp_path):
    """Three trends, uploaded out of the order of their data (oscillating in the middle), and
    two finished assessments, the second with the higher eta."""
    lp = make_loop(people.site_a, people.engineer)
    _attach(lp, people.engineer, tmp_path, "fine", days_ago=3, seed=1)
    _attach(lp, people.engineer, tmp_path, "fine", days_ago=9, seed=2)  # the oldest data
    _attach(lp, people.engineer, tmp_path, "oscillating", days_ago=6, seed=3)
    for k, eta in enumerate((0.4, 0.8)):
        # what the league reads of a finished run: its summary's eta and verified improvement
        summary = {"eta": {"mean": eta, "min": eta / 2}, "verification": {"mean_improvement": 0.3}}
        done = Assessment.objects.create(
            site=people.site_a,
            name=f"run {k}",
            config={},
            status=Status.DONE,
            summary=summary,
            finished_at=timezone.now(),
        )
        LoopAssessment.objects.create(loop=lp, assessment=done)
    return lp


def _sparks(page: str, scope: str) -> dict[str, tuple[int, list[tuple[float, float]]]]:
    """figure -> (n, points) of the sparklines inside the element whose tag opens ``scope``."""
    part = page[page.index(scope) :]
    part = part[: part.index("</tr>")] if scope.startswith("<tr") else part
    out = {}
    for key, n, points in re.findall(
        r'<svg class="spark"[^>]*data-figure="([a-z_]+)" data-n="(\d+)"[^>]*>'
        r'<polyline[^>]*points="([^"]*)"',
        part,
    ):
        xy = [tuple(float(v) for v in p.split(",")) for p in points.split()]
        out.setdefault(key, (int(n), xy))
    return out


def _check(sparks) -> None:
    shown = {key for key, _ in league.SHOWN}
    with_two = {"mean_abs_error", "outside_band", "oscillation_index", "reversals_per_hour"}
    assert with_two | {"saturated", "eta_mean", "eta_worst"} <= set(sparks) <= shown
    n, xy = sparks["oscillation_index"]
    assert n == 3 and [x for x, _ in xy] == sorted(x for x, _ in xy)
    ys = [y for _, y in xy]
    assert ys[1] == min(ys) and ys[1] < ys[0] and ys[1] < ys[2]  # the middle one is on top
    n, xy = sparks["eta_mean"]
    assert n == 2 and xy[1][1] < xy[0][1]  # eta rose: the second is higher


def test_the_league_draws_every_figure_over_time(people, loop):
    page = client_for(people.viewer).get(f"/loops/?site={people.site_a.pk}").content.decode()
    _check(_sparks(page, f'<tr data-loop="{loop.pk}">'))
    assert "mean |e| over its trends" not in page  # one sparkline per figure instead


def test_the_loop_page_draws_every_figure_over_time(people, loop):
    page = client_for(people.viewer).get(f"/loops/{loop.pk}/").content.decode()
    _check(_sparks(page, 'id="loop-figures"'))


def test_a_figure_with_one_value_has_no_sparkline():
    values = {key: [] for key in (*league.HEALTH_FIGURES, *league.RUN_FIGURES)}
    row = league.Row(loop=None, values=dict.fromkeys(league.HEADINGS), history=values)
    assert all(c["spark"] == "" for c in league.cells(row))
    assert league.sparkline([1.0]) == "" and league.sparkline([1.0, 1.0]).count(",") == 2
