"""The acceptance protocol as one HTML document: what the browser shows and WeasyPrint turns
into the PDF, so both say the same.

``protocol_html(doc, figures, seal)`` writes, in order: the loop and its system (FMU sha256,
model version, calibration), the criteria with their reasons, the verdicts (the statement,
the counts per criterion for the tested controller, the suggestion and the measured step
test, then each scenario's and each measured step's verdicts with value and margin), the
evidence figures (step responses as SVG), the engineer's remarks and result, and the seal: who
accepted it and when, the SHA-256 of the content and of each piece of evidence, or "draft".

``doc`` is the protocol's content (see ``webapp/protocols/content.py``): "title", "protocol"
({"number", "version", "amends"}), "loop", "system", "assessment", "controller",
"suggestion", "acceptance" (``assessment.acceptance.verdicts.assess``), "measured"
({"trend", "sha256", "judged": ``judge_steps``} or None), "remarks", "result".
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from html import escape
from typing import Any

from assessment.acceptance.criteria import unit_text

RESULTS = {
    "accepted": "Accepted",
    "accepted_with_remarks": "Accepted with remarks",
    "rejected": "Rejected",
}
_STATUS = {"pass": "pass", "fail": "FAIL", "not_applicable": "n/a"}

CSS = """
@page { size: A4; margin: 16mm 14mm 18mm 14mm;
  @bottom-right { content: "page " counter(page) " of " counter(pages); font-size: 8pt; } }
body { font-family: "DejaVu Sans", Arial, sans-serif; font-size: 9.5pt; color: #111; }
h1 { font-size: 16pt; margin: 0 0 4pt 0; } h2 { font-size: 12pt; margin: 14pt 0 4pt 0; }
table { border-collapse: collapse; width: 100%; margin: 4pt 0; }
th, td { border: 0.6pt solid #999; padding: 2pt 4pt; text-align: left; vertical-align: top; }
th { background: #eee; } td.num { text-align: right; white-space: nowrap; }
.pass { color: #1b5e20; } .fail { color: #b71c1c; font-weight: bold; } .na { color: #666; }
.status { font-weight: bold; font-size: 11pt; } .hash { font-family: "DejaVu Sans Mono", monospace;
  font-size: 8pt; word-break: break-all; }
figure { margin: 6pt 0; page-break-inside: avoid; } figcaption { font-size: 8.5pt; color: #333; }
svg { max-width: 100%; height: auto; } .remarks { white-space: pre-wrap; }
"""


def protocol_html(
    doc: Mapping[str, Any], figures: Sequence[tuple[str, str]], seal: Mapping[str, Any]
) -> str:
    """The whole document (see the module docstring); ``figures`` are (caption, svg)."""
    acceptance = doc.get("acceptance") or {}
    y_unit = (doc.get("units") or {}).get("y", "")
    body = [
        _head(doc, seal),
        _system(doc),
        _criteria(acceptance.get("criteria") or []),
        _summary(doc),
        _scenarios(acceptance, y_unit),
        _measured(doc.get("measured"), acceptance.get("criteria") or [], y_unit),
        _figures(figures),
        _result(doc),
        _seal(seal),
    ]
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>{escape(doc.get('title') or 'Acceptance protocol')}</title>"
        f"<style>{CSS}</style></head><body>" + "".join(body) + "</body></html>"
    )


def _rows(pairs: Sequence[tuple[str, Any]]) -> str:
    cells = "".join(
        f"<tr><th>{escape(k)}</th><td>{escape(str(v))}</td></tr>"
        for k, v in pairs
        if v not in (None, "")
    )
    return f"<table>{cells}</table>"


def _head(doc: Mapping[str, Any], seal: Mapping[str, Any]) -> str:
    p = doc.get("protocol") or {}
    amends = p.get("amends")
    state = (
        f"Signed: {RESULTS.get(doc.get('result'), doc.get('result'))}"
        if seal.get("status") == "signed"
        else "DRAFT: not accepted"
    )
    line = f"Protocol {p.get('number', '')}, version {p.get('version', 1)}"
    if amends:
        line += f", amends version {amends['version']} (SHA-256 {amends['content_sha256'][:16]}...)"
    return (
        f"<h1>{escape(doc.get('title') or 'Acceptance protocol')}</h1>"
        f"<p>{escape(line)}</p><p class='status' id='protocol-state'>{escape(state)}</p>"
    )


def _system(doc: Mapping[str, Any]) -> str:
    loop = doc.get("loop") or {}
    system = doc.get("system") or {}
    run = doc.get("assessment") or {}
    c = doc.get("controller") or {}
    units = doc.get("units") or {}
    sug = doc.get("suggestion") or {}
    kp_unit = units.get("kp", "%/K")
    pairs = [
        ("Loop", loop.get("name")),
        ("Equipment", loop.get("equipment")),
        ("Site", loop.get("site")),
        ("System", system.get("label")),
        ("FMU SHA-256", system.get("fmu_sha256")),
        ("Model version", system.get("model_version")),
        ("Calibration", system.get("calibration")),
        ("Assessment", f"{run.get('name', '')} (#{run.get('id', '')})"),
        ("Scenarios", run.get("n_scenarios")),
        ("Code version, DOE seed", f"{run.get('code_version', '')}, {run.get('seed', '')}"),
        ("Finished", run.get("finished_at")),
        ("Tested controller", _gains(c, kp_unit)),
        (
            "Suggested setting",
            _gains(sug, kp_unit) if sug.get("recommended") else "none recommended",
        ),
    ]
    return "<h2>Loop and system</h2>" + _rows(pairs)


def _gains(g: Mapping[str, Any], kp_unit: str) -> str:
    if g.get("kp") is None:
        return ""
    ti = "off" if g.get("ti") is None else f"{g['ti']:.4g} s"
    return f"Kp {g['kp']:.4g} {kp_unit}, Ti {ti}, Td {g.get('td') or 0:.4g} s"


def _criteria(criteria: Sequence[Mapping[str, Any]]) -> str:
    rows = "".join(
        f"<tr><td>{escape(c['id'])}</td><td>{escape(c['label'])}</td>"
        f"<td>{escape(c['scope_text'])}</td><td>{escape(c.get('note') or '')}</td></tr>"
        for c in criteria
    )
    return (
        "<h2>Criteria</h2><table><tr><th>id</th><th>criterion</th><th>applies to</th>"
        f"<th>why</th></tr>{rows}</table>"
    )


def _counts(part: Mapping[str, Any] | None, cid: str) -> str:
    if not part:
        return "<td class='na'>-</td>"
    by = part["by_criterion"][cid]
    failed = ""
    if by["failed"]:
        failed = " (" + ", ".join(str(i) for i in by["failed"]) + ")"
    return (
        f"<td>{by['n_pass']} pass, <span class='{'fail' if by['n_fail'] else 'pass'}'>"
        f"{by['n_fail']} fail</span>{escape(failed)}, {by['n_not_applicable']} n/a</td>"
    )


def _summary(doc: Mapping[str, Any]) -> str:
    acceptance = doc.get("acceptance") or {}
    measured = (doc.get("measured") or {}).get("judged")
    rows = "".join(
        f"<tr><td>{escape(c['label'])}</td>"
        + _counts(acceptance.get("tested"), c["id"])
        + _counts(acceptance.get("suggested"), c["id"])
        + _counts(measured, c["id"])
        + "</tr>"
        for c in acceptance.get("criteria") or []
    )
    statements = [acceptance.get("statement")]
    if measured:
        statements.append(measured.get("statement"))
    text = "".join(f"<p id='verdict-statement'>{escape(s)}</p>" for s in statements if s)
    return (
        f"<h2>Verdicts</h2>{text}<table><tr><th>criterion</th><th>tested controller "
        "(scenarios)</th><th>suggested setting (scenarios)</th><th>measured step test "
        f"(steps)</th></tr>{rows}</table>"
    )


def _cell(v: Mapping[str, Any], unit: str) -> str:
    status = v["status"]
    css = {"pass": "pass", "fail": "fail"}.get(status, "na")
    text = _STATUS[status]
    if v.get("value") is not None:
        text += f" {v['value']:.4g}{unit}"
        if v.get("margin") is not None:
            text += f" ({v['margin']:+.3g})"
    elif v.get("reason") and status == "fail":
        text += f": {v['reason']}"
    title = escape(v.get("reason") or "")
    return f"<td class='{css}' title='{title}'>{escape(text)}</td>"


def _verdict_table(
    judged: Sequence[Mapping[str, Any]],
    criteria: Sequence[Mapping[str, Any]],
    y_unit: str,
    name_of,
    head: str,
) -> str:
    header = "".join(f"<th>{escape(c['id'])}</th>" for c in criteria)
    rows = []
    for j in judged:
        cells = "".join(
            _cell(j["verdicts"][c["id"]], unit_text(c["unit"], y_unit)) for c in criteria
        )
        css = {"pass": "pass", "fail": "fail"}.get(j["status"], "na")
        rows.append(
            f"<tr><td>{escape(str(name_of(j)))}</td><td class='{css}'>"
            f"{_STATUS[j['status']]}</td>{cells}</tr>"
        )
    return f"<table><tr><th>{head}</th><th>all</th>{header}</tr>{''.join(rows)}</table>"


def _scenarios(acceptance: Mapping[str, Any], y_unit: str) -> str:
    criteria = acceptance.get("criteria") or []
    out = []
    for which, title in (("tested", "tested controller"), ("suggested", "suggested setting")):
        part = acceptance.get(which)
        if not part:
            continue
        out.append(f"<h2>Scenarios: {title}</h2>")
        out.append(
            _verdict_table(part["scenarios"], criteria, y_unit, lambda j: j["index"], "scenario")
        )
    out.append(
        "<p class='na'>Values in the criterion's unit, the margin in brackets (negative: by "
        "how much it fails); n/a: the scenario failed or is infeasible, or the criterion does "
        "not apply to it.</p>"
    )
    return "".join(out)


def _measured(
    measured: Mapping[str, Any] | None, criteria: Sequence[Mapping[str, Any]], y_unit: str
) -> str:
    if not measured:
        return "<h2>Measured step test</h2><p>No trend was attached.</p>"
    judged = measured["judged"]
    head = _rows([("Trend", measured.get("trend")), ("Trend SHA-256", measured.get("sha256"))])
    return (
        "<h2>Measured step test</h2>"
        + head
        + _verdict_table(judged["steps"], criteria, y_unit, lambda j: j.get("time"), "step at")
    )


def _figures(figures: Sequence[tuple[str, str]]) -> str:
    items = "".join(
        f"<figure>{svg}<figcaption>{escape(caption)}</figcaption></figure>"
        for caption, svg in figures
    )
    return f"<h2>Evidence: step responses</h2>{items or '<p>No figures.</p>'}"


def _result(doc: Mapping[str, Any]) -> str:
    result = RESULTS.get(doc.get("result") or "", "not decided")
    remarks = doc.get("remarks") or "none"
    return (
        f"<h2>Result</h2><p class='status' id='protocol-result'>{escape(result)}</p>"
        f"<p><b>Engineer's remarks:</b></p><p class='remarks'>{escape(remarks)}</p>"
    )


def _seal(seal: Mapping[str, Any]) -> str:
    if seal.get("status") != "signed":
        return (
            "<h2>Signature</h2><p>Draft: not accepted. A signed protocol carries the SHA-256 "
            "of its content and evidence here.</p>"
        )
    evidence = seal.get("evidence") or {}
    pairs = [
        ("Accepted by", seal.get("accepted_by")),
        ("Accepted at", seal.get("accepted_at")),
        ("Content SHA-256", seal.get("content_sha256")),
        *((f"Evidence SHA-256: {k}", v) for k, v in evidence.items()),
    ]
    cells = "".join(
        f"<tr><th>{escape(k)}</th><td class='hash'>{escape(str(v))}</td></tr>"
        for k, v in pairs
        if v
    )
    return f"<h2>Signature</h2><table id='protocol-seal'>{cells}</table>"
