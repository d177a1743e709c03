"""The report's sentences for a facility manager: plain language, the numbers rounded."""

from __future__ import annotations

import math

KPI_WORDS = {
    "itae": "the ITAE, the control error over time with late errors weighing more",
    "iae": "the IAE, the accumulated control error",
    "ise": "the ISE, the squared control error over time",
    "itse": "the ITSE, the squared control error with late errors weighing more",
}


def num(value, digits: int = 3) -> str:
    """A number for people: three significant digits, '—' for none."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        return "—"
    if not math.isfinite(value):
        return "—"
    if value == 0:
        return "0"
    magnitude = math.floor(math.log10(abs(value)))
    decimals = max(0, digits - 1 - magnitude)
    return f"{value:,.{decimals}f}"


def percent(fraction) -> str:
    try:
        fraction = float(fraction)
    except (TypeError, ValueError):
        return "—"
    return f"{100.0 * fraction:.0f} %" if math.isfinite(fraction) else "—"


def _controller_sentence(controller: dict, kp_unit: str = "%/K") -> str:
    if controller.get("type") == "pid":
        ti = controller.get("ti")
        parts = [
            f"Kp = {num(controller.get('kp'))} {kp_unit}",
            "no integral action" if ti is None else f"Ti = {num(ti)} s",
        ]
        parts.append(f"Td = {num(controller.get('td', 0.0))} s")
        return "a PID controller with " + ", ".join(parts)
    return f"a controller of type '{controller.get('type')}'"


def report_text(assessment, rows) -> dict:
    """The report's paragraphs: what, how well, what to change, expected improvement, caveats."""
    config = assessment.resolved_config or assessment.config
    summary = assessment.summary or {}
    kpi = summary.get("kpi") or (config.get("kpi") or {}).get("index", "itae")
    units = {"y": "K", "kp": "%/K", **(summary.get("units") or {})}  # of the model's y and u
    ranges = []
    for name in assessment.parameter_names:
        values = [r.parameters.get(name) for r in rows if r.parameters.get(name) is not None]
        if values:
            ranges.append(f"{name} from {num(min(values))} to {num(max(values))}")
    what = (
        f"We tested {_controller_sentence(config.get('controller', {}), units['kp'])} on a "
        "simulation model "
        f"of {assessment.system_label} in {len(rows)} operating situations"
    )
    what += " (" + "; ".join(ranges) + ")." if ranges else "."
    what += (
        " In every situation the same controller was also compared with the best PID setting "
        "the simulation could find for that situation."
    )
    out = {"what": what, "how_well": "", "change": "", "improvement": "", "caveats": []}
    eta = summary.get("eta") or {}
    if eta.get("mean") is not None:
        out["how_well"] = (
            f"On average the controller achieves {percent(eta['mean'])} of what an optimally tuned "
            f"PID achieves (measured by {KPI_WORDS.get(kpi, kpi.upper())}); 100 % would mean it "
            f"cannot be tuned better. The worst situation reaches {percent(eta.get('min'))}, the "
            f"best {percent(eta.get('max'))}."
        )
    suggestion = summary.get("suggestion")
    if suggestion:
        vendor = suggestion.get("vendor") or {}
        ti = suggestion.get("ti")
        out["change"] = (
            f"Set the controller to Kp = {num(suggestion.get('kp'))} {units['kp']}, "
            + ("no integral action" if ti is None else f"Ti = {num(ti)} s")
            + f", Td = {num(suggestion.get('td'))} s. In the terms many controllers use: "
            f"proportional band Xp = {num(vendor.get('xp'))} {units['y']}, "
            f"reset time Tn = {num(vendor.get('tn'))} s, "
            f"derivative time Tv = {num(vendor.get('tv'))} s."
        )
        if suggestion.get("td_dropped"):
            out["change"] += (
                " The derivative part is not needed: it would change the result by very little."
            )
        if suggestion.get("recommended") is False:
            out["change"] = (
                "We do not recommend a change yet: " + suggestion.get("statement", "") + " "
                "The best setting found was " + out["change"][len("Set the controller to ") :]
            )
    verification = summary.get("verification") or {}
    if verification.get("mean_improvement") is not None:
        out["improvement"] = (
            f"We simulated the suggested setting again in every situation: the control error "
            f"({kpi.upper()}) falls by {percent(verification['mean_improvement'])} on average "
            f"(median {percent(verification.get('median_improvement'))})."
        )
        if verification.get("worst_case_mean_improvement") is not None:
            out["improvement"] += (
                f" In the worst situations it falls by {percent(verification['worst_case_mean_improvement'])}."
            )
    failed = [r for r in rows if r.status != "ok"]
    if failed:
        reasons = sorted({(r.error or {}).get("message", "unknown reason") for r in failed})
        out["caveats"].append(
            f"{len(failed)} of {len(rows)} situations could not be simulated: "
            + "; ".join(reasons[:3])
        )
    if not summary:
        out["caveats"].append("The assessment has not finished yet; the figures are incomplete.")
    return out
