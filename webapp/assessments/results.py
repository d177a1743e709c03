"""Assessment results out of the database, in the engine's JSON shapes, and as CSV.

``scenario_dict`` gives a ScenarioResult as ``pipeline.run_scenario`` returned it (with the
trajectories in full, downsampled, or left out); ``results_dict`` the whole results.json.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable

from assessment import kpi, outcome
from webapp.assessments import timeseries
from webapp.assessments.models import Assessment, ScenarioResult
from webapp.assessments.sources import public_config

HEAVY_FIELDS = ("timeseries", "preview")
KPI_ORDER = kpi.ALL_NAMES


def light_rows(assessment: Assessment):
    """The assessment's scenario rows without their time series (for tables and summaries)."""
    return (
        ScenarioResult.objects.filter(assessment=assessment).defer(*HEAVY_FIELDS).order_by("index")
    )


def scenario_dict(row: ScenarioResult, *, trajectories: str = "none") -> dict:
    """One scenario result; ``trajectories`` is "none", "preview" or "full"."""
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
        "scenarios": [outcome.public(scenario_dict(r, trajectories=trajectories)) for r in rows],
        "summary": assessment.summary,
    }


def kpi_names(rows: Iterable[ScenarioResult]) -> list[str]:
    """The KPI keys present in the rows, in a fixed, readable order."""
    seen: set[str] = set()
    for row in rows:
        seen.update(row.kpi_tested or {})
        seen.update(row.kpi_reference or {})
    ordered = [k for k in KPI_ORDER if k in seen]
    return ordered + sorted(seen - set(ordered))


def kpi_table(assessment: Assessment) -> tuple[list[str], list[list]]:
    """One row per scenario: index, status (ok, infeasible, failed), feasible, parameters, eta
    (empty where it does not count), tested KPIs, optimum, the reason it does not count."""
    rows = list(light_rows(assessment))
    names = kpi_names(rows)
    params = list(assessment.parameter_names)
    header = (
        ["index", "status", "feasible"]
        + params
        + ["eta"]
        + [f"tested_{k}" for k in names]
        + ["optimal_kp", "optimal_ti", "optimal_td"]
        + [f"optimal_{k}" for k in names]
        + ["reason"]
    )
    table = []
    for row in rows:
        ref = row.reference or {}
        o = row.outcome
        table.append(
            [row.index, o.status, o.feasible]
            + [row.parameters.get(p) for p in params]
            + [row.eta if o.counted else None]
            + [(row.kpi_tested or {}).get(k) for k in names]
            + [ref.get("kp"), ref.get("ti"), ref.get("td")]
            + [(row.kpi_reference or {}).get(k) for k in names]
            + [o.reason]
        )
    return header, table


def to_csv(header: list[str], rows: Iterable[Iterable]) -> str:
    """CSV text; None and NaN become empty cells, floats keep full precision. A text that a
    spreadsheet would run as a formula (=, +, -, @ first; names and messages come from
    configs) is written with a leading apostrophe."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([_cell(v) for v in header])
    for row in rows:
        writer.writerow([_cell(v) for v in row])
    return buffer.getvalue()


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if not math.isfinite(value) else repr(value)
    text = str(value)
    if text[:1] in ("=", "+", "-", "@", "\t", "\r") and not _is_number(text):
        return "'" + text
    return text


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def timeseries_table(row: ScenarioResult) -> tuple[list[str], list[list]]:
    """The full time series of one scenario as columns t, then run_series for each run."""
    runs = timeseries.unpack(row.timeseries)
    if not runs:
        return ["t"], []
    base = runs.get("tested") or next(iter(runs.values()))
    header = ["t"]
    columns = [base["t"]]
    for run, traj in runs.items():
        for key in ("y", "r", "u"):
            if key in traj:
                header.append(f"{run}_{key}")
                columns.append(traj[key])
        for group in ("z", "outputs"):
            for name, values in traj.get(group, {}).items():
                header.append(f"{run}_{name}")
                columns.append(values)
    n = min(len(c) for c in columns)
    return header, [[float(c[i]) for c in columns] for i in range(n)]
