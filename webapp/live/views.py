"""The pages of a live session: its state, step and trajectory so far, updating, and the
engineer's resume and restart."""

from __future__ import annotations

from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.http import Http404, JsonResponse
from django.shortcuts import get_object_or_404, redirect, render
from django.views.decorators.http import require_GET, require_POST

from webapp.assessments.views.lookups import editable_assessment, visible_assessment
from webapp.live import flow, launch
from webapp.live.api import trajectory_body
from webapp.live.models import LiveSession
from webapp.sites import access


def _live_session(request, pk: int, index: int):
    a = visible_assessment(request, pk)
    return a, get_object_or_404(LiveSession, assessment=a, index=index)


@login_required
@require_GET
def live_session(request, pk: int, index: int):
    """One live session: state, current step and the trajectory so far, updating."""
    a, s = _live_session(request, pk, index)
    can_edit = access.can_edit(request.user, a.site_id)
    api = request.build_absolute_uri(f"/api/live/{s.pk}/")
    controller = (a.resolved_config or a.config).get("controller")
    bacnet = controller if flow.is_bacnet({"controller": controller}) else None
    return render(
        request,
        "live/session.html",
        {
            "a": a,
            "s": s,
            "status": flow.status_of(s),
            "can_edit": can_edit,
            "token": s.token if can_edit else None,
            "api": api,
            "bacnet": bacnet,
            "y_name": ((a.resolved_config or a.config).get("system") or {}).get("y", "y")
            if isinstance((a.resolved_config or a.config).get("system"), dict)
            else "y",
        },
    )


@login_required
@require_GET
def live_session_json(request, pk: int, index: int):
    """State and the rows after ?since= of a live session, for the page's polling."""
    _, s = _live_session(request, pk, index)
    since = request.GET.get("since", "0")
    body = trajectory_body(s, int(since) if since.isdigit() else 0)
    body["status"] = flow.status_of(s)
    return JsonResponse(body)


@login_required
@require_POST
def live_session_action(request, pk: int, index: int, action: str):
    """Resume (continue where it stopped) or restart (from step 0) an ended session."""
    a = editable_assessment(request, pk)
    s = get_object_or_404(LiveSession, assessment=a, index=index)
    if action not in ("resume", "restart"):
        raise Http404("unknown action")
    try:
        launch.restart(s, resume=action == "resume")
    except flow.LiveFlowError as exc:
        messages.error(request, str(exc))
    else:
        messages.success(request, f"Session of scenario {index} queued again ({action}).")
    return redirect("live-session", pk=a.pk, index=index)
