"""Assessment results out of the database, in the engine's JSON shapes, and as CSV.

``scenario_dict`` gives a ScenarioResult as ``pipeline.run_scenario`` returned it (with the
trajectories in full, downsampled, or left out); ``results_dict`` the whole results.json;
``acceptance_of`` the verdicts of acceptance criteria, judged on the stored time series.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping

from assessment.acceptance import verdicts
from assessment.advice import outcome
from assessment.report import columns
from webapp.assessments import timeseries
from webapp.assessments.models import Assessment, ScenarioResult
from webapp.assessments.sources import public_config

HEAVY_FIELDS = ("timeseries", "preview")


def light_rows(assessment: Assessment):
    """The assessment's scenario rows without their time series (for tables and summaries)."""
    return (
        ScenarioResult.objects.filter(assessment=assessment).defer(*HEAVY_FIELDS).order_by("index")
    )


def scenario_dict(
    row: ScenarioResult, *, trajectories: str = "none", summary: dict | None = None
) -> dict:
    """One scenario result; ``trajectories`` is "none", "preview" or "full"; ``summary``, the
    assessment's, names the gains of the recommended suggestion whose run the row keeps."""
    runs: dict[str, dict] = {}
    if trajectories == "full":
        runs = timeseries.as_lists(timeseries.unpack(row.timeseries))
    elif trajectories == "preview":
        runs = timeseries.unpack_preview(row.preview)
    tested = {"kpis": row.kpi_tested} if row.kpi_tested else None
    reference = {**row.reference, "kpis": row.kpi_reference} if row.reference else None
    if tested is not None and "tested" in runs:
        tested["trajectory"] = runs["tested"]
    if reference is not None and "reference" in runs:
        reference["trajectory"] = runs["reference"]
    suggested = None
    if "suggested" in runs:  # the recommended set's run, kept by the summary
        sug = (summary or {}).get("suggestion") or {}
        gains = {k: sug.get(k) for k in ("kp", "ti", "td")} if sug.get("recommended") else {}
        suggested = {**gains, "trajectory": runs["suggested"]}
    return {
        "index": row.index,
        "parameters": row.parameters,
        "status": row.status,
        "error": row.error,
        "warnings": row.warnings,
        "tested": tested,
        "reference": reference,
        "eta": row.eta,
        "feasible": row.feasible,
        "start_saturated": bool((row.start or {}).get("saturated")),
        "infeasible_reason": row.infeasible_reason or None,
        "start": row.start,
        **({"suggested": suggested} if suggested else {}),
    }


def results_dict(assessment: Assessment, *, trajectories: str = "none") -> dict:
    """The results.json of an assessment (scenarios done so far; summary once summarized)."""
    rows = (
        ScenarioResult.objects.filter(assessment=assessment).order_by("index")
        if trajectories != "none"
        else light_rows(assessment)
    )
    return {
        "config": public_config(assessment),
        "version": assessment.version,
        "fmu_sha256": assessment.fmu_sha256,
        "model_version": assessment.system_model.version_info()
        if assessment.system_model_id
        else None,
        "seed": assessment.seed,
        "parameter_names": assessment.parameter_names,
        "scenarios": [
            outcome.public(scenario_dict(r, trajectories=trajectories, summary=assessment.summary))
            for r in rows
        ],
        "summary": assessment.summary,
    }


def full_scenarios(assessment: Assessment, summary: dict | None = None) -> Iterator[dict]:
    """Each scenario with its time series in full, read from the database one by one."""
    rows = ScenarioResult.objects.filter(assessment=assessment).order_by("index")
    for row in rows.iterator(chunk_size=16):
        yield scenario_dict(row, trajectories="full", summary=summary or assessment.summary)


def acceptance_of(
    assessment: Assessment,
    acceptance: Mapping | None = None,
    *,
    summary: dict | None = None,
) -> dict | None:
    """The verdicts (``assessment.acceptance.verdicts.assess``) of ``acceptance`` (complete;
    default: the config's own) on the stored runs, or None without criteria."""
    config = assessment.resolved_config or {}
    acceptance = acceptance or config.get("acceptance")
    if not acceptance:
        return None
    summary = summary if summary is not None else assessment.summary or {}
    y_unit = (summary.get("units") or {}).get("y", "")
    return verdicts.assess(acceptance, config, full_scenarios(assessment, summary), y_unit=y_unit)


def kpi_names(rows: Iterable[ScenarioResult]) -> list[str]:
    """The KPI keys present in the rows, in the scenario table's order (``assessment.report.columns``)."""
    return columns.kpi_names(
        {"tested": {"kpis": r.kpi_tested}, "reference": {"kpis": r.kpi_reference}} for r in rows
    )


def kpi_table(assessment: Assessment) -> tuple[list[str], list[list]]:
    """The scenario table of ``assessment.report.columns``, as the command line's scenarios.csv has it:
    one row per scenario with its status, parameters, eta where it counts, worst case, tested
    KPIs, optimum, the verified suggestion and the reason it does not count."""
    scenarios = [scenario_dict(r) for r in light_rows(assessment)]
    return columns.scenario_table(assessment.parameter_names, scenarios, assessment.summary)


def to_csv(header: list[str], rows: Iterable[Iterable]) -> str:
    """CSV text as ``assessment.report.columns.csv_text`` writes it (the command line's too)."""
    return columns.csv_text(header, rows)


def timeseries_table(row: ScenarioResult) -> tuple[list[str], list[list]]:
    """The full time series of one scenario, in the columns of ``assessment.report.columns`` (the
    command line's timeseries/scenario_NNN.csv has the same)."""
    header, series = columns.series_columns(timeseries.unpack(row.timeseries))
    if not series:
        return ["time"], []
    n = min(len(c) for c in series)
    return header, [[float(c[i]) for c in series] for i in range(n)]
