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
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from assessment import __version__, contract
from assessment.acceptance import verdicts as acceptance
from assessment.advice import analysis, checks, holdout, progress
from assessment.advice import suggestion as suggestion_module
from assessment.config.loading import Config, PidConfig, load_config
from assessment.doe import samplers as doe
from assessment.errors import ConfigError, ConfigIssue, LoopcheckError, SimulationError
from assessment.fmi import fmu
from assessment.loop import prepared
from assessment.loop.controller_fmu import open_controller_fmu
from assessment.loop.controllers import ConstantOutput, Controller
from assessment.loop.scenario import PreparedScenario, design_parameters
from assessment.reference import crosscheck, plant, tuning
from assessment.reference import search as reference


def plan(config: Mapping[str, Any] | str | Path) -> dict:
    """Validate the config and draw its scenarios.

    Returns {"config": the complete config, "parameter_names", "bounds": name -> [lo, hi],
    "scenarios": [{"index", "parameters": name -> value}], "seed", "version", "fmu_sha256",
    "warnings"}. Raises ConfigError for a config that cannot run.
    """
    cfg = check(config)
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


def check(config: Mapping[str, Any] | str | Path) -> Config:
    """The config, validated, and its FMU loaded, instantiated and initialised once in a child
    process (:func:`assessment.fmi.fmu.probe`): what ``validate`` checks and ``plan`` relies on.

    Raises ConfigError with every problem (the FMU's at /system/fmu or /system/model).
    """
    cfg = load_config(config)
    problem = fmu.probe(
        cfg.system.resolve_fmu(),
        fmi_type=cfg.system.fmi_type,
        parameters=dict(cfg.system.parameters),
        inputs=dict(cfg.system.inputs),
    )
    if problem is not None:
        where = "/system/fmu" if cfg.system.fmu_path is not None else "/system/model"
        raise ConfigError([ConfigIssue(problem.pointer or where, problem.message)])
    return cfg


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _config(config: Mapping[str, Any] | Config) -> Config:
    if isinstance(config, Config):
        return config
    # A worker runs many scenarios of one config: validate it once per process.
    return prepared.config_from_json(json.dumps(config, sort_keys=True))


def _skeleton(scenario: Mapping[str, Any]) -> dict[str, Any]:
    """The head of a part (a tested run, a reference) before its work: ok, no warnings yet."""
    return {
        "index": scenario["index"],
        "parameters": dict(scenario["parameters"]),
        "status": contract.OK,
        "error": None,
        "warnings": [],
    }


def _guarded(out: dict[str, Any], work) -> dict:
    """Run ``work(out)``; a failure marks ``out`` failed with its reason instead of raising."""
    try:
        work(out)
    except Exception as exc:  # noqa: BLE001 - one broken scenario must not stop the others
        out.update(status=contract.FAILED, error=contract.ScenarioError.of(exc).to_dict())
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
        out["start"] = {
            "u": p.start.u,
            "y": p.start.y,
            "action": p.action,
            "sense": p.start.sense,
            "steady": p.unsteady is None,
            "drift": p.start.drift,
            "swing": p.start.swing,
            "saturated": p.start_saturated,
            "r": p.r_before,
        }
        out["warnings"] = p.warnings  # kept should the run fail
        wrong = plant.action_mismatch(cfg, p)
        if wrong:
            raise SimulationError(wrong, code=plant.ACTION_MISMATCH)
        under_test = controller if controller is not None else tested_controller(cfg, p.h)
        traj = p.simulate(under_test)
        out["tested"] = {"kpis": p.kpis(traj), "trajectory": traj.to_dict()}
        out["warnings"] = p.warnings
        out["feasible"] = p.infeasible is None
        out["start_saturated"] = p.start_saturated
        out["infeasible_reason"] = p.infeasible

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
    """One scenario result from its tested run and its reference, with eta: the first part
    that failed makes it failed with that part's error."""
    cfg = _config(config)
    failed_part = next(
        (p for p in (tested, reference_part) if p is not None and p["status"] != contract.OK), None
    )
    warnings = list(dict.fromkeys(tested.get("warnings", [])))
    for w in (reference_part or {}).get("warnings", []):
        if w not in warnings:
            warnings.append(w)
    out = contract.ScenarioResult(
        index=tested["index"],
        parameters=dict(tested["parameters"]),
        status=contract.OK if failed_part is None else contract.FAILED,
        error=None
        if failed_part is None
        else contract.ScenarioError.from_dict(failed_part["error"]),
        warnings=warnings,
        tested=contract.TestedRun.from_dict(tested.get("tested")),
        reference=None if reference_part is None else reference_part.get("reference"),
        feasible=tested.get("feasible"),
        start_saturated=tested.get("start_saturated"),
        infeasible_reason=tested.get("infeasible_reason"),
        start=contract.Start.from_dict(tested.get("start")),
    )
    if out.ok and out.tested and out.reference:
        index = cfg.kpi.index
        eta = analysis.eta(out.reference["kpis"][index], out.tested.kpis[index])
        out = dataclasses.replace(out, eta=eta)
    return jsonable(out.to_dict())


def tested_controller(cfg: Config, h: float) -> PidConfig | Controller:
    """The controller under test as the config describes it: a built-in PID's parameters, or
    an opened controller FMU. An external controller has to be supplied by the caller."""
    if cfg.controller_type == "pid":
        return cfg.pid()
    if cfg.controller_type == "fmu":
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
    objective = reference.scenario_objective(prep)
    gains = tested_gains(cfg)
    hints = [gains] if gains is not None and gains[1] is not None else []
    fit, tests = None, 0
    if ref.method != "differential-evolution":
        fit, tests = identify_plant(prep)
        if fit.reliable:
            hints += list(tuning.rule_gains(fit.model).values())
    found = reference.optimize_reference(
        objective,
        bounds={"kp": ref.kp, "ti": ref.ti, "td": ref.td},
        method=ref.method,
        max_evaluations=ref.max_evaluations - tests,
        seed=ref.seed + seed_offset,
        hints=hints,
        kp_edge=prep.kick_edge(),
        abandon=True,
        budget_in_windows=BUDGET_IN_WINDOWS,
        stall=ref.stall_windows,
    )
    return dataclasses.replace(
        found, nfev=found.nfev + tests, plant_model=fit.to_dict() if fit else None
    )


#: The reference's budget counts simulated windows (an abandoned run costs its share), so what
#: early abandonment saves buys further search points.
BUDGET_IN_WINDOWS = True


def identify_plant(prep: PreparedScenario) -> tuple[tuning.PlantFit, int]:
    """The FOPDT model of the plant at the scenario's start from an open-loop step test, or why
    none is trusted, and the simulations it took: one, and one more for the plant's own motion
    (the output held where it was) when the start is not steady."""
    try:
        trajectory, du = prep.step_test()
        free = None
        if prep.unsteady:
            free = prep.simulate(ConstantOutput(prep.start.u), record=False).y
    except SimulationError as exc:
        return tuning.PlantFit(None, f"the step test failed: {exc.message}"), 1
    searched = math.isfinite(prep.start.y_span[0])  # else the sense was not looked for
    fit = tuning.identify_step_response(
        trajectory.t, trajectory.y, du, y_free=free, sense=prep.start.sense if searched else None
    )
    return fit, 1 if free is None else 2


def summarize(
    config: Mapping[str, Any] | Config,
    results: Sequence[Mapping[str, Any]],
    *,
    map_fn: Callable | None = None,
) -> dict:
    """Worst cases, the cluster of their optimal parameters, a suggested PID and its verification.

    Scenarios whose setpoints the plant cannot hold at all (``feasible`` false: no controller
    can reach them) are counted and shown, but left out of the eta statistics, the worst cases
    and the choice of the suggestion. Scenarios that start saturated (the initial setpoint out
    of reach, the window's reachable: ``start_saturated``) count like any other; the summary
    lists them.

    The suggestion must serve every operating point, not one: ``assessment.advice.suggestion`` picks
    the set with the largest worst-case eta over the feasible scenarios that meets the
    constraints of ``suggestion.constraints`` on each, keeps the cluster centre (the paper's
    choice) and the tested controller beside it with their own checks, and re-simulates all
    three on the holdout sample (``assessment.advice.holdout``). The verification re-simulates the
    suggestion on every scenario and reports the improvement 1 - KPI_suggested / KPI_tested,
    its mean over the feasible scenarios and over all.

    ``map_fn`` (like the builtin map, the default) spreads the re-simulations over scenarios,
    e.g. a process pool's map. It is called as ``map_fn(fn, configs, parameters, candidates,
    starts)`` with ``fn`` ``evaluate_candidates``, ``checks.evaluate_checks`` or ``checks.evaluate_point``: the second iterable, a scenario's parameters as JSON
    with sorted keys, names the scenario, so a pool can send it to the process that has it
    prepared.
    """
    cfg = _config(config)
    results = sorted(results, key=lambda s: s["index"])
    # Other scenarios' optima may beat a reference: those references (and etas) are replaced
    # in ``results`` before anything is derived from them.
    cross_kpi = crosscheck.cross_check(
        cfg, results, evaluate=evaluate_candidates, polish=polish_candidate, map_fn=map_fn
    )
    summary = _counted(cfg, results, cross_kpi)
    usable_ids = {s["index"] for s in results if _usable(s)}
    if usable_ids:
        _suggest_into(summary, cfg, results, usable_ids, map_fn)
        _keep_suggested_runs(cfg, results, summary.suggestion, map_fn)
    _accept_into(summary, cfg, results)
    return jsonable(summary.to_dict())


def _accept_into(
    summary: contract.Summary, cfg: Config, results: Sequence[Mapping[str, Any]]
) -> None:
    """The verdicts of the config's acceptance criteria (``assessment.acceptance.verdicts``)
    as the summary's ``acceptance``, where the results carry the tested runs' trajectories
    (the web app, whose summary reads the scenarios without them, judges them from the stored
    time series)."""
    criteria = cfg.data.get("acceptance")
    ran = [s for s in results if s["status"] == contract.OK]
    if criteria and ran and all((s.get("tested") or {}).get("trajectory") for s in ran):
        summary.parts["acceptance"] = acceptance.assess(
            criteria, cfg.to_dict(), results, y_unit=summary.units.get("y", "")
        )


def _keep_suggested_runs(
    cfg: Config,
    results: Sequence[Mapping[str, Any]],
    suggestion: Mapping[str, Any] | None,
    map_fn: Callable | None,
) -> None:
    """The recommended set's run on every scenario that ran, kept in ``results`` as each
    scenario's "suggested" = {"kp", "ti", "td", "trajectory"} (its time series gain
    suggested_y and suggested_u). A set that is not recommended leaves no such runs: nothing
    calls it suggested."""
    if not suggestion or not suggestion.get("recommended"):
        return
    x = [suggestion["kp"], suggestion["ti"], suggestion["td"]]
    ok = [s for s in results if s["status"] == contract.OK]
    text = json.dumps(cfg.to_dict(), sort_keys=True)
    with progress.stage(map_fn, "runs of the suggestion", len(ok)):
        runs = (map_fn or map)(
            checks.recorded_runs,
            [text] * len(ok),
            [json.dumps(s["parameters"], sort_keys=True) for s in ok],
            [[x]] * len(ok),
            [(s.get("start") or {}).get("u") for s in ok],
        )
    for s, (trajectory,) in zip(ok, runs, strict=True):
        if trajectory is not None:
            s["suggested"] = {"kp": x[0], "ti": x[1], "td": x[2], "trajectory": trajectory}


def _usable(s: Mapping[str, Any]) -> bool:
    """A scenario that ran and whose setpoints the plant can hold: it counts in eta."""
    return s["status"] == contract.OK and s.get("feasible") is not False


def _counted(cfg: Config, results: Sequence[Mapping[str, Any]], cross_kpi: Any) -> contract.Summary:
    """The summary's counts, eta statistics, warnings and units, before any suggestion."""
    ok = [s for s in results if s["status"] == contract.OK]
    usable = [s for s in ok if _usable(s)]
    saturated = [s["index"] for s in usable if s.get("start_saturated")]
    return contract.Summary(
        n_scenarios=len(results),
        n_ok=len(ok),
        n_failed=len(results) - len(ok),
        n_infeasible=len(ok) - len(usable),
        failed=[
            {"index": s["index"], "error": s["error"]}
            for s in results
            if s["status"] != contract.OK
        ],
        infeasible=[s["index"] for s in ok if not _usable(s)],
        n_start_saturated=len(saturated),
        start_saturated=saturated,
        kpi=cfg.kpi.index,
        eta=_stats([s["eta"] for s in usable if s["eta"] is not None]),
        cross_kpi=cross_kpi,
        warnings=plant.run_warnings(cfg, results) + holdout.horizon_notes(cfg),
        units=plant.units(cfg),
    )


def _suggest_into(
    summary: contract.Summary,
    cfg: Config,
    results: Sequence[Mapping[str, Any]],
    usable_ids: set[int],
    map_fn: Callable | None,
) -> None:
    """The worst cases, the cluster of their optima, the suggestion and its checks and
    verification, into ``summary``."""
    index = cfg.kpi.index
    wc = cfg.kpi.worst_cases
    etas = [s["eta"] if s["index"] in usable_ids else None for s in results]
    worst_pos = analysis.select_worst_cases(etas, count=wc.count, eta_below=wc.eta_below)
    summary.worst_cases = [results[i]["index"] for i in worst_pos]
    optima = np.array(
        [[results[i]["reference"][k] for k in ("kp", "ti", "td")] for i in worst_pos], dtype=float
    )
    cluster = analysis.cluster_parameters(optima, indices=summary.worst_cases)
    summary.cluster = cluster.to_dict()

    ok = [s for s in results if s["status"] == contract.OK]
    usable = [s for s in ok if s["index"] in usable_ids]
    center = (cluster.kp, cluster.ti, cluster.td)
    eta_by_index = {s["index"]: s["eta"] for s in usable}
    scored_ids = [s["index"] for s in usable if s["reference"]["kpis"][index]]
    starts = _candidates(
        center, summary.worst_cases, scored_ids, results_by_index(ok), eta_by_index
    )
    parts = suggestion_module.suggest(
        cfg, ok, usable_ids, center, starts[1:], tested=tested_gains(cfg), map_fn=map_fn
    )
    summary.suggestion = parts.pop("suggestion")
    summary.verification = parts.pop("verification")
    summary.parts.update(parts)
    summary.verification["worst_case_mean_improvement"] = _mean(
        [
            r["improvement"]
            for r in summary.verification["scenarios"]
            if r["index"] in summary.worst_cases
        ]
    )


def failed_result(scenario: Mapping[str, Any], error: LoopcheckError) -> dict:
    """The result of a scenario that could not run: status "failed" and ``error``'s reason
    (:func:`assessment.contract.failed_result`)."""
    return contract.failed_result(scenario, error)


def summary_without_suggestion(
    config: Mapping[str, Any] | Config, results: Sequence[Mapping[str, Any]], error: LoopcheckError
) -> dict:
    """The summary when the suggestion's re-simulations could not run (their process crashed,
    hung or exceeded a limit): counts and eta statistics, no suggestion, and why."""
    unusable = [{**s, "feasible": False} for s in results]  # no re-simulation without one
    summary = contract.Summary.from_dict(summarize(config, unusable))
    ok = [s for s in results if s["status"] == contract.OK]
    usable = [s for s in ok if _usable(s)]
    summary.n_infeasible = len(ok) - len(usable)
    summary.infeasible = [s["index"] for s in ok if not _usable(s)]
    summary.eta = _stats([s["eta"] for s in usable if s["eta"] is not None])
    summary.suggestion_error = contract.ScenarioError.of(error)
    summary.parts.pop("acceptance", None)  # judged on scenarios marked infeasible above
    _accept_into(summary, _config(config), results)
    return jsonable(summary.to_dict())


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

    sources = crosscheck.candidate_sources(worst, scored_ids, eta_by_index, MAX_CANDIDATES - 1)
    out = [center] + [crosscheck.optimum_of(by_index[i]) for i in sources]
    return list(dict.fromkeys(out))[:MAX_CANDIDATES]


def prepare(cfg: Config, parameters: Mapping[str, float]) -> PreparedScenario:
    """The prepared scenario, kept per process (``assessment.loop.prepared``): a worker that ran a
    scenario verifies the suggestion on it without running its initialization again."""
    return prepared.prepare(cfg, parameters)


def evaluate_candidates(
    config_json: str,
    parameters_json: str,
    candidates: Sequence[Sequence[float]],
    u_start: float | None = None,
    limit: float | None = None,
) -> list[float]:
    """The index KPI of each (kp, ti, td) on one scenario; inf where the run fails.

    The scenario is prepared once per process and kept, so repeated calls (a polish) cost one
    simulation per candidate; ``u_start``, the steady output its first run found, spares a
    process that did not run it the search for the start state. With a ``limit``, a run whose
    KPI exceeds it stops early and gives a ``kpi.Partial`` (a lower bound above the limit).
    """
    try:
        prep = prepared.prepared(config_json, parameters_json, u_start)
    except LoopcheckError:
        return [math.inf] * len(candidates)
    cfg = prep.cfg
    out = []
    for x in candidates:
        try:
            out.append(prep.index_value(cfg.reference_pid(*x), limit=limit))
        except SimulationError:
            out.append(math.inf)
    return out


def polish_candidate(
    config_json: str,
    parameters_json: str,
    start: Sequence[float],
    u_start: float | None = None,
    budget: int | None = None,
) -> dict | None:
    """The cross-check's polish from ``start`` (kp, ti, td) on one scenario in ``budget``
    simulations, prepared once per process as in ``evaluate_candidates``: a reference dict (see
    ``crosscheck.polish_on``), or None if the scenario cannot be prepared."""
    try:
        prep = prepared.prepared(config_json, parameters_json, u_start)
        return jsonable(crosscheck.polish_on(prep, start, budget=budget))
    except LoopcheckError:
        return None


def results_by_index(results: Sequence[Mapping[str, Any]]) -> dict[int, Mapping[str, Any]]:
    return {s["index"]: s for s in results}


def _mean(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(vals)) if vals else None


def _median(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(vals)) if vals else None


def _stats(values: Sequence[float]) -> contract.EtaStats:
    if not values:
        return contract.EtaStats()
    a = np.asarray(values, dtype=float)
    return contract.EtaStats(
        mean=float(a.mean()), median=float(np.median(a)), min=float(a.min()), max=float(a.max())
    )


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
