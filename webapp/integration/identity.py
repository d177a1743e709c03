"""A loop's identity in every result Loopcheck gives out (the API, CSV, JSON, webhook bodies,
the Brick and Haystack exports): its id, its Brick entity URI and Haystack id, and per role
(y, u, r, "d:" + a disturbance's FMU input) the BMS name of the point with its Brick URI and
Haystack id, so a BMS maps a result back without a lookup table of its own."""

from __future__ import annotations

from webapp.loops.models import Loop, LoopAssessment

BASE_ROLES = ("y", "u", "r")


def _semantic_points(loop: Loop, source: str) -> dict:
    return ((loop.semantic or {}).get(source) or {}).get("points") or {}


def of_loop(loop: Loop) -> dict:
    """{"id", "name", "brick_uri", "haystack_id", "points": {role: {"name", "brick",
    "haystack"}}} (null where a model did not name it)."""
    brick, haystack = _semantic_points(loop, "brick"), _semantic_points(loop, "haystack")
    points = {}
    for role in BASE_ROLES:
        name = ((loop.points or {}).get(role) or {}).get("name") or ""
        if name or role in brick or role in haystack:
            points[role] = {"name": name}
    for d in (loop.points or {}).get("disturbances") or []:
        if d.get("variable"):
            points[f"d:{d['variable']}"] = {"name": d.get("name", "")}
    for role in set(brick) | set(haystack):
        entry = points.setdefault(role, {"name": (brick.get(role) or haystack[role])["name"]})
        entry.update(
            brick=(brick.get(role) or {}).get("id"), haystack=(haystack.get(role) or {}).get("id")
        )
    for entry in points.values():
        entry.setdefault("brick", None)
        entry.setdefault("haystack", None)
    return {
        "id": loop.pk,
        "name": loop.name,
        "brick_uri": loop.brick_uri or None,
        "haystack_id": loop.haystack_id or None,
        "points": dict(sorted(points.items())),
    }


def of_assessment(assessment) -> dict | None:
    """The identity of the loop an assessment belongs to, or None."""
    run = LoopAssessment.objects.select_related("loop").filter(assessment_id=assessment.pk).first()
    return of_loop(run.loop) if run is not None else None


def columns(identity: dict | None) -> dict:
    """The identity as flat CSV columns: loop, loop_brick_uri, loop_haystack_id and per role
    point_<role>_brick and point_<role>_haystack."""
    if identity is None:
        return {}
    out = {
        "loop": identity["id"],
        "loop_brick_uri": identity["brick_uri"],
        "loop_haystack_id": identity["haystack_id"],
    }
    for role, point in identity["points"].items():
        out[f"point_{role}_brick"] = point["brick"]
        out[f"point_{role}_haystack"] = point["haystack"]
    return out
