"""The protocols' pages: the criteria of a loop or an assessment (edited in a form), a protocol
(its document, the draft's remarks, result and measured step test, accept, amend, the PDF,
the check of a PDF). The rules live in ``content``, ``criteria_form`` and ``sealing``; these
views only call them. Viewers read and download; engineers edit and accept."""

from __future__ import annotations

from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.core.exceptions import PermissionDenied
from django.http import HttpResponse
from django.shortcuts import get_object_or_404, redirect, render
from django.views.decorators.clickjacking import xframe_options_sameorigin
from django.views.decorators.http import require_GET, require_http_methods, require_POST

from webapp.assessments.models import Assessment
from webapp.loops.models import Loop
from webapp.measured.models import Trend
from webapp.protocols import content, criteria_form, sealing
from webapp.protocols.api import MAX_PDF_BYTES
from webapp.protocols.models import CriteriaSet, Protocol, Result
from webapp.sites import access


def protocol_for(user, pk: int, *, edit: bool = False) -> Protocol:
    """A protocol of the user's sites (404 outside them; 403 for a viewer where an engineer
    is needed)."""
    p = get_object_or_404(
        access.visible(Protocol.objects.select_related("assessment", "loop", "site"), user), pk=pk
    )
    if edit and not access.can_edit(user, p.site_id):
        raise PermissionDenied("viewers read and download protocols; engineers accept them")
    return p


def _owner(request, kind: str, pk: int, *, edit: bool):
    model = {"loop": Loop, "assessment": Assessment}.get(kind)
    if model is None:
        raise PermissionDenied("criteria belong to a loop or an assessment")
    owner = get_object_or_404(access.visible(model.objects.all(), request.user), pk=pk)
    if edit and not access.can_edit(request.user, owner.site_id):
        raise PermissionDenied("viewers can read but not change criteria")
    return owner


def _config_of(kind: str, owner) -> dict:
    """The config the criteria judge: an assessment's, or a loop's latest run's."""
    if kind == "assessment":
        return owner.resolved_config or {}
    run = owner.runs.select_related("assessment").first()
    if run is not None and run.assessment.resolved_config:
        return run.assessment.resolved_config
    return {"system": {"type": owner.system_type} if owner.system_type else {}}


@login_required
@require_http_methods(["GET", "POST"])
def criteria_edit(request, kind: str, pk: int):
    owner = _owner(request, kind, pk, edit=request.method == "POST")
    config = _config_of(kind, owner)
    stored = CriteriaSet.objects.filter(**{kind: owner}).first()
    raw = stored.acceptance if stored else (config.get("acceptance") or {})
    current, _ = content.complete(raw, config)
    errors = []
    if request.method == "POST":
        edited = criteria_form.from_post(request.POST, current)
        complete, issues = content.complete(edited, config)
        if issues:
            errors = [f"{i.pointer}: {i.message}" for i in issues]
            current = edited
        else:
            CriteriaSet.objects.update_or_create(
                **{kind: owner},
                defaults={"site": owner.site, "acceptance": complete, "updated_by": request.user},
            )
            messages.success(request, "Criteria saved.")
            return redirect("protocol-criteria", kind=kind, pk=pk)
    return render(
        request,
        "protocols/criteria.html",
        {
            "kind": kind,
            "owner": owner,
            "rows": criteria_form.rows(current),
            "acceptance": current,
            "errors": errors,
            "choices": criteria_form.choices(),
            "engineer": access.can_edit(request.user, owner.site_id),
            "protocols": Protocol.objects.filter(**{kind: owner}) if kind == "loop" else [],
        },
        status=400 if errors else 200,
    )


@login_required
@require_POST
def protocol_new(request):
    a = get_object_or_404(
        access.visible(Assessment.objects.all(), request.user), pk=request.POST.get("assessment")
    )
    if not access.can_edit(request.user, a.site_id):
        raise PermissionDenied("engineers make protocols")
    try:
        p = sealing.new_draft(a, user=request.user)
    except sealing.ProtocolError as exc:
        messages.error(request, str(exc))
        return redirect("assessment", pk=a.pk)
    return redirect("protocol", pk=p.pk)


@login_required
@require_GET
def protocol_detail(request, pk: int):
    return _page(request, protocol_for(request.user, pk))


def _page(request, p: Protocol, status: int = 200):
    engineer = access.can_edit(request.user, p.site_id)
    versions = Protocol.objects.filter(number=p.number).order_by("version")
    return render(
        request,
        "protocols/detail.html",
        {
            "p": p,
            "engineer": engineer,
            "versions": versions,
            "results": Result.choices,
            "trends": Trend.objects.filter(site=p.site).order_by("-created_at")[:50],
            "amended": Protocol.objects.filter(previous=p).first(),
            "seal": sealing.seal_of(p),
            "verified": request.session.pop(f"verified-{p.pk}", None),
        },
        status=status,
    )


@login_required
@require_GET
@xframe_options_sameorigin
def protocol_document(request, pk: int):
    """The document itself, as the PDF has it (shown in the protocol page's frame)."""
    return HttpResponse(sealing.html_of(protocol_for(request.user, pk)))


@login_required
@require_GET
def protocol_pdf(request, pk: int):
    p = protocol_for(request.user, pk)
    response = HttpResponse(sealing.pdf_of(p), content_type="application/pdf")
    state = "" if p.signed else "-draft"
    response["Content-Disposition"] = (
        f'attachment; filename="protocol-{p.number}-v{p.version}{state}.pdf"'
    )
    return response


def _refused(request, p: Protocol, exc: sealing.ProtocolError):
    """A request the protocol cannot take: 409 for a signed one, else 400, with the page."""
    messages.error(request, str(exc))
    p.refresh_from_db()
    return _page(request, p, status=409 if exc.signed else 400)


@login_required
@require_POST
def protocol_edit(request, pk: int):
    p = protocol_for(request.user, pk, edit=True)
    trend, measured = None, None
    if request.POST.get("trend"):
        trend = get_object_or_404(Trend.objects.filter(site=p.site), pk=request.POST["trend"])
        measured = {k: request.POST.get(k, "") for k in ("r", "y", "u", "window", "min_size")}
    try:
        sealing.edit(
            p,
            remarks=request.POST.get("remarks"),
            result=request.POST.get("result"),
            trend=trend,
            measured=measured,
        )
    except (sealing.ProtocolError, ValueError) as exc:
        if not isinstance(exc, sealing.ProtocolError):
            exc = sealing.ProtocolError(str(exc))
        return _refused(request, p, exc)
    messages.success(request, "Draft saved.")
    return redirect("protocol", pk=p.pk)


@login_required
@require_POST
def protocol_accept(request, pk: int):
    p = protocol_for(request.user, pk, edit=True)
    try:
        p = sealing.accept(
            p,
            user=request.user,
            remarks=request.POST.get("remarks"),
            result=request.POST.get("result"),
        )
    except sealing.ProtocolError as exc:
        return _refused(request, p, exc)
    messages.success(request, f"Protocol {p.number} version {p.version} accepted and signed.")
    return redirect("protocol", pk=p.pk)


@login_required
@require_POST
def protocol_amend(request, pk: int):
    p = protocol_for(request.user, pk, edit=True)
    try:
        new = sealing.amend(p, user=request.user)
    except sealing.ProtocolError as exc:
        return _refused(request, p, exc)
    messages.success(request, f"Version {new.version} drafted: it amends version {p.version}.")
    return redirect("protocol", pk=new.pk)


@login_required
@require_POST
def protocol_verify(request, pk: int):
    """A PDF checked against the protocol's hash; the answer is shown on the page."""
    p = protocol_for(request.user, pk)
    upload = request.FILES.get("file")
    if upload is None or upload.size > MAX_PDF_BYTES:
        messages.error(request, f"file: choose the PDF to check (at most {MAX_PDF_BYTES >> 20} MB)")
        return redirect("protocol", pk=p.pk)
    request.session[f"verified-{p.pk}"] = sealing.verify(p, upload.read())
    return redirect("protocol", pk=p.pk)
