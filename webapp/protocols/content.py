"""What a protocol says, built from the records: the criteria it judges by, the verdicts on the
assessment's stored runs and on the measured step test, the evidence figures, and the SHA-256
of each piece of evidence.

The criteria of an assessment are its loop's (``CriteriaSet`` of the loop), else its own, else
the config's ``/acceptance``, else the template of its system type
(``assessment.acceptance.templates``); ``complete`` checks an edited set against the config
it judges (the schema and ``assessment.acceptance.criteria.expand``) and fills it in.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from typing import Any

from assessment.acceptance import verdicts
from assessment.acceptance.criteria import expand
from assessment.config.loading import validation_issues
from assessment.errors import ConfigIssue
from assessment.measured.steps import step_runs
from assessment.report import svg
from webapp.assessments import results, timeseries
from webapp.assessments.models import Assessment, ScenarioResult
from webapp.measured import steps as measured_steps
from webapp.measured.trendfile import mapped_series, user_unit
from webapp.protocols.models import CriteriaSet, Protocol

#: Evidence figures at most: scenarios (failed ones first) and measured steps.
MAX_SCENARIO_FIGURES = 12
MAX_STEP_FIGURES = 4


def canonical_sha256(value: Any) -> str:
    """SHA-256 of a JSON value written with sorted keys and no spaces."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def loop_of(assessment: Assessment):
    run = getattr(assessment, "loop_run", None)
    return run.loop if run is not None else None


def criteria_set_of(assessment: Assessment) -> CriteriaSet | None:
    """The stored criteria that judge the assessment: its loop's, else its own."""
    loop = loop_of(assessment)
    if loop is not None:
        found = CriteriaSet.objects.filter(loop=loop).first()
        if found is not None:
            return found
    return CriteriaSet.objects.filter(assessment=assessment).first()


def criteria_for(assessment: Assessment) -> dict:
    """The complete ``/acceptance`` that judges the assessment (see the module docstring)."""
    stored = criteria_set_of(assessment)
    config = assessment.resolved_config or {}
    raw = stored.acceptance if stored else config.get("acceptance") or {}
    acceptance, issues = complete(raw, config)
    if issues:  # a stored set that no longer fits the config: its template's instead
        acceptance, _ = complete({"template": raw.get("template")}, config)
    return acceptance


def complete(raw: Mapping[str, Any], config: Mapping[str, Any]) -> tuple[dict, list[ConfigIssue]]:
    """(the complete criteria, their problems at /acceptance pointers) of ``raw`` (as a
    config's ``/acceptance`` states it) for the complete ``config`` it will judge."""
    data = {**json.loads(json.dumps(config)), "acceptance": json.loads(json.dumps(dict(raw)))}
    issues = [i for i in validation_issues(data) if i.pointer.startswith("/acceptance")]
    if issues:
        return dict(raw), issues
    # The schema's defaults of /acceptance (template, criteria) are null: expand fills them.
    data["acceptance"].setdefault("template", None)
    data["acceptance"].setdefault("criteria", None)
    issues = expand(data)
    return data["acceptance"], issues


def measured_part(protocol: Protocol, acceptance: Mapping, y_unit: str) -> tuple[dict | None, list]:
    """The measured step test ({"trend", "sha256", "loop", "judged"}) and its step runs, or
    (None, []) without a trend."""
    trend = protocol.trend
    if trend is None:
        return None, []
    loop = measured_steps.loop_of(trend, protocol.measured or {})
    series = mapped_series(trend)
    runs = step_runs(
        series,
        r=loop["r"],
        y=loop["y"],
        u=loop["u"],
        window=loop["window"],
        min_size=loop["min_size"],
        unit=user_unit(trend, loop["y"]),
    )[: measured_steps.MAX_STEPS]
    judged = verdicts.judge_steps(acceptance, runs, y_unit=y_unit)
    return {"trend": trend.name, "sha256": trend.sha256, "loop": loop, "judged": judged}, runs


def build(protocol: Protocol) -> tuple[dict, list[tuple[str, str]], dict]:
    """(content, figures, evidence) of a protocol as the records now stand."""
    a = protocol.assessment
    summary = a.summary or {}
    units = summary.get("units") or {}
    acceptance = protocol.acceptance or criteria_for(a)
    judged = results.acceptance_of(a, acceptance, summary=summary)
    measured, runs = measured_part(protocol, acceptance, units.get("y", ""))
    loop = protocol.loop
    config = a.resolved_config or {}
    content = {
        "title": f"Acceptance protocol: {loop.name if loop else a.name}",
        "protocol": {
            "number": protocol.number,
            "version": protocol.version,
            "amends": None
            if protocol.previous is None
            else {
                "version": protocol.previous.version,
                "content_sha256": protocol.previous.content_sha256,
            },
        },
        "loop": None
        if loop is None
        else {"name": loop.name, "equipment": loop.equipment, "site": protocol.site.name},
        "system": _system(a, config),
        "assessment": {
            "id": a.pk,
            "name": a.name,
            "code_version": a.version,
            "seed": a.seed,
            "n_scenarios": a.n_scenarios,
            "finished_at": a.finished_at.isoformat() if a.finished_at else None,
        },
        "controller": {k: (config.get("controller") or {}).get(k) for k in ("kp", "ti", "td")},
        "suggestion": {
            k: (summary.get("suggestion") or {}).get(k) for k in ("kp", "ti", "td", "recommended")
        },
        "units": units,
        "acceptance": judged,
        "measured": measured,
        "remarks": protocol.remarks,
        "result": protocol.result,
    }
    figures = scenario_figures(a, judged, units) + step_figures(measured, runs, units)
    return content, figures, evidence_of(a, protocol)


def _system(a: Assessment, config: Mapping[str, Any]) -> dict:
    system = config.get("system") or {}
    model = a.system_model
    calibration = None
    if model is not None and model.parent_id:
        calibration = f"model version {model.version} of {model.parent.name}"
    return {
        "label": system.get("type") or (model.name if model else system.get("model")),
        "fmu_sha256": a.fmu_sha256,
        "model_version": system.get("model_version")
        or (model.version_info() if model is not None else None),
        "calibration": calibration,
    }


def evidence_of(a: Assessment, protocol: Protocol) -> dict[str, str]:
    """SHA-256 of the config, the results (results.json as the download gives it), the stored
    time series (each scenario's in order) and the trend file."""
    series = hashlib.sha256()
    rows = ScenarioResult.objects.filter(assessment=a).order_by("index").only("timeseries")
    for row in rows.iterator(chunk_size=16):
        series.update(hashlib.sha256(bytes(row.timeseries or b"")).digest())
    out = {
        "config": canonical_sha256(a.resolved_config),
        "results": canonical_sha256(results.results_dict(a)),
        "time series": series.hexdigest(),
    }
    if protocol.trend is not None:
        out["trend"] = protocol.trend.sha256
    return out


def scenario_figures(a: Assessment, judged: Mapping | None, units: Mapping) -> list:
    """Step responses of the scenarios (those failing first), from the stored previews."""
    if not judged:
        return []
    status = {s["index"]: s["status"] for s in judged["tested"]["scenarios"]}
    order = sorted(
        (i for i, s in status.items() if s != verdicts.NOT_APPLICABLE),
        key=lambda i: (status[i] != verdicts.FAIL, i),
    )[:MAX_SCENARIO_FIGURES]
    rows = {r.index: r for r in ScenarioResult.objects.filter(assessment=a, index__in=order)}
    y_unit = units.get("y", "")
    out = []
    for i in order:
        runs = timeseries.unpack_preview(rows[i].preview)
        if "tested" not in runs:
            continue
        t0 = runs["tested"]["t"][0]
        lines = [
            svg.Line("setpoint", _minus(runs["tested"]["t"], t0), runs["tested"]["r"], "setpoint")
        ]
        for which in ("tested", "suggested"):
            if which in runs:
                lines.append(svg.Line(which, _minus(runs[which]["t"], t0), runs[which]["y"], which))
        title = f"Scenario {i}: tested {status[i].replace('_', ' ')}"
        picture = svg.line_chart(
            lines,
            title=title,
            x_label="time after the step (min)",
            y_label=f"y ({y_unit})" if y_unit else "y",
            x_scale=60.0,
        )
        out.append((title, picture))
    return out


def _minus(values, t0: float) -> list[float]:
    return [float("nan") if v is None else v - t0 for v in values]


def step_figures(measured: Mapping | None, runs: list, units: Mapping) -> list:
    """The measured steps' responses (the first ones with a window)."""
    if not measured:
        return []
    unit = next((r.get("unit") for r in runs if r.get("unit")), units.get("y", ""))
    out = []
    for step in [r for r in runs if r.get("run") is not None][:MAX_STEP_FIGURES]:
        run = step["run"]
        keep = slice(None, None, max(1, run.tau.size // 400))
        lines = [
            svg.Line("setpoint", run.tau[keep], run.r[keep], "setpoint"),
            svg.Line("measured", run.tau[keep], run.y[keep], "measured"),
        ]
        title = f"Measured step at {step['time']}"
        out.append(
            (
                title,
                svg.line_chart(
                    lines,
                    title=title,
                    x_label="time after the step (min)",
                    y_label=f"y ({unit})" if unit else "y",
                    x_scale=60.0,
                ),
            )
        )
    return out
