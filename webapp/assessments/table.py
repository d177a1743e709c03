"""The results page's scenario table: its columns (readable names with units) and its body.

The body is built here, not in a template: a template loop over ~3000 cells is the slowest part
of the results page. Every value is escaped. Columns marked ``more`` are hidden until the
reader asks for every column, so the table fits its box.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from django.utils.html import escape
from django.utils.safestring import mark_safe

from assessment.advice import outcome
from assessment.report import columns as spec
from assessment.report import labels
from webapp.assessments.wording import num, percent

#: KPI columns shown by default next to the index KPI; the rest are "more".
MAIN_KPIS = ("settling_time", "overshoot", "steady_state_error")


@dataclass(frozen=True)
class Column:
    """label: the header (readable, with unit); key: the name in CSV/JSON (the tooltip), as
    ``assessment.report.columns`` names it;
    cell: row, verification entry -> <td> HTML; more: hidden by default."""

    label: str
    key: str
    cell: Callable
    more: bool = False


def _cell(value, digits: int = 3, *, more: bool = False) -> str:
    sort = "" if value is None else repr(float(value))
    cls = ' class="more"' if more else ""
    return f'<td data-v="{sort}"{cls}>{escape(num(value, digits))}</td>'


def _index_cell(r, v) -> str:
    return f'<td data-v="{r.index}"><a href="#" data-show-scenario="{r.index}">{r.index}</a></td>'


def _status_cell(r, v) -> str:
    o = r.outcome
    reason = f'<div class="reason">{escape(o.reason)}</div>' if o.reason else ""
    notes = "".join(f'<div class="note">{escape(n)}</div>' for n in o.notes)
    return (
        f'<td data-v="{o.order}"><span class="status {o.status}" '
        f'title="{escape(outcome.MEANING[o.status])}">{o.status}</span>{reason}{notes}</td>'
    )


def _eta_cell(r, v) -> str:
    if not r.outcome.counted:
        return f'<td data-v="" class="excluded" title="not counted">{r.outcome.status}</td>'
    eta = "" if r.eta is None else repr(float(r.eta))
    return f'<td data-v="{eta}"><b>{escape(num(r.eta))}</b></td>'


def columns(
    parameter_names: Sequence[str],
    kpi_names: Sequence[str],
    index_kpi: str,
    *,
    verified: bool,
    y_unit: str | None = None,
    units: Mapping[str, str] | None = None,
    kp_unit: str = "%/K",
) -> list[Column]:
    """The table's columns in order: #, status, the scenario parameters, eta, the tested
    KPIs (the index KPI and MAIN_KPIS shown, the others "more"), the optimum, the suggestion."""
    index_label = labels.kpi_label(index_kpi, y_unit)
    out = [Column("#", "index", _index_cell), Column("status", "status", _status_cell)]
    for p in parameter_names:
        out.append(
            Column(
                labels.parameter_label(p, y_unit=y_unit, units=units),
                p,
                lambda r, v, p=p: _cell(r.parameters.get(p), 4),
            )
        )
    out.append(Column("η", "eta", _eta_cell))
    for k in kpi_names:
        more = k != index_kpi and k not in MAIN_KPIS
        out.append(
            Column(
                labels.kpi_label(k, y_unit),
                spec.tested_key(k),
                lambda r, v, k=k, more=more: _cell((r.kpi_tested or {}).get(k), more=more),
                more=more,
            )
        )
    for k in spec.GAINS:
        out.append(
            Column(
                f"optimal {labels.gain_label(k, kp_unit)}",
                spec.optimal_key(k),
                lambda r, v, k=k: _cell((r.reference or {}).get(k)),
            )
        )
    out.append(
        Column(
            f"optimal {index_label}",
            spec.optimal_key(index_kpi),
            lambda r, v: _cell((r.kpi_reference or {}).get(index_kpi)),
        )
    )
    if verified:
        out.append(
            Column(
                f"suggested {index_label}",
                f"suggested_{index_kpi}",
                lambda r, v: _cell(v.get("kpi_suggested")),
            )
        )
        out.append(Column("improvement", "improvement", _improvement_cell))
    return out


def _improvement_cell(r, v) -> str:
    imp = v.get("improvement")
    return f'<td data-v="{"" if imp is None else repr(float(imp))}">{escape(percent(imp))}</td>'


def rows_html(rows, cols: Sequence[Column], worst, verification) -> str:
    """The table's body; a scenario that does not count in eta (infeasible, failed) shows its
    reason and a greyed eta that sorts last."""
    out = []
    for r in rows:
        o = r.outcome
        classes = ("worst" if r.index in worst else "") + ("" if o.counted else f" {o.status}")
        v = verification.get(r.index) or {}
        cells = "".join(c.cell(r, v) for c in cols)
        out.append(f'<tr class="{classes.strip()}" data-index="{r.index}">{cells}</tr>')
    return mark_safe("\n".join(out))  # noqa: S308 - built from escaped parts above
