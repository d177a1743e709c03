"""A loop's history as one list: its trends, assessments, calibrations of its trends, model
versions of its system model and recorded parameter changes, newest first."""

from __future__ import annotations

from webapp.assessments.models import SystemModel
from webapp.loops.models import Loop
from webapp.measured.models import Calibration


def _versions(loop: Loop):
    if loop.system_model_id is None:
        return SystemModel.objects.none()
    root = loop.system_model
    while root.parent_id is not None:
        root = root.parent
    return SystemModel.objects.filter(site=loop.site, parent=root)


def history(loop: Loop) -> list[dict]:
    """{"when", "kind", "title", "url" (a name and pk for ``url``), "detail"} per event."""
    items = []
    for t in loop.trends.all():
        h = t.health or {}
        detail = (
            t.error["message"]
            if t.error
            else f"mean |e| {h.get('mean_abs_error', 0):.3g}, oscillation index "
            f"{h.get('oscillation_index', 0):.2f}, saturated {h.get('saturated') or 0:.0%}"
        )
        items.append(
            {"when": t.created_at, "kind": "trend", "title": t.name, "url": None, "detail": detail}
        )
    for run in loop.runs.select_related("assessment"):
        a = run.assessment
        eta = ((a.summary or {}).get("eta") or {}).get("mean")
        detail = f"{run.get_trigger_display()}; {a.get_status_display()}"
        if eta is not None:
            detail += f", eta mean {eta:.2f}"
        items.append(
            {
                "when": run.created_at,
                "kind": "assessment",
                "title": a.name,
                "url": ("assessment", a.pk),
                "detail": detail,
            }
        )
    trend_ids = [t.trend_id for t in loop.trends.all() if t.trend_id]
    for c in Calibration.objects.filter(trend_id__in=trend_ids):
        items.append(
            {
                "when": c.created_at,
                "kind": "calibration",
                "title": c.name,
                "url": ("measured-calibration", c.pk),
                "detail": c.get_status_display(),
            }
        )
    for m in _versions(loop):
        items.append(
            {
                "when": m.created_at,
                "kind": "model version",
                "title": f"{m.name} (version {m.version})",
                "url": ("system-model", m.pk),
                "detail": "",
            }
        )
    for ch in loop.changes.all():
        a, b = ch.before, ch.after
        items.append(
            {
                "when": ch.applied_at,
                "kind": "applied",
                "title": ch.source,
                "url": None,
                "detail": f"Kp {a.get('kp')} → {b.get('kp')}, Ti {a.get('ti')} → "
                f"{b.get('ti')}, Td {a.get('td')} → {b.get('td')}",
            }
        )
    items.sort(key=lambda i: i["when"], reverse=True)
    return items
