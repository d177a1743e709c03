"""The self-contained HTML report of an assessment (report.html): what was tested, the result
in brief in the sentences of ``assessment.report.narrative``, worst cases, the suggestion, its
verification, the figures of ``assessment.report.plots`` (plotly.js inlined; opens offline; prints
still pictures of them) and every scenario."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from assessment.advice.analysis import vendor_terms
from assessment.report import labels, narrative
from assessment.report.figure_html import figure_html, plotlyjs
from assessment.report.plots import (
    ETA_SCALE,
    KPI_LABELS,
    _colorscale,
    _e,
    _fmt,
    _number,
    _trajectory,
    _usable,
)
from assessment.report.run_figures import run_eta_specs, run_step_spec, step_scenario

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Helvetica, Arial, sans-serif;
       color: #222; max-width: 1100px; margin: 2em auto; padding: 0 1em; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.1em; }
h2 { font-size: 1.2em; margin-top: 2em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
.muted { color: #666; font-size: 0.9em; }
.lead { font-size: 1.1em; background: #f4f6f8; padding: 0.8em 1em; border-left: 4px solid #2471a3; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.92em; }
th, td { border: 1px solid #d5d8dc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f4f6f8; }
td.l, th.l { text-align: left; }
.figure { margin: 1em 0 2em 0; }
.scroll { overflow-x: auto; }
td.l:first-child { white-space: nowrap; }
.warn { color: #9a5b00; }
.bad { color: #a93226; }
img.print-image { display: none; }
@media print {
  body { margin: 0; max-width: none; font-size: 10.5pt; }
  .figure { break-inside: avoid; page-break-inside: avoid; }
  .print-ready { display: none !important; }
  img.print-image { display: block; width: 100%; height: auto; }
  details > *:not(summary) { display: block; }
}
"""

#: Still pictures of the figures for printing (a WebGL chart prints blank, a live layout is
#: laid out for the screen), made once the page has drawn them.
_PRINT_SCRIPT = """
window.addEventListener("load", function () {
  document.querySelectorAll(".plotly-graph-div").forEach(function (el) {
    var width = 1000, height = Math.round(width * el.clientHeight / Math.max(1, el.clientWidth));
    Plotly.toImage(el, { format: "png", width: width, height: height }).then(function (url) {
      var img = document.createElement("img");
      img.className = "print-image";
      img.alt = "printable picture of the figure above";
      img.src = url;
      el.parentNode.insertBefore(img, el.nextSibling);
      el.classList.add("print-ready");
    });
  });
});
"""


def _percent(value: Any) -> str:
    return narrative.percent(value)


def _table(header: list[str] | None, rows: list[list[str]], *, left: int = 1) -> str:
    """An HTML table (no header row for None); the first ``left`` columns align left.

    Cells are already HTML. Wide tables scroll sideways instead of widening the page.
    """

    def cell(tag: str, i: int, content: str) -> str:
        cls = ' class="l"' if i < left else ""
        return f"<{tag}{cls}>{content}</{tag}>"

    head = ""
    if header is not None:
        head = "<thead><tr>" + "".join(cell("th", i, h) for i, h in enumerate(header))
        head += "</tr></thead>"
    body = "".join(
        "<tr>" + "".join(cell("td", i, c) for i, c in enumerate(row)) + "</tr>" for row in rows
    )
    return f'<div class="scroll"><table>{head}<tbody>{body}</tbody></table></div>'


def _system_text(system: Any) -> str:
    if isinstance(system, str):
        return _e(system)
    if not isinstance(system, dict):
        return "—"
    what = system.get("model") or system.get("fmu") or system.get("type") or "—"
    parts = [f"<b>{_e(what)}</b>"]
    if system.get("y"):
        parts.append(f"process variable y = <code>{_e(system['y'])}</code>")
    if system.get("u"):
        parts.append(f"controller output u → <code>{_e(system['u'])}</code>")
    return ", ".join(parts)


def _controller_text(controller: dict, units: dict) -> str:
    kind = controller.get("type", "—")
    if kind != "pid":
        return f"{_e(kind)} controller"
    ti = controller.get("ti")
    return (
        f"PID, Kp = {_fmt(controller.get('kp'))} {_e(units['kp'])}, "
        f"Ti = {_fmt(ti) + ' s' if ti is not None else 'none (no integral action)'}, "
        f"Td = {_fmt(controller.get('td', 0.0))} s, output {_fmt(controller.get('u_min', 0.0))}"
        f"–{_fmt(controller.get('u_max', 100.0))} {_e(units['u'])}, "
        f"{_e(controller.get('action', 'direct'))} action"
    )


def comparison_cells(row: dict) -> list[str]:
    """One row of the side-by-side checks (``summary.comparison``) as text cells, in the order
    of ``COMPARISON_HEADER``."""
    held = (
        f"{row['holdout_pass']} of {row['holdout_n']}" if row.get("holdout_n") is not None else "—"
    )
    return [
        _e(row.get("set")),
        f"{_fmt(row.get('kp'))} · {_fmt(row.get('ti'))} · {_fmt(row.get('td'))}",
        _fmt(row.get("max_overshoot"), 3),
        _fmt(row.get("max_reversals_per_hour"), 3),
        "yes" if row.get("oscillating") else "no",
        f"{_fmt(row.get('min_gain_margin'), 3)} · {_fmt(row.get('min_phase_margin'), 3)}° · "
        f"{_fmt(row.get('max_ms'), 3)}",
        "yes" if row.get("constraints_met") else "no",
        held,
        _percent(row.get("mean_improvement")),
        _fmt(row.get("worst_eta"), 3),
    ]


#: Column heads of the side-by-side checks.
COMPARISON_HEADER = [
    "parameter set",
    "Kp · Ti · Td",
    "max overshoot %",
    "max reversals / h",
    "oscillates",
    "margins GM · PM · Ms",
    "meets constraints",
    "holdout passed",
    "mean improvement",
    "worst η",
]


def _checks_section(summary: dict, units: dict) -> str:
    """The checks of the tested controller, the suggestion and the cluster choice side by
    side, the suggestion's failing holdout points and the gain-scheduling hint."""
    rows = summary.get("comparison") or []
    if not rows:
        return ""
    out = [
        "<h3>Checks side by side</h3>",
        "<p>Overshoot, reversals and oscillation on the feasible scenarios (the worst of them); "
        "margins on each scenario's identified plant model (the smallest gain and phase margin, "
        "the largest Ms); the holdout re-simulates each set on an independent sample over the "
        "whole envelope, over a longer window.</p>",
        _table(COMPARISON_HEADER, [comparison_cells(r) for r in rows]),
    ]
    held = summary.get("holdout") or {}
    failures = held.get("failures") or []
    if failures:
        out.append(
            f"<details><summary>Holdout points the suggestion fails ({len(failures)})</summary>"
        )
        out.append(
            _table(
                ["operating point", "why"],
                [
                    [_e(narrative.point_words(f["parameters"], units)), _e(f["reason"])]
                    for f in failures
                ],
            )
        )
        out.append("</details>")
    searched = narrative.falsification_words(summary, units)
    if searched:
        out.append(f'<p id="falsification">{_e(searched)}</p>')
    hint = summary.get("scheduling") or {}
    if hint.get("worthwhile"):
        regions = "; ".join(
            f"{_e(hint['parameter'])} {_fmt(r['range'][0])}–{_fmt(r['range'][1])}: Kp "
            f"{_fmt(r['kp'])}, Ti {_fmt(r['ti'])}, Td {_fmt(r['td'])}"
            for r in hint["regions"]
        )
        out.append(
            f"<p>Gain scheduling would pay: per-region sets raise the mean η by "
            f"{_percent(hint['gain'])} (more than {_percent(hint['min_gain'])}): {regions}. "
            "Each region's set meets the constraints on that region's scenarios; the holdout has "
            "not checked it.</p>"
        )
    return "\n".join(out)


def _signal_text(spec: dict) -> str:
    if not isinstance(spec, dict):
        return "—"
    items = []
    for key, value in spec.items():
        if key in ("function", "variable"):
            continue
        if isinstance(value, dict) and "min" in value:
            items.append(f"{_e(key)} {_fmt(value['min'])}…{_fmt(value['max'])}")
        else:
            items.append(f"{_e(key)} {_fmt(value)}")
    head = _e(spec.get("function", "?"))
    if spec.get("variable"):
        head = f"<code>{_e(spec['variable'])}</code>: {head}"
    return f"{head} ({', '.join(items)})" if items else head


def load_report_tools() -> None:
    """Load what :func:`report_html` loads at its first call (plotly's HTML and JSON writers,
    the template, plotly.js: about 0.1 s), so that a caller with an idle core can pay for it
    while it waits."""
    _colorscale(ETA_SCALE)
    figure_html({"data": [{"x": np.zeros(2)}], "layout": {"template": "plotly_white"}})
    plotlyjs()


def _scenario_columns(r: _Report) -> list[str]:
    """The report's columns for a scenario: index, parameters, index KPI, eta, optimum; named
    as the results page names them (``assessment.report.labels``, with units)."""
    kpi = labels.kpi_label(r.index_kpi, r.units["y"])
    return [
        "scenario",
        *(_e(r.titles[n]) for n in r.names),
        _e(f"{kpi} tested"),
        _e(f"optimal {kpi}"),
        "η",
        *(_e(f"optimal {labels.gain_label(g, r.units['kp'])}") for g in ("kp", "ti", "td")),
    ]


def _scenario_cells(s: dict, names: Sequence[str], index_kpi: str) -> list[str]:
    """The cells of :func:`_scenario_columns` for scenario ``s``."""
    tested_kpis = (s.get("tested") or {}).get("kpis") or {}
    ref = s.get("reference") or {}
    params = s.get("parameters") or {}
    return [
        _e(s.get("index")),
        *(_fmt(params.get(n)) for n in names),
        _fmt(tested_kpis.get(index_kpi)),
        _fmt((ref.get("kpis") or {}).get(index_kpi)),
        _fmt(s.get("eta"), 3),
        _fmt(ref.get("kp")),
        _fmt(ref.get("ti")),
        _fmt(ref.get("td")),
    ]


@dataclass(frozen=True)
class _Report:
    """What every section of the report reads, taken from results.json once."""

    results: dict
    config: dict
    summary: dict
    scenarios: list[dict]
    by_index: dict
    names: list[str]
    index_kpi: str
    kpi_label: str
    controller: dict
    units: dict
    titles: dict
    t_step: float | None
    text: dict

    @classmethod
    def of(cls, results: dict) -> _Report:
        config = results.get("config") or {}
        summary = results.get("summary") or {}
        scenarios = list(results.get("scenarios") or [])
        index_kpi = summary.get("kpi") or (config.get("kpi") or {}).get("index", "itae")
        units = labels.run_units(results)
        names = list(results.get("parameter_names") or [])
        return cls(
            results=results,
            config=config,
            summary=summary,
            scenarios=scenarios,
            by_index={s.get("index"): s for s in scenarios},
            names=names,
            index_kpi=index_kpi,
            kpi_label=KPI_LABELS.get(index_kpi, str(index_kpi).upper()),
            controller=config.get("controller") or {},
            units=units,
            titles=labels.parameter_titles(names, units),
            t_step=_number((config.get("simulation") or {}).get("initialization_time")),
            text=narrative.report_text(results),
        )

    @property
    def worst(self) -> list:
        """The worst cases that are among the scenarios, lowest eta first."""
        return [i for i in self.summary.get("worst_cases") or [] if i in self.by_index]


def report_html(results: dict) -> str:
    """A self-contained HTML report of an assessment (plotly.js inlined; opens offline).

    Sections: what was tested, the result in brief (η statistics), the worst cases, the
    suggested parameters (Kp/Ti/Td and vendor terms), the verification, the figures (the first
    worst case's step response, η over the optimal parameters, η over the scenario
    parameters) and every scenario. ``results`` is the dict of results.json; missing parts are
    reported as missing, not as an error.
    """
    r = _Report.of(results)
    parts: list[str] = []
    for section in _SECTIONS:
        parts += section(r)
    title = r.config.get("name") or "Assessment"
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>Controller assessment: {_e(title)}</title>\n"
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<style>{_CSS}</style>\n"
        f'<script type="text/javascript">{plotlyjs()}</script>\n'
        f"<script>{_PRINT_SCRIPT}</script>\n"
        f"</head>\n<body>\n" + "\n".join(parts) + "\n</body>\n</html>\n"
    )


def _heading(r: _Report) -> list[str]:
    results, config = r.results, r.config
    out = [f"<h1>Controller assessment: {_e(config.get('name') or 'Assessment')}</h1>"]
    meta = [f"Loopcheck {_e(results.get('version', ''))}".strip()]
    if results.get("fmu_sha256"):
        meta.append(f"system model sha256 {_e(str(results['fmu_sha256'])[:12])}…")
    if results.get("seed") is not None:
        meta.append(f"seed {_e(results['seed'])}")
    out.append(f'<p class="muted">{" · ".join(meta)}</p>')
    if config.get("description"):
        out.append(f"<p>{_e(config['description'])}</p>")
    out.append(f'<p class="lead" id="verdict">{_e(r.text["verdict"])}</p>')
    return out


def _scenarios_text(r: _Report) -> str:
    """How many scenarios, how drawn, how many ran, failed and are infeasible."""
    summary, scenarios, doe = r.summary, r.scenarios, r.config.get("doe") or {}
    n_total = summary.get("n_scenarios", len(scenarios))
    n_ok = summary.get("n_ok", sum(1 for s in scenarios if s.get("status") == "ok"))
    n_failed = summary.get("n_failed", len(scenarios) - n_ok)
    text = (
        f"{_e(n_total)} ({_e(doe.get('method', 'lhs'))} sampling, seed "
        f"{_e(doe.get('seed', r.results.get('seed', '—')))}); {_e(n_ok)} simulated, "
        f"{_e(n_failed)} failed"
    )
    if summary.get("n_infeasible"):
        text += (
            f", {_e(summary['n_infeasible'])} infeasible (setpoints the plant cannot hold "
            "with its output at the limits: no controller reaches them; left out of η, the "
            "worst cases and the suggestion)"
        )
    return text


def _tested_section(r: _Report) -> list[str]:
    doe = r.config.get("doe") or {}
    simulation = r.config.get("simulation") or {}
    kpi_label = r.kpi_label
    disturbances = "<br>".join(_signal_text(d) for d in doe.get("disturbances") or [])
    rows = [
        ["System", _system_text(r.config.get("system"))],
        ["Controller under test", _controller_text(r.controller, r.units)],
        ["Scenarios", _scenarios_text(r)],
        ["Setpoint", _signal_text(doe.get("setpoint"))],
        ["Disturbances", disturbances or "none"],
        [
            "Simulation",
            f"{_fmt(simulation.get('time'))} s in total, step at {_fmt(r.t_step)} s "
            f"(after the initialization), communication step {_fmt(simulation.get('step'))} s",
        ],
        [
            "Benchmark",
            f"an optimal PID per scenario minimising the {kpi_label}; "
            f"η = {kpi_label}<sub>opt</sub> / {kpi_label}<sub>tested</sub> "
            "(1 = as good as the optimal PID)",
        ],
    ]
    return ["<h2>What was tested</h2>", _table(None, rows, left=2)]


def _brief_section(r: _Report) -> list[str]:
    """The result in brief: the same sentences as the web app's report (assessment.report.narrative)."""
    stats, text = r.summary.get("eta") or {}, r.text
    out = ["<h2>Result in brief</h2>", f'<p id="what">{_e(text["what"])}</p>']
    if text["how_well"]:
        lead = "lead" if _number(stats.get("mean")) is not None else "lead bad"
        out.append(f'<p class="{lead}" id="how-well">{_e(text["how_well"])}</p>')
    else:
        out.append('<p class="lead bad">No scenario was assessed successfully.</p>')
    if text["improvement"]:
        out.append(f'<p id="improvement">{_e(text["improvement"])}</p>')
    out += [f'<p class="warn">{_e(caveat)}</p>' for caveat in text["caveats"]]
    out.append(
        _table(
            ["η", "mean", "median", "min", "max"],
            [["value", *(_fmt(stats.get(k), 3) for k in ("mean", "median", "min", "max"))]],
        )
    )
    return out


def _worst_section(r: _Report) -> list[str]:
    worst = r.worst
    if not worst:
        return ["<h2>Worst cases</h2>", "<p>None.</p>"]
    out = ["<h2>Worst cases</h2>", "<p>The scenarios with the lowest η, lowest first.</p>"]
    header = [
        *_scenario_columns(r),
        *(_e(labels.kpi_label(k, r.units["y"])) for k in _WORST_KPIS),
    ]
    rows = []
    for i in worst:
        s = r.by_index[i]
        tested_kpis = (s.get("tested") or {}).get("kpis") or {}
        rows.append(
            [
                *_scenario_cells(s, r.names, r.index_kpi),
                *(_fmt(tested_kpis.get(k)) for k in _WORST_KPIS),
            ]
        )
    out.append(_table(header, rows))
    return out


#: The tested controller's KPIs the worst cases show besides the index KPI.
_WORST_KPIS = ("rise_time", "settling_time", "overshoot")


def _suggestion_section(r: _Report) -> list[str]:
    suggestion = r.summary.get("suggestion") or {}
    recommended = bool(suggestion.get("recommended"))
    out = [
        "<h2>Suggested parameters</h2>"
        if recommended
        else "<h2>Keep the tested controller (best parameters found: not a recommendation)</h2>"
    ]
    if suggestion.get("statement"):
        out.append(
            f'<p class="{"lead" if recommended else "bad"}">{_e(suggestion["statement"])}</p>'
        )
    if suggestion.get("kp") is None:
        why = (r.summary.get("suggestion_error") or {}).get("message")
        if why:  # e.g. "summary incomplete: ..." of a run that was stopped
            return [*out, f'<p class="bad">No suggestion: {_e(why)}</p>']
        return [*out, "<p>No suggestion (no successful worst case).</p>"]
    head = [
        "parameter",
        "now" if r.controller.get("type") == "pid" else "—",
        "suggested" if recommended else "best found (do not apply)",
    ]
    out.append(_table(head, _suggestion_rows(r.controller, suggestion, r.units)))
    out.append(f"<p>{_search_note(suggestion)} Xp = output span / Kp; Tn = Ti; Tv = Td.</p>")
    caveat = narrative.bound_caveat(suggestion, r.config, kp_unit=r.units["kp"])
    if caveat:
        out.append(f'<p class="warn" id="bound-caveat">{_e(caveat)}</p>')
    out.append(_checks_section(r.summary, r.units))
    checks = r.text["checks"]
    if checks:
        out.append("<h3>The checks in plain words</h3>")
        out.append(
            _table(
                ["check", *map(_e, checks["columns"])],
                [[_e(c) for c in row] for row in checks["rows"]],
            )
        )
    return out


def _suggestion_rows(controller: dict, suggestion: dict, units: dict) -> list[list[str]]:
    """Kp, Ti, Td and the vendor terms Xp, Tn, Tv: now (a PID under test) and suggested."""
    vendor = suggestion.get("vendor") or {}
    ti_now = controller.get("ti")
    return [
        [f"Kp ({_e(units['kp'])})", _fmt(controller.get("kp")), _fmt(suggestion.get("kp"))],
        ["Ti (s)", _fmt(ti_now) if ti_now is not None else "none", _fmt(suggestion.get("ti"))],
        ["Td (s)", _fmt(controller.get("td", 0.0)), _fmt(suggestion.get("td"))],
        [
            f"proportional band Xp ({_e(units['y'])})" if units["y"] else "proportional band Xp",
            _vendor_now(controller, "xp"),
            _fmt(vendor.get("xp")),
        ],
        ["reset time Tn (s)", _vendor_now(controller, "tn"), _fmt(vendor.get("tn"))],
        ["derivative time Tv (s)", _vendor_now(controller, "tv"), _fmt(vendor.get("tv"))],
    ]


def _search_note(suggestion: dict) -> str:
    """How the suggestion was found, as a sentence, and whether Td was dropped."""
    note = _e(suggestion.get("search") or "")
    if note:
        note = note[0].upper() + note[1:] + "."
    if suggestion.get("td_dropped"):
        note += " Td is set to 0: the derivative action changed the KPI too little to matter."
    return note


def _next_steps_section(r: _Report) -> list[str]:
    steps = r.text["next_steps"]
    if not steps:
        return []
    return [
        "<h2>What to do next</h2>",
        "<ol>" + "".join(f"<li>{_e(step)}</li>" for step in steps) + "</ol>",
    ]


def _verification_section(r: _Report) -> list[str]:
    verification = r.summary.get("verification") or {}
    checks = verification.get("scenarios") or []
    if not checks:
        return ["<h2>Verification</h2>", "<p>No verification run.</p>"]
    kpi_label = r.kpi_label
    kpi = labels.kpi_label(r.index_kpi, r.units["y"])
    rows = [
        [
            _e(c.get("index")),
            _fmt(c.get("kpi_tested")),
            _fmt(c.get("kpi_suggested")),
            _percent(c.get("improvement")),
        ]
        for c in checks
    ]
    return [
        "<h2>Verification</h2>",
        f"<p>The suggestion was simulated on every scenario. Mean {kpi_label} improvement "
        f"over the tested controller: <b>{_percent(verification.get('mean_improvement'))}</b>"
        f" (median {_percent(verification.get('median_improvement'))}).</p>",
        "<details><summary>Per scenario</summary>",
        _table(["scenario", _e(f"{kpi} tested"), _e(f"suggested {kpi}"), "improvement"], rows),
        "</details>",
    ]


def _figures_section(r: _Report) -> list[str]:
    """The figures the results page draws, from the same specs (``assessment.report.plots``):
    the step response it opens with (the worst case), η over the optimal parameters and over
    the scenario parameters."""
    out = ["<h2>Figures</h2>"]
    first = step_scenario(r.results)
    if first is not None and _trajectory(first.get("tested")) is not None:
        out.append(f"<h3>The worst case: scenario {_e(first.get('index'))}</h3>")
        out += ['<div class="figure">', figure_html(run_step_spec(first, r.results)), "</div>"]
    else:
        out.append("<p>No step response to show (no worst case with a stored trajectory).</p>")
    if any(_usable(s) for s in r.scenarios):
        for spec in run_eta_specs(r.results).values():
            out.append('<div class="figure">' + figure_html(spec) + "</div>")
    return out


#: The report lists this many scenarios at most (scenarios.csv has them all).
MAX_LISTED = 500


def _all_section(r: _Report) -> list[str]:
    rows = []
    for s in r.scenarios[:MAX_LISTED]:
        status = _e(s.get("status", "—"))
        if s.get("status") != "ok":
            message = (s.get("error") or {}).get("message", "")
            status = f'<span class="bad">{status}</span> {_e(message)}'
        elif s.get("warnings"):
            status += f' <span class="warn">{_e("; ".join(s["warnings"]))}</span>'
        rows.append([*_scenario_cells(s, r.names, r.index_kpi), status])
    more = ""
    if len(r.scenarios) > MAX_LISTED:
        more = f" (first {MAX_LISTED} of {len(r.scenarios)}; all are in scenarios.csv)"
    return [
        "<h2>All scenarios</h2>",
        f"<details><summary>Every scenario{more}</summary>",
        _table([*_scenario_columns(r), "status"], rows),
        "</details>",
    ]


#: The report's sections in order, each (report) -> its HTML parts.
_SECTIONS = (
    _heading,
    _tested_section,
    _brief_section,
    _worst_section,
    _suggestion_section,
    _next_steps_section,
    _verification_section,
    _figures_section,
    _all_section,
)


def _vendor_now(controller: dict, key: str) -> str:
    """A vendor term of the controller under test, when it is a PID."""
    if controller.get("type") != "pid" or not _number(controller.get("kp")):
        return "—"
    span = float(controller.get("u_max", 100.0)) - float(controller.get("u_min", 0.0))
    terms = vendor_terms(
        float(controller["kp"]),
        controller.get("ti"),
        float(controller.get("td", 0.0)),
        u_range=span,
    )
    value = terms[key]
    return "none" if value is None else _fmt(value)
