"""The loops' pages: the league of a site (with its CSV, JSON and the portfolio report), a
loop's page with its history, the loop form, the point-list import, a trend attached, a change
of parameters recorded, a run started. The rules live in records, watching, league, applied
and schedule; these views only call them."""

from __future__ import annotations

import csv
import io

from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.http import HttpResponse, JsonResponse
from django.shortcuts import redirect, render
from django.utils import timezone
from django.views.decorators.http import require_GET, require_POST

from assessment.errors import LoopcheckError
from models.registry import list_system_types
from webapp.assessments.models import Assessment, SystemModel
from webapp.assessments.uploads import UploadError
from webapp.assessments.workflow import WorkflowError
from webapp.loops import applied, league, records, schedule, watching
from webapp.loops.access import loop_for, site_for
from webapp.loops.history import history
from webapp.loops.models import Action, Trigger
from webapp.measured.models import Trend
from webapp.sites import access


def _rows(request):
    site = site_for(request.user, request.GET.get("site"))
    equipment = request.GET.get("equipment", "").strip()
    tag = request.GET.get("tag", "").strip()
    return site, league.league(site, equipment=equipment, tag=tag), equipment, tag


@login_required
@require_GET
def league_page(request):
    if not request.GET.get("site"):
        own = list(access.sites_of(request.user))
        if len(own) != 1:  # none or several: which site's loops is the person's choice
            return render(request, "loops/choose.html", {"sites": own})
    site, rows, equipment, tag = _rows(request)
    tags = sorted({t for tags in site.loops.values_list("tags", flat=True) for t in tags})
    for row in rows:
        row.cells = league.cells(row)
    return render(
        request,
        "loops/league.html",
        {
            "site": site,
            "rows": rows,
            "rule": league.RULE,
            "portfolio": league.portfolio(rows),
            "equipment": equipment,
            "tag": tag,
            "tags": tags,
            "sites": access.sites_of(request.user),
            "engineer": access.can_edit(request.user, site),
            "query": request.GET.urlencode(),
        },
    )


@login_required
@require_GET
def league_csv(request):
    site, rows, *_ = _rows(request)
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow([key for key, _ in league.COLUMNS])
    for row in league.table(rows):
        writer.writerow(
            [
                "; ".join(v) if isinstance(v, list) else ("" if v is None else v)
                for v in row.values()
            ]
        )
    response = HttpResponse(out.getvalue(), content_type="text/csv; charset=utf-8")
    response["Content-Disposition"] = f'attachment; filename="loops-site-{site.pk}.csv"'
    return response


@login_required
@require_GET
def league_json(request):
    site, rows, *_ = _rows(request)
    return JsonResponse(
        {
            "site": site.pk,
            "rule": league.RULE,
            "columns": [k for k, _ in league.COLUMNS],
            "loops": league.table(rows),
        }
    )


@login_required
@require_GET
def portfolio(request):
    site, rows, equipment, tag = _rows(request)
    return render(
        request,
        "loops/report.html",
        {"site": site, "rows": rows, "portfolio": league.portfolio(rows), "rule": league.RULE},
    )


def _form_context(site, values, errors) -> dict:
    return {
        "site": site,
        "values": values,
        "errors": errors,
        "system_types": list_system_types(),
        "system_models": SystemModel.objects.filter(site=site),
        "actions": Action.choices,
    }


@login_required
def loop_new(request):
    site = site_for(request.user, request.POST.get("site") or request.GET.get("site"), edit=True)
    values, errors = {"controller": "pid", "u_min": 0, "u_max": 100, "band": 0.5}, {}
    if request.method == "POST":
        values = request.POST.dict()
        try:
            loop = records.create(values, site, request.user)
        except records.RecordError as exc:
            errors = exc.errors
        else:
            messages.success(request, f"Loop {loop.name} was created.")
            return redirect("loop", pk=loop.pk)
    return render(request, "loops/form.html", _form_context(site, values, errors))


@login_required
def loop_edit(request, pk: int):
    loop = loop_for(request.user, pk, edit=True)
    values, errors = records.flat(loop), {}
    if request.method == "POST":
        values = {**values, **request.POST.dict()}
        values["on_new_trend"] = "on_new_trend" in request.POST
        values["on_change"] = "on_change" in request.POST
        try:
            records.update(loop, values)
        except records.RecordError as exc:
            errors = exc.errors
        else:
            loop.on_new_trend, loop.on_change = values["on_new_trend"], values["on_change"]
            loop.save(update_fields=["on_new_trend", "on_change"])
            for row in loop.trends.all():
                watching.refigure(row)
            messages.success(request, "The loop was saved; its trends' figures are taken again.")
            return redirect("loop", pk=loop.pk)
    context = _form_context(loop.site, values, errors)
    context["loop"] = loop
    return render(request, "loops/form.html", context)


@login_required
def loop_import(request):
    site = site_for(request.user, request.POST.get("site") or request.GET.get("site"), edit=True)
    created, failed = [], []
    if request.method == "POST":
        upload = request.FILES.get("file")
        text = request.POST.get("text", "")
        if upload is not None:
            raw = upload.read(2 * 1024 * 1024 + 1)
            if len(raw) > 2 * 1024 * 1024:
                failed = [{"line": 0, "name": "", "errors": {"file": "larger than 2 MB"}}]
                raw = b""
            try:
                text = raw.decode("utf-8-sig")
            except UnicodeDecodeError:
                failed = [{"line": 0, "name": "", "errors": {"file": "is not UTF-8 text"}}]
                text = ""
        if text and not failed:
            created, failed = records.import_point_list(text, site, request.user)
    return render(
        request,
        "loops/import.html",
        {
            "site": site,
            "created": created,
            "failed": failed,
            "columns": records.POINT_LIST_COLUMNS,
            "posted": request.method == "POST",
        },
    )


@login_required
@require_GET
def loop_detail(request, pk: int):
    loop = loop_for(request.user, pk)
    changes = [applied.before_after(loop, c) for c in loop.changes.all()]
    runs = list(loop.runs.select_related("assessment"))
    trends = list(loop.trends.all())
    return render(
        request,
        "loops/detail.html",
        {
            "loop": loop,
            "vendor": records.vendor(loop.controller),
            "flat": records.flat(loop),
            "history": history(loop),
            "changes": changes,
            "latest": next((t for t in trends if t.health), None),
            "trends": trends,
            "pending": any(t.state == "pending" for t in trends),
            "figures": league.cells(league.loop_row(loop, timezone.now())),
            "runs": runs,
            "due": schedule.due(loop, timezone.now()),
            "trigger_labels": dict(Trigger.choices),
            "site_trends": Trend.objects.filter(site=loop.site)[:100],
            "unlinked": Assessment.objects.filter(site=loop.site, loop_run__isnull=True)[:100],
            "engineer": access.can_edit(request.user, loop.site_id),
        },
    )


@login_required
@require_POST
def loop_trend(request, pk: int):
    loop = loop_for(request.user, pk, edit=True)
    try:
        if request.FILES.get("file"):
            row = watching.attach_upload(
                loop, request.FILES["file"], request.user, name=request.POST.get("name", "")
            )
        elif request.POST.get("trend"):
            try:
                trend = Trend.objects.get(site=loop.site, pk=int(request.POST["trend"]))
            except (ValueError, Trend.DoesNotExist):
                raise UploadError("no such trend at this site", code="trend_missing") from None
            row = watching.attach_trend(loop, trend, request.user)
        else:
            raise UploadError("choose a trend file or a stored trend", code="trend_missing")
    except UploadError as exc:
        messages.error(request, f"The trend was not attached: {exc.message}")
    else:
        messages.success(request, f"{row.name} was attached; a worker takes its health figures.")
    return redirect("loop", pk=loop.pk)


@login_required
@require_POST
def loop_applied(request, pk: int):
    loop = loop_for(request.user, pk, edit=True)
    try:
        change = applied.record(loop, request.POST.dict(), request.user)
    except records.RecordError as exc:
        messages.error(request, f"The change was not recorded: {exc}")
    else:
        messages.success(request, f"Recorded: parameters changed ({change.source}).")
    return redirect("loop", pk=loop.pk)


@login_required
@require_POST
def loop_assess(request, pk: int):
    loop = loop_for(request.user, pk, edit=True)
    try:
        run = schedule.start_run(loop, Trigger.MANUAL, user=request.user)
    except (LoopcheckError, WorkflowError) as exc:
        messages.error(request, f"No run was started: {getattr(exc, 'message', None) or exc}")
        return redirect("loop", pk=loop.pk)
    return redirect("assessment", pk=run.assessment_id)


@login_required
@require_POST
def loop_link(request, pk: int):
    loop = loop_for(request.user, pk, edit=True)
    try:
        run = schedule.link(loop, request.POST.get("assessment"))
    except LoopcheckError as exc:
        messages.error(request, f"Not linked: {exc.message}")
    else:
        messages.success(request, f"{run.assessment.name} belongs to this loop now.")
    return redirect("loop", pk=loop.pk)


@login_required
@require_POST
def loop_delete(request, pk: int):
    loop = loop_for(request.user, pk, edit=True)
    site = loop.site_id
    loop.delete()
    messages.success(request, f"Loop {loop.name} was deleted (its assessments stay).")
    return redirect(f"/loops/?site={site}")
