"""The sentences of an assessment for people: the facility manager's report page and the
engine's report.html say the same thing because both take it from here.

Input is the results.json dict ("config", "scenarios", "summary", "parameter_names"); numbers
are rounded for reading; nothing here is HTML (callers escape).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from assessment.advice import outcome
from assessment.report import labels

KPI_WORDS = {
    "itae": "the ITAE, the control error over time with late errors weighing more",
    "iae": "the IAE, the accumulated control error",
    "ise": "the ISE, the squared control error over time",
    "itse": "the ITSE, the squared control error with late errors weighing more",
}

#: A value within this fraction of the search range (log range for Kp and Ti) from a bound
#: sits on it, as ``reference`` judges the optimum.
BOUND_TOLERANCE = 0.01
_LOG = {"kp": True, "ti": True, "td": False}
_UNITS = {"kp": "%/K", "ti": "s", "td": "s"}


def loop_units(summary: Mapping[str, Any] | None) -> dict[str, str]:
    """The units of y and of Kp ([u]/[y]) that the run took from the model description
    (``summary.units``), K and %/K where it does not say."""
    return {"y": "K", "kp": "%/K", **((summary or {}).get("units") or {})}


def num(value: Any, digits: int = 3) -> str:
    """A number for people: three significant digits, thousands separated, '—' for none."""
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


def percent(fraction: Any) -> str:
    """A fraction as whole percent ('—' for none); a value that rounds to 0 is '0 %', never
    '-0 %'."""
    try:
        fraction = float(fraction)
    except (TypeError, ValueError):
        return "—"
    if not math.isfinite(fraction):
        return "—"
    return f"{round(100.0 * fraction)} %"  # round() gives an int: no "-0"


def change_words(fraction: Any) -> str:
    """An improvement 1 - new/old as words: 'falls by 12 %', 'rises by 5 %', 'stays the same'."""
    try:
        fraction = float(fraction)
    except (TypeError, ValueError):
        return "is not known"
    if not math.isfinite(fraction) or round(100.0 * fraction) == 0:
        return "stays about the same" if math.isfinite(fraction) else "is not known"
    if fraction > 0:
        return f"falls by {percent(fraction)}"
    return f"rises by {percent(-fraction)}"


def controller_sentence(controller: Mapping[str, Any], kp_unit: str = "%/K") -> str:
    """'a PID controller with Kp = 1.2 %/K, Ti = 130 s, Td = 0 s' (or the controller's type)."""
    if controller.get("type", "pid") == "pid":
        ti = controller.get("ti")
        parts = [
            f"Kp = {num(controller.get('kp'))} {kp_unit}",
            "no integral action" if ti is None else f"Ti = {num(ti)} s",
            f"Td = {num(controller.get('td', 0.0))} s",
        ]
        return "a PID controller with " + ", ".join(parts)
    return f"a controller of type '{controller.get('type')}'"


def suggestion_on_bounds(
    suggestion: Mapping[str, Any] | None, config: Mapping[str, Any]
) -> list[tuple[str, str, float]]:
    """The suggested parameters that sit on a bound of the reference search, as (name, "upper"
    | "lower", bound value); empty without a suggestion or bounds."""
    if not suggestion:
        return []
    bounds = ((config.get("simulation") or {}).get("reference")) or {}
    out = []
    for name in ("kp", "ti", "td"):
        value, pair = suggestion.get(name), bounds.get(name)
        if value is None or not pair or len(pair) != 2 or not pair[1] > pair[0]:
            continue
        lo, hi, v = float(pair[0]), float(pair[1]), float(value)
        if _LOG[name] and lo > 0 and v > 0:
            lo, hi, v = math.log(lo), math.log(hi), math.log(v)
        position = (v - lo) / (hi - lo)
        if position >= 1 - BOUND_TOLERANCE:
            out.append((name, "upper", float(pair[1])))
        elif position <= BOUND_TOLERANCE and name != "td":  # Td = 0 is no derivative action
            out.append((name, "lower", float(pair[0])))
    return out


def bound_caveat(
    suggestion: Mapping[str, Any] | None, config: Mapping[str, Any], *, kp_unit: str = "%/K"
) -> str:
    """The sentence that says which suggested parameters sit on a search bound, or ''."""
    hits = suggestion_on_bounds(suggestion, config)
    if not hits:
        return ""
    units = {**_UNITS, "kp": kp_unit}
    names = ", ".join(
        f"{n.capitalize()} {num(b)} {units[n]} is the {side} bound" for n, side, b in hits
    )
    return (
        f"The best set found sits on the edge of the search ({names}): a better setting may lie "
        "beyond it. Widen the reference bounds and run again before relying on this value."
    )


def _counts(results: Mapping[str, Any]) -> dict[str, list[dict]]:
    groups: dict[str, list[dict]] = {outcome.OK: [], outcome.INFEASIBLE: [], outcome.FAILED: []}
    for s in results.get("scenarios") or []:
        groups[outcome.of(s).status].append(s)
    return groups


def _reasons(rows: Sequence[Mapping[str, Any]], limit: int = 2) -> str:
    reasons = list(dict.fromkeys(outcome.of(s).reason for s in rows))
    text = "; ".join(reasons[:limit])
    return text + (f" (and {len(reasons) - limit} more)" if len(reasons) > limit else "")


def report_text(results: Mapping[str, Any], *, system_label: str | None = None) -> dict:
    """The report's paragraphs: {"what", "how_well", "change", "improvement", "caveats": [...],
    "next_steps": [...]}; a part with nothing to say is ''."""
    config = results.get("config") or {}
    summary = results.get("summary") or {}
    groups = _counts(results)
    units = loop_units(summary)
    suggestion = summary.get("suggestion")
    caveat = bound_caveat(suggestion, config, kp_unit=units["kp"])
    return {
        "what": _what(results, groups, system_label or _system_label(config.get("system"))),
        "how_well": _how_well(summary, groups, _index_kpi(results)),
        "change": _change(suggestion, units) if suggestion else "",
        "improvement": _improvement(summary, groups, _index_kpi(results)),
        "caveats": ([caveat] if caveat else []) + _caveats(summary, groups),
        "next_steps": next_steps(results),
    }


def _index_kpi(results: Mapping[str, Any]) -> str:
    """The KPI eta is measured by: the summary's, else the config's (ITAE by default)."""
    summary = results.get("summary") or {}
    return summary.get("kpi") or ((results.get("config") or {}).get("kpi") or {}).get(
        "index", "itae"
    )


def _ranges(results: Mapping[str, Any]) -> list[str]:
    """Each scenario parameter's range over the scenarios, in words."""
    scenarios = results.get("scenarios") or []
    out = []
    for name in results.get("parameter_names") or []:
        values = [
            (s.get("parameters") or {}).get(name)
            for s in scenarios
            if (s.get("parameters") or {}).get(name) is not None
        ]
        if values:
            label = labels.parameter_label(name)
            out.append(f"{label} from {num(min(values))} to {num(max(values))}")
    return out


def _what(results: Mapping[str, Any], groups: dict[str, list[dict]], system: str) -> str:
    """What was tested: the controller, the model, the situations and their ranges."""
    config = results.get("config") or {}
    units = loop_units(results.get("summary") or {})
    n = len(results.get("scenarios") or [])
    n_inf = len(groups[outcome.INFEASIBLE])
    ranges = _ranges(results)
    what = (
        f"We tested {controller_sentence(config.get('controller') or {}, units['kp'])} on a "
        "simulation model "
        f"of {system} in {n} operating situations"
    )
    what += " (" + "; ".join(ranges) + ")." if ranges else "."
    what += (
        " In every situation the same controller was also compared with the best PID setting "
        "the simulation could find for that situation."
    )
    if n_inf:
        what += (
            f" {n_inf} of the {n} situations ask for a setpoint the plant cannot hold with its "
            "output at the limits: no controller reaches them, so they are left out of what "
            "follows."
        )
    return what


def _how_well(summary: Mapping[str, Any], groups: dict[str, list[dict]], kpi: str) -> str:
    """How close to the optimal PID the controller comes by ``kpi``, or why that is not
    measurable."""
    n_ok, n_inf = len(groups[outcome.OK]), len(groups[outcome.INFEASIBLE])
    n = n_ok + n_inf + len(groups[outcome.FAILED])
    eta = summary.get("eta") or {}
    if eta.get("mean") is not None:
        over = _reachable(n_ok) if n_inf else f"all {n_ok} situations"
        return (
            f"On average over {over} the controller achieves {percent(eta['mean'])} of what an "
            f"optimally tuned PID achieves (measured by {KPI_WORDS.get(kpi, kpi.upper())}); "
            f"100 % would mean it cannot be tuned better. The worst situation reaches "
            f"{percent(eta.get('min'))}, the best {percent(eta.get('max'))}."
        )
    if not (summary and n and n_ok == 0):
        return ""
    if n_inf:
        return (
            f"Not measurable: in none of the {n} situations can the plant hold the setpoint, so no "
            "controller, tuned or not, could be judged. The setpoint ranges of the assessment do "
            f"not fit the model: {_reasons(groups[outcome.INFEASIBLE])}."
        )
    return f"Not measurable: none of the {n} situations could be simulated."


def _change(suggestion: Mapping[str, Any], units: Mapping[str, str]) -> str:
    """The setting to change to, in PID and in vendor terms; or why not yet."""
    vendor = suggestion.get("vendor") or {}
    ti = suggestion.get("ti")
    setting = (
        f"Kp = {num(suggestion.get('kp'))} {units['kp']}, "
        + ("no integral action" if ti is None else f"Ti = {num(ti)} s")
        + f", Td = {num(suggestion.get('td'))} s. In the terms many controllers use: "
        f"proportional band Xp = {num(vendor.get('xp'))} {units['y']}, reset time Tn = "
        f"{num(vendor.get('tn'))} s, derivative time Tv = {num(vendor.get('tv'))} s."
    )
    if suggestion.get("td_dropped"):
        setting += " The derivative part is not needed: it would change the result by very little."
    if not suggestion.get("recommended"):  # the one rule of assessment.advice.recommendation
        return (
            "Keep the controller as it is: we do not recommend a change. "
            + str(suggestion.get("statement") or "")
            + " For the record, the best setting found (do not apply) was "
            + setting
        )
    return "Set the controller to " + setting


def _improvement(summary: Mapping[str, Any], groups: dict[str, list[dict]], kpi: str) -> str:
    """What the verification found the suggestion changes in ``kpi``, on average and in the
    worst cases."""
    verification = summary.get("verification") or {}
    if verification.get("mean_improvement") is None:
        return ""
    n_ok = len(groups[outcome.OK])
    over = _reachable(n_ok) if groups[outcome.INFEASIBLE] else "every situation"
    which = (
        "the suggested setting"
        if (summary.get("suggestion") or {}).get("recommended")
        else "the best setting found (not a recommendation)"
    )
    text = (
        f"We simulated {which} again in {over}: the control error "
        f"({kpi.upper()}) "
        f"{change_words(verification['mean_improvement'])} on average "
        f"(median: {change_words(verification.get('median_improvement'))})."
    )
    worst = verification.get("worst_case_mean_improvement")
    if worst is not None:
        text += f" In the worst situations it {change_words(worst)}."
    return text


def _caveats(summary: Mapping[str, Any], groups: dict[str, list[dict]]) -> list[str]:
    """The situations no controller reaches, those that failed, an unfinished run."""
    n = sum(len(rows) for rows in groups.values())
    n_inf, n_failed = len(groups[outcome.INFEASIBLE]), len(groups[outcome.FAILED])
    out = []
    if n_inf:
        out.append(
            f"{n_inf} of {n} situations cannot be reached by any controller: "
            f"{_reasons(groups[outcome.INFEASIBLE])}."
        )
    if n_failed:
        out.append(
            f"{n_failed} of {n} situations could not be simulated: "
            f"{_reasons(groups[outcome.FAILED], 3)}."
        )
    if not summary:
        out.append("The assessment has not finished yet; the figures are incomplete.")
    return out


def next_steps(results: Mapping[str, Any]) -> list[str]:
    """What the engineer can do after these results, most useful first."""
    config = results.get("config") or {}
    summary = results.get("summary") or {}
    if not summary:
        return []
    groups = _counts(results)
    units = loop_units(summary)
    steps = []
    suggestion = summary.get("suggestion")
    improvement = (summary.get("verification") or {}).get("mean_improvement")
    if suggestion and not suggestion.get("recommended"):
        steps.append(
            "Keep the tested controller; do not apply the best setting found: "
            + str(suggestion.get("statement") or "it fails the checks")
        )
    elif suggestion and improvement is not None and improvement > 0:
        vendor = suggestion.get("vendor") or {}
        steps.append(
            "Apply the suggestion in the controller: "
            f"Kp {num(suggestion.get('kp'))} {units['kp']}, Ti {num(suggestion.get('ti'))} s, "
            f"Td {num(suggestion.get('td'))} s (in vendor terms Xp {num(vendor.get('xp'))} "
            f"{units['y']}, "
            f"Tn {num(vendor.get('tn'))} s, Tv {num(vendor.get('tv'))} s); re-run with it to "
            "confirm on the model first."
        )
    for name, side, bound in suggestion_on_bounds(suggestion, config):
        steps.append(
            f"Widen the {side} bound of {name.capitalize()} (now {num(bound)} "
            f"{units['kp'] if name == 'kp' else _UNITS[name]}) "
            "in the reference settings: the optimum sits on it."
        )
    if groups[outcome.INFEASIBLE]:
        steps.append(
            "Check the operating points marked infeasible: their setpoints lie outside what the "
            "plant can hold, so narrow the setpoint ranges to what the plant reaches, or check "
            "the model's limits."
        )
    if groups[outcome.FAILED]:
        steps.append("Look at the failed scenarios' reasons and fix the model or the ranges.")
    if groups[outcome.OK]:
        steps.append(
            "Calibrate the model to measured data of the plant (a step test): the suggestion is "
            "only as good as the model."
        )
    return steps


def _reachable(n: int) -> str:
    return (
        "the one situation the plant can reach"
        if n == 1
        else f"the {n} situations the plant can reach"
    )


def _system_label(system: Any) -> str:
    if isinstance(system, str):
        return system
    if isinstance(system, dict):
        return str(system.get("model") or system.get("type") or system.get("fmu") or "the system")
    return "the system"


def falsification_words(summary: Mapping[str, Any]) -> str:
    """The falsification search's result as a sentence ('' without one)."""
    found = summary.get("falsification") or {}
    if not found.get("evaluations"):
        return ""
    worst = found.get("worst") or []
    parts = [
        f"{w['constraint'].replace('_', ' ')} {num(w['value'])} (limit {num(w['limit'])})"
        + (" BROKEN" if w.get("violated") else "")
        for w in worst
    ]
    text = (
        f"A search of {found['evaluations']} operating points for the set found tried to break "
        "its constraints; the worst it found: " + "; ".join(parts) + "."
    )
    broken = [w for w in worst if w.get("violated")]
    if broken:
        where = ", ".join(f"{k} = {num(v)}" for k, v in broken[0]["parameters"].items())
        text += f" The first broken limit is at {where}."
    return text
