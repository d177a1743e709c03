"""The columns of the scenario table: one spec for the command line's scenarios.csv, the web
app's download and its page table, and the API's table (``/kpis/``, ``?format=csv``).

One row per scenario, in this order: ``index``, ``status`` (ok, infeasible, failed),
``feasible``, the scenario parameters, ``eta`` (empty where it does not count), ``worst_case``,
``tested_<kpi>`` for each KPI, ``optimal_kp``, ``optimal_ti``, ``optimal_td`` (the optimal
reference PID), ``optimal_<kpi>`` for each KPI, where the suggestion was verified
``suggested_<index kpi>`` and ``improvement`` (1 - suggested / tested, as the results page
shows them), and ``reason`` (why the scenario does not count; empty when it does). The KPIs are those of ``kpi.ALL_NAMES`` the results hold, in that
order, then any others by name. The rows are built from scenario results as results.json holds
them (see ``assessment.contract``), so every writer gives the same table for the same results.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from assessment.advice import kpi, outcome

#: The optimal reference PID's gains, as the columns ``optimal_kp``, ``optimal_ti``, ``optimal_td``.
GAINS = ("kp", "ti", "td")


def tested_key(name: str) -> str:
    """The column of a KPI (or other figure) of the tested controller."""
    return f"tested_{name}"


def optimal_key(name: str) -> str:
    """The column of a gain or KPI of the optimal reference PID."""
    return f"optimal_{name}"


@dataclass(frozen=True)
class Column:
    """key: the column's name in CSV and JSON; value: (scenario result, its outcome) -> the
    cell's value (None for an empty cell)."""

    key: str
    value: Callable[[Mapping[str, Any], outcome.Outcome], Any]


def _kpis(s: Mapping[str, Any], part: str) -> Mapping[str, Any]:
    return (s.get(part) or {}).get("kpis") or {}


def kpi_names(results: Iterable[Mapping[str, Any]]) -> list[str]:
    """The KPI names the results hold (tested or optimal), in ``kpi.ALL_NAMES`` order, then any
    others by name."""
    seen: set[str] = set()
    for s in results:
        seen.update(_kpis(s, "tested"))
        seen.update(_kpis(s, "reference"))
    ordered = [k for k in kpi.ALL_NAMES if k in seen]
    return ordered + sorted(seen - set(ordered))


def scenario_columns(
    parameter_names: Sequence[str],
    kpi_names: Sequence[str],
    worst_cases: Iterable[int] = (),
    verification: Mapping[str, Any] | None = None,
) -> list[Column]:
    """The columns of the table in order (see the module's docstring); ``verification`` is the
    summary's (its per-scenario figures of the suggestion)."""
    worst = set(worst_cases)
    checked = {v.get("index"): v for v in (verification or {}).get("scenarios") or []}
    out = [
        Column("index", lambda s, o: s["index"]),
        Column("status", lambda s, o: o.status),
        Column("feasible", lambda s, o: o.feasible),
    ]
    out += [
        Column(p, lambda s, o, p=p: (s.get("parameters") or {}).get(p)) for p in parameter_names
    ]
    out.append(Column("eta", lambda s, o: s.get("eta") if o.counted else None))
    out.append(Column("worst_case", lambda s, o: s["index"] in worst))
    out += [Column(tested_key(k), lambda s, o, k=k: _kpis(s, "tested").get(k)) for k in kpi_names]
    out += [
        Column(optimal_key(g), lambda s, o, g=g: (s.get("reference") or {}).get(g)) for g in GAINS
    ]
    out += [
        Column(optimal_key(k), lambda s, o, k=k: _kpis(s, "reference").get(k)) for k in kpi_names
    ]
    if checked:
        index = (verification or {}).get("kpi") or "itae"
        out += [
            Column(
                f"suggested_{index}", lambda s, o: checked.get(s["index"], {}).get("kpi_suggested")
            ),
            Column("improvement", lambda s, o: checked.get(s["index"], {}).get("improvement")),
        ]
    out.append(Column("reason", lambda s, o: o.reason))
    return out


def scenario_table(
    parameter_names: Sequence[str],
    results: Sequence[Mapping[str, Any]],
    summary: Mapping[str, Any] | None = None,
) -> tuple[list[str], list[list]]:
    """(header, rows) of the scenario table of ``results``, one row per scenario in the order
    given; ``summary`` (the run's) names the worst cases and holds the verification."""
    summary = summary or {}
    cols = scenario_columns(
        parameter_names,
        kpi_names(results),
        summary.get("worst_cases") or (),
        summary.get("verification"),
    )
    rows = []
    for s in results:
        o = outcome.of(s)
        rows.append([c.value(s, o) for c in cols])
    return [c.key for c in cols], rows


def csv_text(header: Sequence[Any], rows: Iterable[Iterable[Any]]) -> str:
    """CSV text, lines ending in LF; None and NaN become empty cells, floats keep full
    precision. A text that a spreadsheet would run as a formula (=, +, -, @ first; names and
    messages come from configs) is written with a leading apostrophe."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([_cell(v) for v in header])
    for row in rows:
        writer.writerow([_cell(v) for v in row])
    return buffer.getvalue()


def _cell(value: Any) -> str:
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


#: The runs of a scenario's time series as results.json names them, and their column prefixes.
SERIES_RUNS = (("tested", "tested"), ("reference", "optimal"), ("suggested", "suggested"))


def series_columns(runs: Mapping[str, Mapping[str, Any] | None]) -> tuple[list[str], list]:
    """The columns of a scenario's time series, for timeseries/scenario_NNN.csv and the web
    and API downloads: (header, one sequence per column).

    ``runs``: "tested", "reference" and "suggested" trajectories ({t, y, r, u, z: {name:
    values}, outputs: {name: values}}), any may be None or missing ("suggested" is the
    recommended set's run, kept by the summary). Columns: ``time`` and ``r`` and the
    disturbances ``z.<name>`` of the tested run (the optimal one where there is no tested run;
    the same in all), ``tested_y``, ``tested_u``, ``optimal_y``, ``optimal_u``, ``suggested_y``,
    ``suggested_u`` of the runs there are, then each run's further outputs as
    ``tested.<name>``, ``optimal.<name>``, ``suggested.<name>``. No run: no columns.
    """
    present = [(prefix, runs[run]) for run, prefix in SERIES_RUNS if runs.get(run)]
    if not present:
        return [], []
    base = present[0][1]
    z_names = sorted(base.get("z") or {})
    header = ["time", "r"]
    cols = [base["t"], base["r"]]
    for prefix, traj in present:
        header += [f"{prefix}_y", f"{prefix}_u"]
        cols += [traj["y"], traj["u"]]
    header += [f"z.{n}" for n in z_names]
    cols += [base["z"][n] for n in z_names]
    for prefix, traj in present:
        names = sorted(traj.get("outputs") or {})
        header += [f"{prefix}.{n}" for n in names]
        cols += [traj["outputs"][n] for n in names]
    return header, cols
