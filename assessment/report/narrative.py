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
from assessment.report.labels import num, percent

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
    """'a PID controller (proportional-integral-derivative, the usual feedback controller) with
    proportional gain Kp = 1.2 %/K, reset time Ti = 130 s, derivative time Td = 0 s' (or the
    controller's type): every abbreviation said once in words."""
    if controller.get("type", "pid") == "pid":
        return (
            "a PID controller (proportional-integral-derivative, the usual feedback controller) "
            "with " + _gains_words(controller, kp_unit)
        )
    return f"a controller of type '{controller.get('type')}'"


def _gains_words(gains: Mapping[str, Any], kp_unit: str) -> str:
    """'proportional gain Kp = 1.2 %/K, reset time Ti = 130 s, derivative time Td = 0 s'."""
    ti = gains.get("ti")
    return ", ".join(
        [
            f"proportional gain Kp = {num(gains.get('kp'))} {kp_unit}",
            "no integral action" if ti is None else f"reset time Ti = {num(ti)} s",
            f"derivative time Td = {num(gains.get('td') or 0.0)} s",
        ]
    )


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


def reference_bound_caveat(results: Mapping[str, Any]) -> str:
    """The sentence that says the best PID setting of some worst cases sits on a bound of its
    search (``reference.on_bound``; Td at 0 is no derivative action, not a bound), or ''. Every
    surface that shows η says it: η compares with that setting, and a better one beyond the
    bound would make η lower."""
    summary = results.get("summary") or {}
    by_index = {s.get("index"): s for s in results.get("scenarios") or []}
    worst = [by_index[i] for i in summary.get("worst_cases") or [] if i in by_index]
    hits = sorted(
        {
            b
            for s in worst
            for b in (s.get("reference") or {}).get("on_bound") or []
            if b != "td_lower"
        }
    )
    if not hits:
        return ""
    where = ", ".join(
        f"{name.capitalize()} at its {side} bound"
        for name, _, side in (b.partition("_") for b in hits)
    )
    return (
        f"In some of the worst situations the best PID setting found sits on the edge of its "
        f"search ({where}): a better one may lie beyond it, so the controller may be further "
        "from the best than its share of the best reachable performance (η) says. Widen the "
        "reference bounds to be sure."
    )


def point_words(parameters: Mapping[str, Any], units: Mapping[str, Any] | None = None) -> str:
    """An operating point for people: 'setpoint, final (K) = 296, T_air_in (K) = 290'
    (``units``: ``labels.run_units``)."""
    titles = labels.parameter_titles(list(parameters), units or {})
    return ", ".join(f"{titles[k]} = {num(v)}" for k, v in parameters.items())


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
    """The report's paragraphs: {"verdict", "what", "how_well", "change", "improvement",
    "caveats": [...], "next_steps": [...], "checks": :func:`plain_checks`}; a part with
    nothing to say is ''."""
    config = results.get("config") or {}
    summary = results.get("summary") or {}
    groups = _counts(results)
    units = loop_units(summary)
    suggestion = summary.get("suggestion")
    caveat = bound_caveat(suggestion, config, kp_unit=units["kp"])
    reference = reference_bound_caveat(results)
    return {
        "verdict": verdict(results),
        "checks": plain_checks(results),
        "what": _what(results, groups, system_label or _system_label(config.get("system"))),
        "how_well": _how_well(summary, groups, _index_kpi(results)),
        "change": _change(suggestion, units) if suggestion else "",
        "improvement": _improvement(summary, groups, _index_kpi(results)),
        "caveats": [c for c in (caveat, reference) if c] + _caveats(summary, groups),
        "next_steps": next_steps(results),
    }


def verdict(results: Mapping[str, Any]) -> str:
    """The answer first, in one or two sentences a facility manager acts on: change the
    setting, keep it, or why there is no answer yet."""
    summary = results.get("summary") or {}
    if not summary:
        return "Not known yet: the assessment has not finished."
    eta = (summary.get("eta") or {}).get("mean")
    if eta is None:
        return (
            "No verdict: no operating situation could be judged (see why below), so the "
            "controller was not rated."
        )
    level = (
        f"The controller reaches {percent(eta)} of the best control performance a well-tuned "
        "controller reaches in the simulated situations."
    )
    suggestion = summary.get("suggestion") or {}
    improvement = (summary.get("verification") or {}).get("mean_improvement")
    if suggestion.get("recommended"):
        return (
            f"Verdict: change the controller's setting. {level} {_error_words(improvement)}, "
            "and it passed every check."
        )
    if suggestion:
        return (
            f"Verdict: keep the controller as it is. {level} No setting found does better "
            "while passing every check."
        )
    return f"Verdict: no better setting could be worked out. {level}"


def _error_words(improvement: Any) -> str:
    """'With the suggested setting the control error falls by 37 % on average in simulation'
    from the improvement 1 - new/old."""
    words = change_words(improvement)
    if words == "is not known":
        return "The suggested setting was checked in simulation"
    return f"With the suggested setting the control error {words} on average in simulation"


#: Without margin limits in the config, a set counts as robust against model errors when its
#: largest sensitivity peak Ms is at most this: a common rule that keeps a gain margin of at
#: least 2 and a phase margin of at least 29 degrees.
ROBUST_MS = 2.0


def robust(row: Mapping[str, Any], constraints: Mapping[str, Any] | None = None) -> bool | None:
    """Whether a parameter set of ``summary.comparison`` stays stable when the plant differs
    from the model: its margins meet the config's limits (``suggestion.constraints``
    ``min_gain_margin``, ``min_phase_margin``, ``max_ms``), or Ms <= ``ROBUST_MS`` where the
    config sets none; None when its margins are not known."""
    cons = constraints or {}
    limits = [
        (row.get("min_gain_margin"), cons.get("min_gain_margin"), 1),
        (row.get("min_phase_margin"), cons.get("min_phase_margin"), 1),
        (row.get("max_ms"), cons.get("max_ms"), -1),
    ]
    if all(limit is None for _, limit, _ in limits):
        limits = [(row.get("max_ms"), ROBUST_MS, -1)]
    known = [(v, lim, sign) for v, lim, sign in limits if lim is not None and v is not None]
    if not known:
        return None
    return all(sign * (float(v) - float(lim)) >= 0 for v, lim, sign in known)


def _yes_no(value: bool | None) -> str:
    return "not checked" if value is None else "yes" if value else "no"


def plain_checks(results: Mapping[str, Any]) -> dict[str, Any]:
    """The checks of the controller as it is and of the setting found, in plain words for the
    facility manager: {"columns": [the two sets' names], "rows": [[question, answer for each
    set], ...]} ({} without the summary's comparison). The engineer's pages show the same
    figures as numbers (GM, PM, Ms)."""
    summary = results.get("summary") or {}
    rows = {r.get("set"): r for r in summary.get("comparison") or []}
    if not rows:
        return {}
    tested = rows.get("tested controller")
    found = next((r for name, r in rows.items() if "suggestion" in str(name)), None)
    recommended = bool((summary.get("suggestion") or {}).get("recommended"))
    sets = [(r, name) for r, name in ((tested, "as it is now"), (found, "suggested setting"))]
    sets = [(r, name) for r, name in sets if r is not None]
    if found is not None and not recommended:
        sets[-1] = (found, "best setting found (not recommended)")
    cons = ((results.get("config") or {}).get("suggestion") or {}).get("constraints") or {}

    def held(r: Mapping[str, Any]) -> str:
        if r.get("holdout_n") is None:
            return "not checked"
        return f"{r.get('holdout_pass')} of {r['holdout_n']}"

    questions = [
        (
            "Overshoot: how far it goes past a new setpoint, in % of the change"
            + (f" (allowed: {num(cons['max_overshoot'])} %)" if cons.get("max_overshoot") else ""),
            lambda r: f"{num(r.get('max_overshoot'))} %",
        ),
        (
            "Changes of direction of the actuator (pump, valve) per hour"
            + (
                f" (allowed: {num(cons['max_reversals_per_hour'])})"
                if cons.get("max_reversals_per_hour")
                else ""
            ),
            lambda r: num(r.get("max_reversals_per_hour")),
        ),
        ("Keeps swinging around the setpoint", lambda r: _yes_no(r.get("oscillating"))),
        ("Robust against model errors", lambda r: _yes_no(robust(r, cons))),
        ("Passes every check above", lambda r: _yes_no(r.get("constraints_met"))),
        ("Also works in new situations it was not tuned on", held),
        (
            "Control error compared with now",
            lambda r: change_words(r.get("mean_improvement")),
        ),
        (
            "In the worst situation, share of the best reachable performance",
            lambda r: percent(r.get("worst_eta")),
        ),
    ]
    return {
        "columns": [name for _, name in sets],
        "rows": [[q, *(answer(r) for r, _ in sets)] for q, answer in questions],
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
    names = list(results.get("parameter_names") or [])
    titles = labels.parameter_titles(names, labels.run_units(results))
    out = []
    for name in names:
        values = [
            (s.get("parameters") or {}).get(name)
            for s in scenarios
            if (s.get("parameters") or {}).get(name) is not None
        ]
        if values:
            label = titles[name]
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
    setting = (
        _gains_words(suggestion, units["kp"]) + ". In the terms many controllers use: "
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


def falsification_words(summary: Mapping[str, Any], units: Mapping[str, Any] | None = None) -> str:
    """The falsification search's result as a sentence ('' without one); the point of a
    broken limit named as :func:`point_words` names it."""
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
        text += f" The first broken limit is at {point_words(broken[0]['parameters'], units)}."
    return text
