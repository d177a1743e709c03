"""The suggested PID: one parameter set that is safe on every scenario, chosen max-min.

The suggestion maximises the worst case of eta_i(x) = KPI_opt,i / KPI_i(x) over the feasible
scenarios i (KPI_opt,i the reference's unconstrained optimum, which stays eta's reference)
subject to the constraints of ``suggestion.constraints`` on every scenario: overshoot of the
setpoint step, actuator reversals per hour (hysteresis counting, ``oscillation.count_reversals``),
no sustained oscillation (``oscillation.detect_oscillation``), and optionally gain margin, phase
margin and Ms on each scenario's identified FOPDT model (``margins``).

The search (``robust``): starting sets that are good somewhere (the cluster centre of the
worst cases' optima, optima spread over the scenarios, the tested controller, tuning-rule gains
of the median plant model, two slower SIMC tunings) and a coarse logarithmic PI grid over the
bounds, because the constrained optimum is seldom near an unconstrained one, all scored in one
pass over the scenarios; then a bounded Nelder-Mead search on the penalised worst case (any set
that meets the constraints beats any that does not), and the spread among the sets that attain
its worst case (the largest geometric mean of eta). On the DOE's scenarios the search holds the set to ``design_share`` of the
overshoot and reversal limits, leaving the rest of each limit for operating points it has not
seen. With ``holdout.refine_rounds`` the holdout points it fails join the search as
constraints (with the full limits), the search runs again from the starting sets and from
detuned copies of the set that failed (``detuned``: the points failed by a small excess are
held by a slightly slower set, which keeps most of its performance, where a restart from the
starting sets alone may land far from it), and a fresh holdout sample judges the new set; a
refined set that no longer improves on the tested controller on average is dropped for the one
before it, which is reported with the points it fails. Td is then set to 0 where the worst-case
eta falls by less than ``kpi.td_tolerance`` and the constraints still hold.

The paper's choice, the cluster centre, is kept beside the suggestion with its own figures, and
so is the tested controller. ``holdout`` re-simulates all three on an independent sample over
the whole envelope. A set that passes the holdout then meets ``falsification``, a search for
the operating points where it breaks a constraint; what that finds joins the refinement like a
failed holdout point. Whether the set is recommended is decided in one place,
``recommendation.decide``: never a set that breaks a constraint, fails the holdout or the
falsification, or does not improve on the tested controller by ``suggestion.min_improvement``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from assessment.advice import (
    analysis,
    falsification,
    holdout,
    progress,
    recommendation,
    robust,
    scheduling,
)
from assessment.advice.analysis import eta_of
from assessment.advice.checks import Constraints, Gains, evaluate_checks, violations
from assessment.advice.margin_checks import margin_rows, margin_summary, margin_violations
from assessment.advice.robust import ROBUST_EVALUATIONS, candidate_sets, clip
from assessment.config.loading import Config

# --------------------------------------------------------------------------- per-set report


def set_report(
    x: Gains,
    rows: Mapping[int, Mapping[str, Any] | None],
    kpi_opt: Mapping[int, float],
    kpi_tested: Mapping[int, float],
    usable: set[int],
    cons: Constraints,
    margin_summary_: Mapping[str, Any],
    *,
    u_range: float,
) -> dict[str, Any]:
    """The figures of one parameter set on the DOE's scenarios: gains, vendor terms, worst and
    mean eta, the checks (worst overshoot, most reversals per hour, whether any scenario
    oscillates, the margins), the constraint violations and the verification."""
    feasible_rows = {i: r for i, r in rows.items() if i in usable}
    etas = [eta_of(r, kpi_opt[i]) for i, r in feasible_rows.items()]
    overshoots = [
        r["overshoot"] for r in feasible_rows.values() if r and r.get("overshoot") is not None
    ]
    reversals = [
        r["reversals_per_hour"] for r in feasible_rows.values() if r and "reversals_per_hour" in r
    ]
    broken = [
        {"index": i, "reason": "; ".join(v)}
        for i, r in feasible_rows.items()
        if (v := violations(r, cons))
    ]
    broken += [{"index": None, "reason": v} for v in margin_violations(margin_summary_, cons)]
    improvements = {
        i: analysis.improvement(kpi_tested[i], r["kpi"] if r else math.inf)
        for i, r in rows.items()
        if i in kpi_tested
    }
    feasible_improvements = [v for i, v in improvements.items() if i in usable]
    return {
        "kp": x[0],
        "ti": x[1],
        "td": x[2],
        "vendor": analysis.vendor_terms(x[0], x[1], x[2], u_range=u_range),
        "worst_eta": min(etas) if etas else None,
        "mean_eta": float(np.mean(etas)) if etas else None,
        "checks": {
            "max_overshoot": max(overshoots) if overshoots else None,
            "max_reversals_per_hour": max(reversals) if reversals else None,
            "oscillating": any(bool(r and r.get("oscillating")) for r in feasible_rows.values()),
            "n_oscillating": sum(bool(r and r.get("oscillating")) for r in feasible_rows.values()),
            "margins": dict(margin_summary_),
        },
        "constraints_met": not broken,
        "violations": broken,
        "mean_improvement": _mean(feasible_improvements),
        "mean_improvement_all": _mean(list(improvements.values())),
        "n_worse": sum(1 for v in improvements.values() if v is not None and v < 0),
    }


def _mean(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(vals)) if vals else None


# --------------------------------------------------------------------------- the whole choice


#: Factors by which a refinement detunes the set before it (its gains times the factor, its
#: integral and derivative times slower by the same factor): starts near the last set that the
#: points it failed can hold.
DETUNE = (0.95, 0.9, 0.85, 0.8, 0.7, 0.6, 0.5, 0.4)


#: Close calls of a holdout (largest overshoot first) that join a refinement's constraints.
MAX_CLOSE_CALLS = 3


def detuned(x: Gains, bounds: Mapping[str, Sequence[float]]) -> list[Gains]:
    """Slower copies of the set ``x`` inside the bounds, mildest first: Kp times each factor f of
    ``DETUNE``, with Ti kept and with Ti divided by f (a slower integral). On a loop whose
    overshoot comes from its gain and integral both, each of these lowers it while keeping the
    shape of ``x``, so the search after a refinement starts close to what it had."""
    out = []
    for f in DETUNE:
        out.append(clip((x[0] * f, x[1], x[2]), bounds))
        out.append(clip((x[0] * f, x[1] / f, x[2]), bounds))
    return list(dict.fromkeys(out))


class _Runs:
    """The check rows of parameter sets on the DOE's scenarios and on added operating points,
    simulated once each (cached by set and key) through ``map_fn``."""

    def __init__(self, cfg: Config, by_index: Mapping[int, Mapping[str, Any]], mapper: Callable):
        config_json = json.dumps(cfg.to_dict(), sort_keys=True)
        self.calls: dict[Any, tuple[str, str]] = {
            i: (config_json, json.dumps(s["parameters"], sort_keys=True))
            for i, s in by_index.items()
        }
        self.starts = {i: (s.get("start") or {}).get("u") for i, s in by_index.items()}
        self.cache: dict[tuple[Gains, Any], dict] = {}
        self.mapper = mapper

    def add(self, key: Any, config_text: str, parameters: Mapping[str, float]) -> Any:
        """An operating point that only constrains (a holdout config's text and its point)."""
        self.calls[key] = (config_text, json.dumps(dict(parameters), sort_keys=True))
        return key

    def __call__(self, xs: Sequence[Gains], keys: Sequence[Any]) -> list[dict[Any, dict]]:
        """Check rows of each set on each key, simulating what is new."""
        todo = {k: [x for x in dict.fromkeys(xs) if (x, k) not in self.cache] for k in keys}
        ks = [k for k, v in todo.items() if v]
        table = self.mapper(
            evaluate_checks,
            [self.calls[k][0] for k in ks],
            [self.calls[k][1] for k in ks],
            [[list(x) for x in todo[k]] for k in ks],
            [self.starts.get(k) for k in ks],
        )
        for k, rows_k in zip(ks, table, strict=True):
            for x, row in zip(todo[k], rows_k, strict=True):
                self.cache[(x, k)] = row
        return [{k: self.cache[(x, k)] for k in keys} for x in xs]


class _Problem:
    """What every round of the robust search shares: the runs, the scenarios it maximises eta
    over (``scored``, with their optima and the tested KPIs), the constraints and the bounds."""

    def __init__(self, cfg: Config, ok: Sequence[Mapping[str, Any]], usable_ids: set[int], mapper):
        index = cfg.kpi.index
        self.cfg = cfg
        self.by_index = {s["index"]: s for s in ok}
        self.kpi_opt = {i: s["reference"]["kpis"][index] for i, s in self.by_index.items()}
        self.kpi_tested = {i: s["tested"]["kpis"][index] for i, s in self.by_index.items()}
        # A scenario whose optimum has a zero KPI has no finite eta to maximise; it constrains.
        kpi_opt = self.kpi_opt
        self.scored = [i for i in kpi_opt if i in usable_ids and kpi_opt[i]] or sorted(usable_ids)
        self.models = {i: self.by_index[i]["reference"].get("plant_model") for i in self.scored}
        self.runs = _Runs(cfg, self.by_index, mapper)
        self.cons = Constraints.of(cfg)
        ref = cfg.simulation.reference
        self.bounds = {"kp": ref.kp, "ti": ref.ti, "td": ref.td}
        self.pid = cfg.reference_pid(1.0, None, 0.0)
        self.share = float((cfg.data.get("suggestion") or {}).get("design_share", 0.5))

    def margins_for(self, x: Gains) -> dict[str, Any]:
        rows = margin_rows(
            x,
            self.models,
            derivative_filter=self.pid.derivative_filter,
            h=self.cfg.simulation.step,
        )
        return margin_summary(rows)

    def choose(
        self, starts: Sequence[Gains], added: Sequence[Any], label: str = "search"
    ) -> dict[str, Any]:
        """The max-min choice from ``starts``, the ``added`` points constraining too."""
        keys = self.scored + list(added)
        with progress.stage(self.runs.mapper, label):
            return self._choose(starts, keys)

    def _choose(self, starts: Sequence[Gains], keys: Sequence[Any]) -> dict[str, Any]:
        refining = len(keys) > len(self.scored)
        return robust.robust_choice(
            lambda xs: self.runs(xs, keys),
            starts,
            {i: self.kpi_opt[i] for i in self.scored},
            self.cons.tightened(self.share),
            bounds=self.bounds,
            margin_of=self.margins_for,
            td_tolerance=self.cfg.kpi.td_tolerance,
            seed=self.cfg.simulation.reference.seed,
            holdout_cons=self.cons,
            # a refinement has the sets' runs on the scenarios: the added points run lazily
            scored=(lambda xs: self.runs(xs, self.scored)) if refining else None,
        )

    def gain(self, x: Gains) -> float | None:
        """Mean improvement of ``x`` on the tested controller over the scored scenarios."""
        rows = self.runs([x], self.scored)[0]
        return _mean(
            [
                analysis.improvement(self.kpi_tested[i], r.get("kpi", math.inf))
                for i, r in rows.items()
            ]
        )


def _refined(
    problem: _Problem,
    starts: Sequence[Gains],
    *,
    map_fn: Callable | None,
    others: Mapping[str, Gains] | None = None,
) -> tuple[dict, dict, list[dict], dict]:
    """The max-min choice, refined for up to ``holdout.refine_rounds`` rounds: the holdout
    points it fails, or else the points where the falsification search breaks it, join the
    constraints and the search runs again, from the starting sets and detuned copies of the
    last set; each round's holdout is a fresh sample that only the suggestion runs on. Returns
    (choice, its holdout figures, the refinements, its falsification). A refined set that no
    longer improves on the tested controller on average gives way to the one before.
    ``others``: sets that run on the sample of a round that may be the last (see
    ``_judged``)."""
    cfg = problem.cfg
    texts = holdout.config_texts(cfg)
    rounds = holdout.holdout_settings(cfg)["refine_rounds"]
    added: list[Any] = []
    refinements: list[dict] = []
    previous = None
    choice = problem.choose(starts, added)
    for round_ in range(rounds + 1):
        if previous is not None and not ((problem.gain(choice["x"]) or 0.0) > 0):
            # Safe on the failed points only by giving up on performance: report the set
            # before this refinement, with the points it fails.
            refinements[-1]["kept"] = False
            return (*previous, refinements)
        held, close, failures, falsified = _judged(
            problem, choice, round_, round_ == rounds, map_fn, others or {}
        )
        if refinements:
            refinements[-1]["kept"] = True
        if not failures or not choice["feasible"] or round_ == rounds:
            break
        # The points it fails join the search as constraints, and so do its close calls (the
        # points it passes with less than the margin the DOE's scenarios are held to: the
        # frontier of what it fails); the next holdout is a new sample.
        added += [
            problem.runs.add(("holdout", round_, k), texts[f["kind"]], f["parameters"])
            for k, f in enumerate([*failures, *close])
        ]
        refinements.append(
            {
                "kp": choice["x"][0],
                "ti": choice["x"][1],
                "td": choice["x"][2],
                "holdout_failures": len((held.get("suggestion") or {}).get("failures") or []),
                "falsification_failures": len(falsified.get("violations") or []),
                "close_calls": len(close),
                "n": held["suggestion"]["n"],
                "mean_improvement": problem.gain(choice["x"]),
                "points": [
                    {"parameters": f["parameters"], "reason": f["reason"]}
                    for f in failures[:MAX_CLOSE_CALLS]
                ],
            }
        )
        previous = (choice, held, falsified)
        choice = problem.choose(
            [*detuned(choice["x"], problem.bounds), *starts],
            added,
            f"search, refinement {round_ + 1}",
        )
    return choice, held, refinements, falsified


def _judged(
    problem: _Problem,
    choice: Mapping[str, Any],
    round_: int,
    last: bool,
    map_fn,
    others: Mapping[str, Gains],
) -> tuple[dict, list[dict], list[dict], dict]:
    """One round's holdout of the choice and, where it passes the holdout (or in the last
    round), the falsification search: (holdout figures, close calls, the points it fails,
    the falsification). A round whose falsification runs may be the last: the ``others`` run
    on its sample first, while its points are prepared (the search's hundreds of points
    would push them out of each process's keep), and their figures join the holdout's."""
    cfg = problem.cfg
    held = holdout.run_holdout(
        cfg,
        {"suggestion": choice["x"]},
        map_fn=map_fn,
        round_=round_,
        near=problem.cons.tightened(problem.share),
        label="holdout" if round_ == 0 else f"holdout, refinement {round_}",
    )
    mine = held.get("suggestion") or {}
    close = mine.pop("near", [])[:MAX_CLOSE_CALLS]
    held["round"] = round_
    failures = list(mine.get("failures") or [])
    falsified: dict = {"evaluations": 0, "worst": [], "violations": [], "skipped": True}
    if choice["feasible"] and (last or not failures):
        held |= _holdout_of_others(cfg, others, round_, map_fn)
        falsified = falsification.falsify(
            cfg, choice["x"], map_fn=map_fn, starts=mine.get("highest") or []
        )
        if not failures:
            failures = [
                {
                    "kind": "setpoint",
                    "parameters": v["parameters"],
                    "reason": f"{v['constraint']} {v['value']:.3g} above {v['limit']:g}",
                }
                for v in falsified["violations"]
            ]
    return held, close, failures, falsified


def suggest(
    cfg: Config,
    ok: Sequence[Mapping[str, Any]],
    usable_ids: set[int],
    center: Gains,
    optima: Sequence[Gains],
    *,
    tested: Gains | None,
    map_fn: Callable | None = None,
) -> dict[str, Any]:
    """The robust suggestion beside the cluster centre and the tested controller, each with its
    checks on the DOE's scenarios and on the holdout.

    ``ok``: the scenarios that ran; ``usable_ids``: the feasible ones; ``center``: the cluster
    centre of the worst cases' optima; ``optima``: more starting sets; ``tested``: the tested
    controller's (kp, ti, td) when known. ``map_fn`` as for ``pipeline.summarize``. Returns the
    summary's "suggestion", "verification", "cluster_choice", "tested_checks", "holdout",
    "scheduling" and "comparison".
    """
    problem = _Problem(cfg, ok, usable_ids, map_fn or map)
    starts = candidate_sets(
        center, optima, list(problem.models.values()), problem.bounds, tested=tested
    )
    others: dict[str, Gains] = {"cluster": tuple(center)}
    if tested is not None:
        others["tested"] = tested
    choice, held, refinements, falsified = _refined(problem, starts, map_fn=map_fn, others=others)
    sets: dict[str, Gains] = {"suggestion": choice["x"], **others}
    # The sets beside it run on the same sample as the suggestion's last holdout (there
    # already unless that round ended without a falsification).
    round_ = held.pop("round", 0)
    missing = {k: v for k, v in others.items() if k not in held}
    held = held | _holdout_of_others(cfg, missing, round_, map_fn)
    with progress.stage(map_fn, "verification"):
        reports = _reports(problem, sets, held)
    sug = reports["suggestion"]
    sug.update(
        source=choice["source"],
        td_dropped=choice["td_dropped"],
        search=(
            "max-min of eta over the feasible scenarios under the constraints: the cluster "
            "centre, scenario optima, the tested controller, tuning-rule sets and a PI grid "
            "scored in one pass, then a bounded Nelder-Mead search of at most "
            f"{ROBUST_EVALUATIONS} sets on the penalised worst case"
        ),
        score=choice["worst_eta"],
        refinements=refinements,
    )
    sug.update(
        recommendation.decide(
            sug,
            feasible=choice["feasible"],
            cons=problem.cons,
            margin=recommendation.min_improvement(cfg),
            tested=reports.get("tested"),
            falsified=(falsified.get("violations") or [None])[0],
        )
    )
    return {
        "suggestion": sug,
        "verification": _verification(
            cfg.kpi.index,
            problem.runs([choice["x"]], list(problem.kpi_opt))[0],
            problem.kpi_opt,
            problem.kpi_tested,
            usable_ids,
            problem.cons,
        ),
        "cluster_choice": reports["cluster"],
        "tested_checks": reports.get("tested"),
        "holdout": held.get("suggestion"),
        "falsification": _falsification_summary(falsified),
        "scheduling": _scheduling(problem, choice),
        "comparison": [
            _comparison_row(label, reports[name])
            for name, label in (
                ("tested", "tested controller"),
                (
                    "suggestion",
                    "robust suggestion"
                    if sug["recommended"]
                    else "best set found (not recommended)",
                ),
                ("cluster", "cluster choice (paper)"),
            )
            if name in reports
        ],
    }


def _holdout_of_others(
    cfg: Config, others: Mapping[str, Gains], round_: int, map_fn: Callable | None
) -> dict[str, dict]:
    """The sets beside the suggestion (the tested controller, the cluster choice) on the
    sample of the holdout's round ``round_``."""
    if not others:
        return {}
    return holdout.run_holdout(
        cfg,
        others,
        map_fn=map_fn,
        round_=round_,
        label="holdout of the tested controller and the cluster choice",
    )


def _falsification_summary(found: Mapping[str, Any]) -> dict[str, Any]:
    """The summary's "falsification": {"evaluations", "budget", "seed", "n_infeasible",
    "worst": [{"constraint", "parameters", "value", "limit", "violated"}]}."""
    keys = ("evaluations", "budget", "seed", "n_infeasible", "worst", "skipped")
    return {k: found[k] for k in keys if k in found}


def _reports(problem: _Problem, sets: Mapping[str, Gains], held: Mapping[str, Any]) -> dict:
    """``set_report`` of each named set on every scenario that ran, with its holdout."""
    rows = dict(zip(sets, problem.runs(list(sets.values()), list(problem.kpi_opt)), strict=True))
    u_range = problem.pid.u_max - problem.pid.u_min
    out = {}
    for name, x in sets.items():
        out[name] = set_report(
            x,
            rows[name],
            problem.kpi_opt,
            problem.kpi_tested,
            set(problem.scored),
            problem.cons,
            problem.margins_for(x),
            u_range=u_range,
        )
        out[name]["holdout"] = held.get(name)
    return out


def _scheduling(problem: _Problem, choice: Mapping[str, Any]) -> dict[str, Any]:
    scored = problem.scored
    settings = (problem.cfg.data.get("suggestion") or {}).get("scheduling") or {}
    return scheduling.scheduling_hint(
        choice["evaluated"],
        choice["x"],
        {i: problem.by_index[i]["parameters"] for i in scored},
        {i: problem.kpi_opt[i] for i in scored},
        problem.cons,
        min_gain=float(settings.get("min_gain", 0.1)),
    )


def _verification(index, rows, kpi_opt, kpi_tested, usable_ids, cons) -> dict[str, Any]:
    """The suggestion on every scenario that ran (the summary's "verification")."""
    out = []
    for i in kpi_opt:
        row = rows.get(i) or {}
        after = row.get("kpi", math.inf)
        out.append(
            {
                "index": i,
                "feasible": i in usable_ids,
                "kpi_tested": kpi_tested[i],
                "kpi_suggested": after,
                "kpi_optimal": kpi_opt[i],
                "improvement": analysis.improvement(kpi_tested[i], after),
                "overshoot": row.get("overshoot"),
                "reversals_per_hour": row.get("reversals_per_hour"),
                "oscillating": row.get("oscillating"),
                "violations": violations(row, cons) if i in usable_ids else [],
            }
        )
    feasible = [r["improvement"] for r in out if r["feasible"]]
    return {
        "kpi": index,
        "scenarios": out,
        "mean_improvement": _mean(feasible),
        "median_improvement": _median(feasible),
        "mean_improvement_all": _mean([r["improvement"] for r in out]),
        "n_worse": sum(1 for r in out if r["improvement"] is not None and r["improvement"] < 0),
    }


def _median(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(vals)) if vals else None


def _comparison_row(label: str, report: Mapping[str, Any]) -> dict[str, Any]:
    """One row of the side-by-side table of the pages and the report."""
    checks, held = report["checks"], report.get("holdout") or {}
    m = checks["margins"]
    return {
        "set": label,
        "kp": report["kp"],
        "ti": report["ti"],
        "td": report["td"],
        "max_overshoot": checks["max_overshoot"],
        "max_reversals_per_hour": checks["max_reversals_per_hour"],
        "oscillating": checks["oscillating"],
        "min_gain_margin": m["min_gain_margin"],
        "min_phase_margin": m["min_phase_margin"],
        "max_ms": m["max_ms"],
        "constraints_met": report["constraints_met"],
        "holdout_n": held.get("n"),
        "holdout_pass": held.get("n_pass"),
        "holdout_pass_rate": (held["n_pass"] / held["n"]) if held.get("n") else None,
        "mean_improvement": report["mean_improvement"],
        "worst_eta": report["worst_eta"],
    }
