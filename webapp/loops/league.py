"""The league: every loop of a site ranked, with the rule of its status stated once here.

A loop's row holds its latest trend's health figures, its latest finished assessment's eta
(mean and worst) and the verified improvement of that assessment's suggestion. The CSV and
JSON downloads and the page show the same columns (``COLUMNS``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import timedelta

from django.db.models import Prefetch
from django.utils import timezone

from webapp.assessments import wording
from webapp.assessments.models import Status
from webapp.loops.models import Loop, LoopAssessment, LoopTrend

#: Evidence older than this makes a loop stale (days).
STALE_DAYS = 30
#: A loop needs attention when any of these holds (shares are 0..1).
MAX_OUTSIDE_BAND = 0.25
MAX_SATURATED = 0.25
MIN_ETA = 0.5

RULE = (
    f"A loop needs attention when its latest trend oscillates (Hägglund loads cover at least "
    f"half the time), stays outside its error band more than {MAX_OUTSIDE_BAND:.0%} of the "
    f"time, sits at an output limit more than {MAX_SATURATED:.0%} of the time, misses 90 % of "
    f"most of its setpoint steps within the hold, or its latest assessment's mean eta is below "
    f"{MIN_ETA:g}. It is stale when its newest trend or assessment is older than {STALE_DAYS} "
    f"days, not assessable when it has neither, and fine otherwise. Loops are ranked by "
    f"status, then by a score: twice the oscillation index (an oscillation wears the actuator "
    f"and the plant) plus the share outside the band, the share saturated, the share of slow "
    f"steps and 1 - mean eta."
)

STATUS_ORDER = {"needs attention": 0, "stale": 1, "fine": 2, "not assessable": 3}

#: (key, heading) of the league's columns: the page, the CSV and the JSON.
COLUMNS = (
    ("rank", "rank"),
    ("id", "id"),
    ("name", "loop"),
    ("equipment", "equipment"),
    ("tags", "tags"),
    ("status", "status"),
    ("reasons", "why"),
    ("score", "score"),
    ("eta_mean", "eta mean"),
    ("eta_worst", "eta worst"),
    ("improvement", "verified improvement"),
    ("mean_abs_error", "mean |e|"),
    ("outside_band", "outside band"),
    ("oscillation_index", "oscillation index"),
    ("reversals_per_hour", "reversals / h"),
    ("travel_per_hour", "travel %/h"),
    ("saturated", "saturated"),
    ("rise_time", "rise time s"),
    ("trend_stop", "latest trend until"),
    ("assessed_at", "assessed"),
    ("brick_uri", "Brick entity"),
    ("haystack_id", "Haystack id"),
    ("point_ids", "point ids (role=id)"),
)

HEADINGS = dict(COLUMNS)

#: The figures whose course over time a sparkline shows: the health figures over the loop's
#: trends (in the order of their data), eta and the improvement over its finished runs.
HEALTH_FIGURES = (
    "mean_abs_error",
    "outside_band",
    "oscillation_index",
    "reversals_per_hour",
    "travel_per_hour",
    "saturated",
    "rise_time",
)
RUN_FIGURES = ("eta_mean", "eta_worst", "improvement")


@dataclass
class Row:
    """A loop's row: its values (``COLUMNS``) and each figure's values over time (``HISTORY``)."""

    loop: Loop
    values: dict
    history: dict[str, list[float]]

    def __getitem__(self, key):
        return self.values[key]


def _finite(value) -> float | None:
    return float(value) if isinstance(value, int | float) and math.isfinite(value) else None


def assessment_figures(assessment) -> dict:
    """eta mean and worst and the verified mean improvement of a finished assessment."""
    summary = assessment.summary or {}
    eta = summary.get("eta") or {}
    verification = summary.get("verification") or {}
    return {
        "eta_mean": _finite(eta.get("mean")),
        "eta_worst": _finite(eta.get("min")),
        "improvement": _finite(verification.get("mean_improvement")),
    }


def reasons_of(health: dict | None, eta_mean: float | None, band: float) -> list[str]:
    """Why a loop needs attention, in plain words (empty: it does not)."""
    out = []
    if health:
        if health.get("oscillating"):
            out.append(f"oscillates (loads {health['oscillation_index']:.0%} of the time)")
        if (health.get("outside_band") or 0) > MAX_OUTSIDE_BAND:
            out.append(
                f"outside ±{band:g} of its setpoint {health['outside_band']:.0%} of the time"
            )
        if (health.get("saturated") or 0) > MAX_SATURATED:
            out.append(f"at an output limit {health['saturated']:.0%} of the time")
        n, slow = health.get("n_steps") or 0, health.get("unreached") or 0
        if n and slow * 2 > n:
            out.append(f"slow: {slow} of {n} setpoint steps missed 90 % within the hold")
    if eta_mean is not None and eta_mean < MIN_ETA:
        out.append(f"reaches {eta_mean:.0%} of the best achievable control (eta)")
    return out


def _score(health: dict | None, eta_mean: float | None) -> float:
    h = health or {}
    n = h.get("n_steps") or 0
    slow = (h.get("unreached") or 0) / n if n else 0.0
    osc = h.get("oscillation_index")
    parts = [None if osc is None else 2.0 * osc, h.get("outside_band"), h.get("saturated"), slow]
    total = sum(float(p) for p in parts if p is not None)
    return total + (1.0 - eta_mean if eta_mean is not None else 0.0)


def status_of(health, assessed, newest, now) -> str:
    if health is None and assessed is None:
        return "not assessable"
    if newest is not None and now - newest > timedelta(days=STALE_DAYS):
        return "stale"
    return ""


def _with_history(qs):
    """The loops with their trends and runs, oldest first (as ``row_of`` reads them)."""
    return qs.prefetch_related(
        Prefetch("trends", queryset=LoopTrend.objects.order_by("created_at")),
        Prefetch(
            "runs",
            queryset=LoopAssessment.objects.select_related("assessment").order_by("created_at"),
        ),
    )


def loops_of(site, *, equipment: str = "", tag: str = ""):
    qs = _with_history(Loop.objects.filter(site=site))
    if equipment:
        qs = qs.filter(equipment__icontains=equipment)
    loops = list(qs)
    if tag:
        loops = [lp for lp in loops if tag in lp.tags]
    return loops


def point_ids(loop: Loop) -> list[str]:
    """The ids the building's models give the loop's points, as "role=id" (Brick URIs, then
    Haystack ids)."""
    out = []
    for source in ("brick", "haystack"):
        points = ((loop.semantic or {}).get(source) or {}).get("points") or {}
        out += [f"{role}={p['id']}" for role, p in sorted(points.items())]
    return out


def row_of(loop: Loop, now) -> Row:
    trends = [t for t in loop.trends.all() if t.health]
    latest = trends[-1] if trends else None
    health = latest.health if latest else None
    done = [r.assessment for r in loop.runs.all() if r.assessment.status == Status.DONE]
    assessed = done[-1] if done else None
    figures = (
        assessment_figures(assessed)
        if assessed
        else dict.fromkeys(("eta_mean", "eta_worst", "improvement"))
    )
    stamps = [s for s in (latest and latest.stop, assessed and assessed.finished_at) if s]
    newest = max(stamps) if stamps else None
    status = status_of(health, assessed, newest, now)
    reasons = reasons_of(health, figures["eta_mean"], loop.band) if not status else []
    status = status or ("needs attention" if reasons else "fine")
    h = health or {}
    values = {
        "id": loop.pk,
        "name": loop.name,
        "equipment": loop.equipment,
        "tags": list(loop.tags),
        "status": status,
        "reasons": reasons,
        "score": round(_score(health, figures["eta_mean"]), 4),
        **figures,
        **{k: h.get(k) for k in HEALTH_FIGURES},
        "trend_stop": latest.stop.isoformat() if latest and latest.stop else None,
        "assessed_at": assessed.finished_at.isoformat()
        if assessed and assessed.finished_at
        else None,
        "brick_uri": loop.brick_uri or None,
        "haystack_id": loop.haystack_id or None,
        "point_ids": point_ids(loop),
    }
    return Row(loop, values, history_of(trends, done))


def loop_row(loop: Loop, now) -> Row:
    """One loop's row as the league gives it (for the loop's page)."""
    return row_of(_with_history(Loop.objects.filter(pk=loop.pk)).get(), now)


def league(site, *, equipment: str = "", tag: str = "", now=None) -> list[Row]:
    """Every loop of ``site`` (filtered by equipment text and tag), ranked."""
    now = now or timezone.now()
    rows = [row_of(lp, now) for lp in loops_of(site, equipment=equipment, tag=tag)]
    rows.sort(key=lambda r: (STATUS_ORDER[r["status"]], -r["score"], r["name"]))
    for k, row in enumerate(rows, start=1):
        row.values["rank"] = k
    return rows


#: The last values a sparkline shows at most.
HISTORY = 20


def history_of(trends: list[LoopTrend], done: list) -> dict[str, list[float]]:
    """Each figure's finite values over time: the health figures of ``trends`` (those with
    figures) by the start of their data, eta and the improvement of the finished assessments
    ``done`` in the order they ran; the last ``HISTORY`` of each."""
    by_time = sorted(trends, key=lambda t: (t.start or t.created_at, t.created_at))
    out = {
        key: [v for t in by_time if (v := _finite((t.health or {}).get(key))) is not None]
        for key in HEALTH_FIGURES
    }
    runs = [assessment_figures(a) for a in done]
    for key in RUN_FIGURES:
        out[key] = [v for f in runs if (v := f[key]) is not None]
    return {key: values[-HISTORY:] for key, values in out.items()}


def sparkline(values: list[float], *, width: int = 80, height: int = 18) -> str:
    """The points of an SVG polyline of ``values``, oldest left, the largest value on top
    (empty with fewer than two)."""
    if len(values) < 2:
        return ""
    lo, hi = min(values), max(values)
    span = (hi - lo) or 1.0
    dx = width / (len(values) - 1)
    return " ".join(
        f"{k * dx:.1f},{height - 1 - (v - lo) / span * (height - 2):.1f}"
        for k, v in enumerate(values)
    )


#: How the page shows each figure column: (key, "num" with digits, or "pct").
SHOWN = (
    ("eta_mean", 2),
    ("eta_worst", 2),
    ("improvement", "pct"),
    ("mean_abs_error", 3),
    ("outside_band", "pct"),
    ("oscillation_index", 2),
    ("reversals_per_hour", 3),
    ("saturated", "pct"),
    ("rise_time", 3),
)


def shown(value, how) -> str:
    """A figure as the pages show it: with ``how`` digits, or "pct" as a percentage."""
    if value is None:
        return ""
    return wording.percent(value) if how == "pct" else wording.num(value, how)


def cells(row: Row) -> list[dict]:
    """The figure columns of a row as the page shows them (formatted once, not per filter):
    {"key", "text", "spark" (the points of its sparkline, empty without two values), "n"}."""
    return [
        {
            "key": key,
            "label": HEADINGS[key],
            "text": shown(row.values[key], how),
            "spark": sparkline(row.history.get(key, [])),
            "n": len(row.history.get(key, [])),
        }
        for key, how in SHOWN
    ]


def table(rows: list[Row]) -> list[dict]:
    """The rows as the downloads carry them: the columns of ``COLUMNS``, tags and reasons joined
    for the CSV by the caller."""
    return [{key: row.values[key] for key, _ in COLUMNS} for row in rows]


def portfolio(rows: list[Row], *, worst: int = 5) -> dict:
    """The facility manager's summary in plain words: how many need attention, what fixing the
    worst would bring (the verified improvements of their latest assessments)."""
    n = len(rows)
    bad = [r for r in rows if r["status"] == "needs attention"]
    counts = {s: sum(1 for r in rows if r["status"] == s) for s in STATUS_ORDER}
    head = bad[:worst]
    verified = [r["improvement"] for r in head if r["improvement"] is not None]
    sentences = [f"{len(bad)} of {n} loops need attention."]
    if head:
        names = ", ".join(r["name"] for r in head)
        if verified:
            cut = sum(verified) / len(verified)
            sentences.append(
                f"Fixing the worst {len(head)} ({names}) would cut their control error by about "
                f"{cut:.0%}, as verified in simulation for {len(verified)} of them."
            )
        else:
            sentences.append(
                f"The worst {len(head)} are {names}; none has a verified suggestion yet: an "
                f"assessment of each would tell what fixing them brings."
            )
    if counts["stale"]:
        sentences.append(
            f"{counts['stale']} loops have no trend or assessment of the last {STALE_DAYS} days."
        )
    if counts["not assessable"]:
        sentences.append(f"{counts['not assessable']} loops have no data yet.")
    return {"sentences": sentences, "counts": counts, "worst": head, "n": n}
