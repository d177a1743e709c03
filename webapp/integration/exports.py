"""A site's loops with their latest results, as the semantic writers take them
(``assessment.semantic.brick.write`` and ``haystack.write``): the status of the league, eta of
the latest finished assessment and its suggestion."""

from __future__ import annotations

from assessment.semantic import brick, haystack
from webapp.assessments.models import Status
from webapp.loops import league
from webapp.loops.models import Loop

#: format -> (writer, content type, file extension)
FORMATS = {
    "brick": (brick.write, "text/turtle; charset=utf-8", "ttl"),
    "haystack": (haystack.write, "application/json", "json"),
}


def _suggestion(summary: dict) -> dict | None:
    s = (summary or {}).get("suggestion") or {}
    if s.get("kp") is None:
        return None
    return {k: s.get(k) for k in ("kp", "ti", "td")} | {"recommended": bool(s.get("recommended"))}


def _points(loop: Loop) -> dict:
    points = {
        role: {"name": p.get("name", ""), "unit": p.get("unit", "")}
        for role in ("y", "u", "r")
        if (p := (loop.points or {}).get(role)) and p.get("name")
    }
    for d in (loop.points or {}).get("disturbances") or []:
        if d.get("variable"):
            points[f"d:{d['variable']}"] = {"name": d["name"], "unit": d.get("unit", "")}
    return points


def latest(loop: Loop):
    """The loop's latest finished assessment, or None."""
    runs = [r.assessment for r in loop.runs.all() if r.assessment.status == Status.DONE]
    return max(runs, key=lambda a: a.finished_at) if runs else None


def result_of(row: league.Row) -> dict:
    """The latest results of a league row's loop: status, eta, the assessment, the suggestion."""
    done = latest(row.loop)
    return {
        "status": row["status"],
        "eta_mean": row["eta_mean"],
        "eta_worst": row["eta_worst"],
        "assessment": done.pk if done else None,
        "assessed_at": row["assessed_at"],
        "suggestion": _suggestion(done.summary) if done else None,
    }


def loop_dict(row: league.Row) -> dict:
    loop = row.loop
    semantic = loop.semantic or {}
    kind = next((semantic[s].get("kind") for s in ("brick", "haystack") if s in semantic), "")
    return {
        "id": loop.pk,
        "name": loop.name,
        "kind": kind,
        "system_type": loop.system_type,
        "points": _points(loop),
        "brick": semantic.get("brick"),
        "haystack": semantic.get("haystack"),
        "result": result_of(row),
    }


def export(site, fmt: str) -> str:
    """The site's loops and their latest results in ``fmt`` (brick, haystack)."""
    writer = FORMATS[fmt][0]
    return writer([loop_dict(row) for row in league.league(site)])
