"""The method in three pure functions whose inputs and outputs are JSON.

``plan(config)`` draws the scenarios (DOE); ``run_scenario(config, scenario)`` runs the tested
controller and optimises the reference PID on one scenario; ``summarize(config, results)`` finds
the worst cases, suggests parameters and verifies them by re-simulation. The command line runs
them in a process pool, the web app as Celery tasks; neither adds rules of its own.

A scenario that fails is returned with status "failed" and the reason; it never raises, so the
other scenarios complete.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from assessment import __version__, analysis, doe, reference, tuning
from assessment.config import Config, PidConfig, load_config
from assessment.controllers import Controller
from assessment.errors import LoopcheckError, SimulationError
from assessment.scenario import PreparedScenario, design_parameters


def plan(config: Mapping[str, Any] | str | Path) -> dict:
    """Validate the config and draw its scenarios.

    Returns {"config": the complete config, "parameter_names", "bounds": name -> [lo, hi],
    "scenarios": [{"index", "parameters": name -> value}], "seed", "version", "fmu_sha256",
    "warnings"}. Raises ConfigError for a config that cannot run.
    """
    cfg = load_config(config)
    dims = design_parameters(cfg)
    warnings = []
    if dims:
        bounds = np.array([[p.lo, p.hi] for p in dims], dtype=float)
        points = doe.sample(cfg.doe.method, cfg.doe.n_scenarios, bounds, cfg.doe.seed)
        if len(points) < cfg.doe.n_scenarios:
            warnings.append(
                f"the {cfg.doe.method} design gives {len(points)} scenarios, not "
                f"{cfg.doe.n_scenarios}"
            )
    else:
        points = np.zeros((1, 0))
        warnings.append("no function parameter is a range: a single scenario is run")
    scenarios = [
        {"index": i, "parameters": {p.name: float(x[j]) for j, p in enumerate(dims)}}
        for i, x in enumerate(points)
    ]
    return {
        "config": cfg.to_dict(),
        "parameter_names": [p.name for p in dims],
        "bounds": {p.name: [p.lo, p.hi] for p in dims},
        "scenarios": scenarios,
        "seed": cfg.doe.seed,
        "version": __version__,
        "fmu_sha256": file_sha256(cfg.system.resolve_fmu()),
        "warnings": warnings,
    }


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@lru_cache(maxsize=8)
def _config_from_json(text: str) -> Config:
    return load_config(json.loads(text), check_model=False)


def _config(config: Mapping[str, Any] | Config) -> Config:
    if isinstance(config, Config):
        return config
    # A worker runs many scenarios of one config: validate it once per process.
    return _config_from_json(json.dumps(config, sort_keys=True))


def _skeleton(scenario: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "index": scenario["index"],
        "parameters": dict(scenario["parameters"]),
        "status": "ok",
        "error": None,
        "warnings": [],
    }


def _guarded(out: dict[str, Any], work) -> dict:
    """Run ``work(out)``; a failure marks ``out`` failed with its reason instead of raising."""
    try:
        work(out)
    except LoopcheckError as exc:
        out.update(status="failed", error={"code": exc.code, "message": exc.message})
    except Exception as exc:  # noqa: BLE001 - one broken scenario must not stop the others
        out.update(
            status="failed",
            error={"code": "internal_error", "message": f"{type(exc).__name__}: {exc}"},
        )
    return jsonable(out)


def run_scenario(
    config: Mapping[str, Any] | Config,
    scenario: Mapping[str, Any],
    *,
    controller: Controller | None = None,
) -> dict:
    """The tested run and the optimal reference of one scenario, with KPIs and eta.

    ``config`` is the complete config of ``plan``; ``scenario`` one of its scenarios;
    ``controller`` the controller under test when the caller supplies it (a live external
    controller); otherwise it is built from the config.
    """
    cfg = _config(config)
    shared: dict[str, PreparedScenario] = {}

    def get_ready(out: dict[str, Any]) -> None:
        shared["prep"] = prepare(cfg, scenario["parameters"])

    ready = _guarded(_skeleton(scenario), get_ready)
    if ready["status"] != "ok":
        return combine(cfg, ready, None)
    # The tested run and the reference start from the same prepared state: prepare once.
    tested = run_tested(cfg, scenario, controller=controller, prep=shared["prep"])
    if tested["status"] != "ok":
        return combine(cfg, tested, None)
    return combine(cfg, tested, run_reference(cfg, scenario, prep=shared["prep"]))


def run_tested(
    config: Mapping[str, Any] | Config,
    scenario: Mapping[str, Any],
    *,
    controller: Controller | None = None,
    prep: PreparedScenario | None = None,
) -> dict:
    """The controller under test on one scenario: {"index", "parameters", "status", "error",
    "warnings", "tested": {"kpis", "trajectory"}}."""
    cfg = _config(config)

    def work(out: dict[str, Any]) -> None:
        p = prep or prepare(cfg, scenario["parameters"])
        under_test = controller if controller is not None else tested_controller(cfg, p.h)
        traj = p.simulate(under_test)
        out["tested"] = {"kpis": p.kpis(traj), "trajectory": traj.to_dict()}
        out["warnings"] = p.warnings
        out["feasible"] = p.infeasible is None
        out["infeasible_reason"] = p.infeasible
        out["start"] = {"u": p.start.u, "y": p.start.y, "r": p.r_before}

    return _guarded(_skeleton(scenario), work)


def run_reference(
    config: Mapping[str, Any] | Config,
    scenario: Mapping[str, Any],
    *,
    prep: PreparedScenario | None = None,
) -> dict:
    """The optimal reference PID of one scenario (eq. 4): {"index", "parameters", "status",
    "error", "warnings", "reference": {"kp", "ti", "td", "fun", "nfev", "success", "message",
    "on_bound", "kpis", "trajectory"}}."""
    cfg = _config(config)

    def work(out: dict[str, Any]) -> None:
        p = prep or prepare(cfg, scenario["parameters"])
        ref = optimize_scenario(cfg, p, seed_offset=int(scenario["index"]))
        best = p.simulate(cfg.reference_pid(*ref.x))
        out["reference"] = {**ref.to_dict(), "kpis": p.kpis(best), "trajectory": best.to_dict()}
        out["warnings"] = p.warnings
        if ref.on_bound:
            out["warnings"].append(
                "the optimal reference sits on the bound(s) "
                + ", ".join(ref.on_bound)
                + ": the reference bounds may be too tight"
            )

    return _guarded(_skeleton(scenario), work)


def combine(
    config: Mapping[str, Any] | Config,
    tested: Mapping[str, Any],
    reference_part: Mapping[str, Any] | None,
) -> dict:
    """One scenario result from its tested run and its reference, with eta."""
    cfg = _config(config)
    out = {**_skeleton(tested), "tested": tested.get("tested"), "reference": None, "eta": None}
    out["feasible"] = tested.get("feasible")
    out["infeasible_reason"] = tested.get("infeasible_reason")
    out["start"] = tested.get("start")
    out["warnings"] = list(dict.fromkeys(tested.get("warnings", [])))
    for part in (tested, reference_part):
        if part is not None and part["status"] != "ok":
            out.update(status="failed", error=part["error"])
            break
    if reference_part is not None:
        out["reference"] = reference_part.get("reference")
        for w in reference_part.get("warnings", []):
            if w not in out["warnings"]:
                out["warnings"].append(w)
    if out["status"] == "ok" and out["tested"] and out["reference"]:
        index = cfg.kpi.index
        out["eta"] = analysis.eta(out["reference"]["kpis"][index], out["tested"]["kpis"][index])
    return jsonable(out)


def tested_controller(cfg: Config, h: float) -> PidConfig | Controller:
    """The controller under test as the config describes it: a built-in PID's parameters, or
    an opened controller FMU. An external controller has to be supplied by the caller."""
    if cfg.controller_type == "pid":
        return cfg.pid()
    if cfg.controller_type == "fmu":
        from assessment.controller_fmu import open_controller_fmu

        return open_controller_fmu(cfg, h=h)
    raise SimulationError(
        "an external controller is tested in a live session: start the assessment from the web "
        "app or the API, where the controller connects over HTTP",
        code="controller_needs_session",
    )


def tested_gains(cfg: Config) -> tuple[float, float | None, float] | None:
    """(Kp, Ti, Td) of the controller under test where they are known: a built-in PID, or a
    controller FMU parameterised in vendor terms (Xp, Tn, Tv as the bundled PID takes them)."""
    c = cfg.controller
    if cfg.controller_type == "pid":
        return float(c["kp"]), (None if c.get("ti") is None else float(c["ti"])), float(c["td"])
    params = c.get("parameters") or {}
    if cfg.controller_type == "fmu" and "Xp" in params and "Tn" in params:
        xp, tn = float(params["Xp"]), float(params["Tn"])
        if xp > 0:  # the bundled PID's band is in K per 100 % of output
            return 100.0 / xp, (tn if tn > 0 else None), float(params.get("Tv", 0.0))
    return None


def optimize_scenario(
    cfg: Config, prep: PreparedScenario, *, seed_offset: int = 0
) -> reference.OptimizationResult:
    """The reference PID of one prepared scenario (eq. 4), seeded per scenario.

    The local searches start from the tested controller and from tuning-rule gains of the
    plant's FOPDT model, which one open-loop step test (one simulation of the budget) gives;
    ``plant_model`` of the result holds that model.
    """
    ref = cfg.simulation.reference

    def objective(kp: float, ti: float, td: float) -> float:
        try:
            return prep.index_value(cfg.reference_pid(kp, ti, td))
        except SimulationError:
            return math.inf  # a gain set that crashes the model is simply a bad one

    gains = tested_gains(cfg)
    hints = [gains] if gains is not None and gains[1] is not None else []
    model, tests = None, 0
    if ref.method != "differential-evolution":
        model, tests = identify_plant(prep), 1
        if model is not None:
            hints += list(tuning.rule_gains(model).values())
    found = reference.optimize_reference(
        objective,
        bounds={"kp": ref.kp, "ti": ref.ti, "td": ref.td},
        method=ref.method,
        max_evaluations=ref.max_evaluations - tests,
        seed=ref.seed + seed_offset,
        hints=hints,
        kp_edge=prep.kick_edge(),
    )
    return dataclasses.replace(
        found, nfev=found.nfev + tests, plant_model=model.to_dict() if model else None
    )


def identify_plant(prep: PreparedScenario) -> tuning.FopdtModel | None:
    """The FOPDT model of the plant at the scenario's start, from an open-loop step test; None
    if the test fails or the response does not fit."""
    try:
        trajectory, du = prep.step_test()
    except SimulationError:
        return None
    return tuning.fit_step_response(trajectory.t, trajectory.y, du)


def summarize(
    config: Mapping[str, Any] | Config,
    results: Sequence[Mapping[str, Any]],
    *,
    map_fn: Callable | None = None,
) -> dict:
    """Worst cases, the cluster of their optimal parameters, a suggested PID and its verification.

    Scenarios whose setpoints the plant cannot hold at all (``feasible`` false: no controller
    can reach them) are counted and shown, but left out of the eta statistics, the worst cases
    and the choice of the suggestion.

    The suggestion must serve every operating point, not one: among the cluster centre and the
    optimum of every scenario, it is the parameter set with the lowest geometric mean of
    KPI / KPI_opt over the feasible scenarios, polished by a short Nelder-Mead search on that
    same mean. Td is then set to 0 where that raises the mean by less than ``kpi.td_tolerance``.
    The verification re-simulates the suggestion on every scenario and reports the improvement
    1 - KPI_suggested / KPI_tested, its mean over the feasible scenarios and over all.

    ``map_fn`` (like the builtin map, the default) spreads the re-simulations over scenarios,
    e.g. a process pool's map. It is called as ``map_fn(evaluate_candidates, configs,
    parameters, candidates, starts)``: the second iterable, a scenario's parameters as JSON
    with sorted keys, names the scenario, so a pool can send it to the process that has it
    prepared.
    """
    cfg = _config(config)
    index = cfg.kpi.index
    results = sorted(results, key=lambda s: s["index"])
    ok = [s for s in results if s["status"] == "ok"]
    usable = [s for s in ok if s.get("feasible") is not False]
    usable_ids = {s["index"] for s in usable}
    etas = [s["eta"] if s["index"] in usable_ids else None for s in results]
    summary: dict[str, Any] = {
        "n_scenarios": len(results),
        "n_ok": len(ok),
        "n_failed": len(results) - len(ok),
        "n_infeasible": len(ok) - len(usable),
        "failed": [
            {"index": s["index"], "error": s["error"]} for s in results if s["status"] != "ok"
        ],
        "infeasible": [s["index"] for s in ok if s["index"] not in usable_ids],
        "kpi": index,
        "eta": _stats([e for e in etas if e is not None]),
        "worst_cases": [],
        "cluster": None,
        "suggestion": None,
        "verification": None,
    }
    if not usable:
        return jsonable(summary)
    wc = cfg.kpi.worst_cases
    worst_pos = analysis.select_worst_cases(etas, count=wc.count, eta_below=wc.eta_below)
    summary["worst_cases"] = [results[i]["index"] for i in worst_pos]
    optima = np.array(
        [[results[i]["reference"][k] for k in ("kp", "ti", "td")] for i in worst_pos], dtype=float
    )
    cluster = analysis.cluster_parameters(optima, indices=summary["worst_cases"])
    summary["cluster"] = cluster.to_dict()

    by_index = results_by_index(ok)
    kpi_opt = {s["index"]: s["reference"]["kpis"][index] for s in ok}
    scored_ids = [i for i in kpi_opt if i in usable_ids and kpi_opt[i]]
    config_json = json.dumps(cfg.to_dict(), sort_keys=True)
    mapper = map_fn or map

    def values_of(x: Sequence[float], ids: Sequence[int]) -> dict[int, float]:
        return {i: v[0] for i, v in values_of_many([x], ids).items()}

    def values_of_many(xs: Sequence[Sequence[float]], ids: Sequence[int]) -> dict[int, list[float]]:
        params = [json.dumps(by_index[i]["parameters"], sort_keys=True) for i in ids]
        starts = [(by_index[i].get("start") or {}).get("u") for i in ids]
        n = len(ids)
        rows = mapper(evaluate_candidates, [config_json] * n, params, [list(xs)] * n, starts)
        return dict(zip(ids, rows, strict=True))

    def score(x: Sequence[float]) -> float:
        return _geometric_ratio(values_of(x, scored_ids), kpi_opt)

    ref = cfg.simulation.reference
    center = (cluster.kp, cluster.ti, cluster.td)
    eta_by_index = {s["index"]: s["eta"] for s in usable}
    candidates = _candidates(center, summary["worst_cases"], scored_ids, by_index, eta_by_index)
    # One pass over the scenarios scores every candidate (one task per scenario in a pool).
    table = values_of_many(candidates, scored_ids)
    scores = [
        (_geometric_ratio({i: table[i][j] for i in table}, kpi_opt), x)
        for j, x in enumerate(candidates)
    ]
    best_score, best_x = min(scores, key=lambda item: item[0])
    polish = reference.optimize_reference(
        lambda kp, ti, td: score((kp, ti, td)),
        bounds={"kp": ref.kp, "ti": ref.ti, "td": ref.td},
        method="nelder-mead",
        max_evaluations=SUGGESTION_POLISH_EVALUATIONS,
        seed=ref.seed,
        hints=[best_x],
    )
    source = "cluster centre" if best_x == center else "optimum of a scenario"
    if polish.fun < best_score:
        best_score, best_x, source = polish.fun, polish.x, f"{source}, polished"
    kp, ti, td = (float(v) for v in best_x)
    td_dropped = False
    if td > 0 and score((kp, ti, 0.0)) <= best_score * (1 + cfg.kpi.td_tolerance):
        td, td_dropped = 0.0, True
    pid = cfg.reference_pid(kp, ti, td)
    summary["suggestion"] = {
        "kp": kp,
        "ti": ti,
        "td": td,
        "td_dropped": td_dropped,
        "source": source,
        "score": best_score,
        "vendor": analysis.vendor_terms(kp, ti, td, u_range=pid.u_max - pid.u_min),
    }
    final = values_of((kp, ti, td), list(kpi_opt))
    rows = []
    for i in kpi_opt:
        before = by_index[i]["tested"]["kpis"][index]
        rows.append(
            {
                "index": i,
                "feasible": i in usable_ids,
                "kpi_tested": before,
                "kpi_suggested": final[i],
                "kpi_optimal": kpi_opt[i],
                "improvement": analysis.improvement(before, final[i]),
            }
        )
    summary["verification"] = {
        "kpi": index,
        "scenarios": rows,
        "mean_improvement": _mean([r["improvement"] for r in rows if r["feasible"]]),
        "median_improvement": _median([r["improvement"] for r in rows if r["feasible"]]),
        "mean_improvement_all": _mean([r["improvement"] for r in rows]),
        "worst_case_mean_improvement": _mean(
            [r["improvement"] for r in rows if r["index"] in summary["worst_cases"]]
        ),
        "n_worse": sum(1 for r in rows if r["improvement"] is not None and r["improvement"] < 0),
    }
    return jsonable(summary)


#: At most this many parameter sets compete for the suggestion (each costs one run per scenario).
MAX_CANDIDATES = 12


def _candidates(
    center: tuple[float, float, float],
    worst: Sequence[int],
    scored_ids: Sequence[int],
    by_index: Mapping[int, Mapping[str, Any]],
    eta_by_index: Mapping[int, float | None],
) -> list[tuple[float, ...]]:
    """The cluster centre, the worst cases' optima, then optima spread evenly over the other
    scenarios ordered by eta, ``MAX_CANDIDATES`` at most (scoring them all is quadratic)."""

    def optimum(i: int) -> tuple[float, ...]:
        return tuple(float(by_index[i]["reference"][k]) for k in ("kp", "ti", "td"))

    out = [center] + [optimum(i) for i in worst if i in scored_ids]
    rest = sorted(
        (i for i in scored_ids if i not in worst), key=lambda i: (eta_by_index.get(i) or 0.0, i)
    )
    room = max(0, MAX_CANDIDATES - len(out))
    if rest and room:
        picks = np.unique(np.linspace(0, len(rest) - 1, min(room, len(rest))).round().astype(int))
        out += [optimum(rest[k]) for k in picks]
    return list(dict.fromkeys(out))[:MAX_CANDIDATES]


def _geometric_ratio(values: Mapping[int, float], kpi_opt: Mapping[int, float]) -> float:
    """Geometric mean of KPI / KPI_opt over the scenarios in ``values`` (inf when empty)."""
    if not values:
        return math.inf
    logs = [math.log(max(values[i], 1e-300) / kpi_opt[i]) for i in values]
    return math.exp(float(np.mean(logs)))


#: Prepared scenarios kept per process, most recently used last (see ``prepare``).
_PREPARED: OrderedDict[tuple[str, str], PreparedScenario] = OrderedDict()
_PREPARED_MAX = 256


def _prepared(
    config_json: str, parameters_json: str, u_start: float | None = None
) -> PreparedScenario:
    key = (config_json, parameters_json)
    prep = _PREPARED.get(key)
    if prep is None:
        cfg = _config_from_json(config_json)
        prep = PreparedScenario(cfg, json.loads(parameters_json), u_start=u_start)
        _PREPARED[key] = prep
        if len(_PREPARED) > _PREPARED_MAX:
            _PREPARED.popitem(last=False)
    _PREPARED.move_to_end(key)
    return prep


def prepare(cfg: Config, parameters: Mapping[str, float]) -> PreparedScenario:
    """The prepared scenario, kept per process: a worker that ran a scenario verifies the
    suggestion on it without running its initialization again."""
    return _prepared(
        json.dumps(cfg.to_dict(), sort_keys=True), json.dumps(dict(parameters), sort_keys=True)
    )


def evaluate_candidates(
    config_json: str,
    parameters_json: str,
    candidates: Sequence[Sequence[float]],
    u_start: float | None = None,
) -> list[float]:
    """The index KPI of each (kp, ti, td) on one scenario; inf where the run fails.

    The scenario is prepared once per process and kept, so repeated calls (a polish) cost one
    simulation per candidate; ``u_start``, the steady output its first run found, spares a
    process that did not run it the search for the start state.
    """
    try:
        prep = _prepared(config_json, parameters_json, u_start)
    except LoopcheckError:
        return [math.inf] * len(candidates)
    cfg = prep.cfg
    out = []
    for x in candidates:
        try:
            out.append(prep.index_value(cfg.reference_pid(*x)))
        except SimulationError:
            out.append(math.inf)
    return out


#: Evaluations of the suggestion's polish; each one simulates every feasible scenario.
SUGGESTION_POLISH_EVALUATIONS = 30


def results_by_index(results: Sequence[Mapping[str, Any]]) -> dict[int, Mapping[str, Any]]:
    return {s["index"]: s for s in results}


def _mean(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(vals)) if vals else None


def _median(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(vals)) if vals else None


def _stats(values: Sequence[float]) -> dict[str, float | None]:
    if not values:
        return {"mean": None, "median": None, "min": None, "max": None}
    a = np.asarray(values, dtype=float)
    return {
        "mean": float(a.mean()),
        "median": float(np.median(a)),
        "min": float(a.min()),
        "max": float(a.max()),
    }


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars and arrays made plain and NaN/inf made null (JSON has none)."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return [jsonable(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
