""" "Applied": the engineer records that a loop's parameters were changed in the BMS, and the
loop's page shows its health figures and assessments before and after that change."""

from __future__ import annotations

from django.utils import timezone
from django.utils.dateparse import parse_datetime

from webapp.assessments.models import Assessment, Status
from webapp.assessments.rerun import suggested_controller
from webapp.loops import records
from webapp.loops.models import Loop, ParameterChange
from webapp.loops.records import RecordError

FIGURES = (
    ("mean_abs_error", "mean |e|"),
    ("outside_band", "share outside the band"),
    ("oscillation_index", "oscillation index"),
    ("reversals_per_hour", "reversals per hour"),
    ("saturated", "share saturated"),
    ("rise_time", "rise time (s)"),
)


def _when(raw: dict, errors: dict):
    text = str(raw.get("applied_at") or "").strip()
    if not text:
        return timezone.now()
    moment = parse_datetime(text)
    if moment is None:
        errors["applied_at"] = f"must be a date and time (ISO 8601), got {text!r}"
        return None
    return moment if moment.tzinfo else timezone.make_aware(moment)


def record(loop: Loop, raw: dict, user) -> ParameterChange:
    """Record a change of ``loop``'s parameters: raw {"kp", "ti", "td"} (what is not given
    stays), or {"assessment": id} to take that assessment's suggestion; "applied_at" (ISO
    8601, default now), "source" and "note". RecordError names the field."""
    errors: dict[str, str] = {}
    assessment = None
    fields = dict(records.flat(loop))
    if raw.get("assessment"):
        try:
            assessment = Assessment.objects.get(
                site=loop.site, pk=int(raw["assessment"]), status=Status.DONE
            )
        except (ValueError, Assessment.DoesNotExist):
            raise RecordError({"assessment": "no finished assessment of this site"}) from None
        suggested = suggested_controller(assessment)
        if suggested is None or suggested.get("type") != "pid":
            raise RecordError({"assessment": "that assessment has no suggested PID"})
        fields.update(kp=suggested["kp"], ti=suggested.get("ti") or "", td=suggested.get("td"))
    for key in ("kp", "ti", "td"):
        if key in raw and str(raw[key]).strip() != "":
            fields[key] = raw[key]
    applied_at = _when(raw, errors)
    try:
        after = records.clean(fields, loop.site, instance=loop)["controller"]
    except RecordError as exc:
        errors.update({k: v for k, v in exc.errors.items() if k in ("kp", "ti", "td")})
    if errors:
        raise RecordError(errors)
    source = str(raw.get("source") or "").strip()
    if not source:
        source = f"suggestion of assessment {assessment.pk}" if assessment else "entered by hand"
    change = ParameterChange.objects.create(
        loop=loop,
        before=dict(loop.controller),
        after=after,
        source=source[:200],
        assessment=assessment,
        note=str(raw.get("note") or ""),
        applied_at=applied_at,
        recorded_by=user,
    )
    loop.controller = after
    loop.save(update_fields=["controller"])
    return change


def before_after(loop: Loop, change: ParameterChange) -> dict:
    """The latest trend and finished assessment before ``change`` and the first after it,
    with the rows of figures side by side (None where there is none yet)."""
    trends = [t for t in loop.trends.all() if t.health and t.start and t.stop]
    before = [t for t in trends if t.stop <= change.applied_at]
    after = [t for t in trends if t.start >= change.applied_at]
    t0 = max(before, key=lambda t: t.stop) if before else None
    t1 = min(after, key=lambda t: t.start) if after else None
    runs = [r for r in loop.runs.all() if r.assessment.status == Status.DONE]
    a0 = [r for r in runs if r.created_at <= change.created_at]
    a1 = [r for r in runs if r.created_at > change.created_at]
    r0 = max(a0, key=lambda r: r.created_at).assessment if a0 else None
    r1 = min(a1, key=lambda r: r.created_at).assessment if a1 else None
    rows = [
        {
            "label": label,
            "before": (t0.health or {}).get(key) if t0 else None,
            "after": (t1.health or {}).get(key) if t1 else None,
        }
        for key, label in FIGURES
    ]
    for key, label in (("mean", "eta mean"), ("min", "eta worst")):
        rows.append(
            {
                "label": label,
                "before": ((r0.summary or {}).get("eta") or {}).get(key) if r0 else None,
                "after": ((r1.summary or {}).get("eta") or {}).get(key) if r1 else None,
            }
        )
    return {
        "change": change,
        "trend_before": t0,
        "trend_after": t1,
        "run_before": r0,
        "run_after": r1,
        "rows": rows,
    }
