"""What an engineer does to an assessment from its page: start, resume, cancel, clone, re-run
with the suggested PID, delete. Each action is one small function; the rules are in workflow
and rerun."""

from __future__ import annotations

from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.db.models import ProtectedError
from django.http import Http404
from django.shortcuts import redirect
from django.urls import reverse
from django.views.decorators.http import require_POST

from webapp.assessments import rerun, workflow
from webapp.assessments.views.lookups import editable_assessment


def _start(request, a, *, resume: bool = False):
    try:
        workflow.start(a, resume=resume)
    except workflow.WorkflowError as exc:
        messages.error(request, str(exc))
    else:
        messages.success(request, f"{a.name} was started.")
    return redirect("assessment", pk=a.pk)


def _resume(request, a):
    return _start(request, a, resume=True)


def _cancel(request, a):
    if workflow.cancel(a):
        messages.success(request, f"{a.name} was cancelled.")
    return redirect("assessment", pk=a.pk)


def _clone(request, a):
    copy_ = workflow.clone(a, user=request.user)
    messages.success(request, f"Cloned as draft '{copy_.name}': change what you need and run it.")
    return redirect("assessment-edit", pk=copy_.pk)


def _rerun_suggested(request, a):
    try:
        copy_ = rerun.start_with_suggestion(a, user=request.user)
    except workflow.WorkflowError as exc:
        messages.error(request, str(exc))
        return redirect("assessment", pk=a.pk)
    if copy_ is None:
        messages.error(request, "There is no suggestion this controller can take.")
        return redirect("assessment", pk=a.pk)
    messages.success(request, f"'{copy_.name}' runs with the suggested PID.")
    return redirect(f"{reverse('compare')}?a={a.pk}&b={copy_.pk}")


def _delete(request, a):
    if a.is_active:
        messages.error(request, "Cancel the assessment before deleting it.")
        return redirect("assessment", pk=a.pk)
    try:
        a.delete()
    except ProtectedError:  # acceptance protocols keep their evidence
        messages.error(request, "An acceptance protocol judges this assessment: it is kept.")
        return redirect("assessment", pk=a.pk)
    messages.success(request, "The assessment was deleted.")
    return redirect("dashboard")


ACTIONS = {
    "start": _start,
    "resume": _resume,
    "cancel": _cancel,
    "clone": _clone,
    "rerun-suggested": _rerun_suggested,
    "delete": _delete,
}


@login_required
@require_POST
def assessment_action(request, pk: int, action: str):
    a = editable_assessment(request, pk)
    act = ACTIONS.get(action)
    if act is None:
        raise Http404("unknown action")
    return act(request, a)
