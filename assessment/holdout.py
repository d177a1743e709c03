"""The holdout: parameter sets re-simulated on a second, independent sample of the envelope.

The DOE's scenarios vary only what its design names; the holdout varies more and runs longer:

- the DOE's own ranges (setpoint, disturbances), sampled afresh by LHS with another seed (the
  DOE seed + 1 unless ``suggestion.holdout.seed`` says otherwise);
- the inputs the DOE holds constant, over the ranges of ``suggestion.holdout.inputs``: each such
  input becomes a constant disturbance whose value is a dimension of the sample;
- a share (``disturbance_steps``) of the points steps the DOE's constant disturbances instead of
  the setpoint: the setpoint holds at a value sampled from the range of its final value, and
  each disturbance steps from one sampled value to another at the initialization time (load
  rejection);
- a window after the step of ``time_factor`` times the simulation time.

Every point runs each parameter set through ``checks.evaluate_point`` (the same map_fn as
the verification, so workers share the work); a point passes for a set when its run meets the
constraints (overshoot only where the setpoint steps). Points whose setpoints the plant cannot
hold at all are counted apart, as in the DOE. Up to ``MAX_ROUNDS`` samples are drawn until at
least ``n_points`` feasible points have run.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from assessment import checks, doe, horizon
from assessment.config import Config, load_config
from assessment.scenario import design_parameters

#: Samples drawn at most to collect ``n_points`` feasible points.
MAX_ROUNDS = 3


def holdout_settings(cfg: Config) -> dict[str, Any]:
    """``suggestion.holdout`` with the defaults filled: n_points, seed, time_factor, inputs
    (name -> (lo, hi)), disturbance_steps, refine_rounds."""
    h = dict((cfg.data.get("suggestion") or {}).get("holdout") or {})
    return {
        "n_points": int(h.get("n_points", 50)),
        "seed": cfg.doe.seed + 1 if h.get("seed") is None else int(h["seed"]),
        "time_factor": float(h.get("time_factor", 3.0)),
        "inputs": {
            k: (float(v["min"]), float(v["max"])) for k, v in (h.get("inputs") or {}).items()
        },
        "disturbance_steps": float(h.get("disturbance_steps", 0.3)),
        "refine_rounds": int(h.get("refine_rounds", 2)),
    }


def holdout_horizon(cfg: Config) -> horizon.Horizon:
    """The holdout's runs: ``time_factor`` times the simulation time after the
    initialization, within the FMU's declared stop time if it refuses to run past it."""
    sim = cfg.simulation
    total = sim.initialization_time + holdout_settings(cfg)["time_factor"] * sim.time
    return horizon.bounded(cfg, total, what="the holdout")


def horizon_notes(cfg: Config) -> list[str]:
    """What the run should say about the holdout's horizon (shortened to the FMU's stop
    time, or none left), as sentences; empty when the holdout is off or untouched."""
    if holdout_settings(cfg)["n_points"] <= 0:
        return []
    note = holdout_horizon(cfg).note
    return [note] if note else []


def holdout_configs(cfg: Config) -> dict[str, dict]:
    """The configs of the holdout's two kinds of points: "setpoint" (the DOE's setpoint
    function) and, where the DOE has a stepped setpoint and constant disturbances, "disturbance"
    (constant setpoint, stepped disturbances). Both run ``time_factor`` times longer and vary
    the held inputs as constant disturbances."""
    settings = holdout_settings(cfg)
    data = cfg.to_dict()
    # The complete config needs no bundled system type, whose preset would merge back in.
    data["system"].pop("type", None)
    sim = data["simulation"]
    sim["time"] = holdout_horizon(cfg).time
    inputs = data["system"]["inputs"]
    disturbed = {d["variable"] for d in data["doe"]["disturbances"]}
    for name, (lo, hi) in settings["inputs"].items():
        if name in disturbed:
            continue  # the DOE varies it already
        inputs.pop(name, None)
        data["doe"]["disturbances"].append(
            {"variable": name, "function": "constant", "value": {"min": lo, "max": hi}}
        )
    out = {"setpoint": data}
    stepped = _disturbance_variant(data, disturbed)
    if stepped is not None and settings["disturbance_steps"] > 0:
        out["disturbance"] = stepped
    return out


def _disturbance_variant(data: dict, disturbed: set[str]) -> dict | None:
    """``data`` with the setpoint held at its final value's range and the DOE's constant
    disturbances stepped over their ranges; None if the DOE's setpoint is no step or it has
    no constant disturbance with a range."""
    setpoint = data["doe"]["setpoint"]
    if setpoint["function"] != "step":
        return None
    out = copy.deepcopy(data)
    steps = 0
    for d in out["doe"]["disturbances"]:
        value = d.get("value")
        if d["variable"] in disturbed and d["function"] == "constant" and isinstance(value, dict):
            variable = d["variable"]
            d.clear()
            d.update(variable=variable, function="step", initial=dict(value), final=dict(value))
            steps += 1
    if not steps:
        return None
    out["doe"]["setpoint"] = {"function": "constant", "value": copy.deepcopy(setpoint["final"])}
    return out


def holdout_points(cfg: Config, configs: Mapping[str, dict], n: int, seed: int) -> list[dict]:
    """``n`` points split over the configs (the disturbance kind takes its share, rounded),
    each {"kind", "parameters"}, sampled by LHS over each config's design space."""
    settings = holdout_settings(cfg)
    n_dist = round(settings["disturbance_steps"] * n) if "disturbance" in configs else 0
    counts = {"setpoint": n - n_dist, "disturbance": n_dist}
    points = []
    for offset, (kind, data) in enumerate(configs.items()):
        count = counts.get(kind, 0)
        if count <= 0:
            continue
        dims = design_parameters(load_config(data, check_model=False))
        bounds = np.array([[p.lo, p.hi] for p in dims], dtype=float).reshape(-1, 2)
        sample = doe.sample("lhs", count, bounds, seed + 7919 * offset)
        points += [
            {"kind": kind, "parameters": {p.name: float(x[j]) for j, p in enumerate(dims)}}
            for x in sample
        ]
    return points


def config_texts(cfg: Config) -> dict[str, str]:
    """The complete holdout configs (``holdout_configs``) as the JSON text that
    ``checks.evaluate_checks`` takes, by kind."""
    return {
        k: json.dumps(_loaded(v).to_dict(), sort_keys=True) for k, v in holdout_configs(cfg).items()
    }


def run_holdout(
    cfg: Config,
    sets: Mapping[str, checks.Gains],
    *,
    map_fn: Callable | None = None,
    round_: int = 0,
    near: checks.Constraints | None = None,
) -> dict[str, dict[str, Any]]:
    """Each named parameter set on the holdout: name -> {"n" (feasible points run), "n_pass",
    "n_infeasible", "failures": [{"parameters", "kind", "reason"}], "max_overshoot",
    "max_reversals_per_hour", "n_oscillating", "time" (s of the window), "inputs"}.

    ``round_`` > 0 draws another independent sample (a holdout after the search has learnt
    from an earlier one). With ``near`` (tighter constraints), each set's figures also list
    under "near" the points it passes but not within ``near`` (close calls). An empty dict
    when ``n_points`` is 0.
    """
    settings = holdout_settings(cfg)
    if settings["n_points"] <= 0 or not sets:
        return {}
    bound = holdout_horizon(cfg)
    if not bound.usable:  # no window within the FMU's stop time: no point can be tested
        empty = _tally([], 0, checks.Constraints.of(cfg))
        return {name: empty | {"time": 0.0, "inputs": {}, "note": bound.note} for name in sets}
    configs = holdout_configs(cfg)
    texts = config_texts(cfg)
    names = list(sets)
    xs = [list(sets[k]) for k in names]
    mapper = map_fn or map
    ran: list[tuple[dict, list[dict]]] = []
    feasible = 0
    for draw in range(MAX_ROUNDS):
        want = settings["n_points"] - feasible
        if want <= 0:
            break
        rate = feasible / len(ran) if ran else 1.0
        n = want if draw == 0 else min(4 * want, math.ceil(want / max(rate, 0.25)))
        seed = settings["seed"] + 1000 * draw + 100_003 * round_
        points = holdout_points(cfg, configs, n, seed)
        params = [json.dumps(p["parameters"], sort_keys=True) for p in points]
        cfgs = [texts[p["kind"]] for p in points]
        rows = list(
            mapper(checks.evaluate_point, cfgs, params, [xs] * len(points), [None] * len(points))
        )
        for p, r in zip(points, rows, strict=True):
            ran.append((p, r))
            # A point that fails to simulate is a failure of that point, not a reason to draw
            # another: only points the plant cannot hold are replaced.
            feasible += bool(r and r[0].get("feasible") is not False)
    cons = checks.Constraints.of(cfg)
    window = bound.time - cfg.simulation.initialization_time
    noted = {"note": bound.note} if bound.note else {}
    return {
        name: _tally(ran, k, cons, near)
        | {"time": window, "inputs": {a: list(b) for a, b in settings["inputs"].items()}}
        | noted
        for k, name in enumerate(names)
    }


def _loaded(data: dict) -> Config:
    return load_config(data, check_model=False)


def _tally(
    ran: Sequence[tuple[dict, list[dict]]],
    k: int,
    cons: checks.Constraints,
    near: checks.Constraints | None = None,
) -> dict:
    """The holdout figures of the k-th set over the points run."""
    n = n_pass = n_infeasible = n_osc = 0
    failures, close = [], []
    overshoots, reversals = [], []
    for point, rows in ran:
        row = rows[k]
        if row.get("feasible") is False:
            n_infeasible += 1
            continue
        n += 1
        reasons = checks.violations(row, cons)
        if row.get("overshoot") is not None:
            overshoots.append(row["overshoot"])
        if row.get("reversals_per_hour") is not None:
            reversals.append(row["reversals_per_hour"])
        n_osc += bool(row.get("oscillating"))
        if reasons:
            failures.append(
                {
                    "parameters": point["parameters"],
                    "kind": point["kind"],
                    "reason": "; ".join(reasons),
                }
            )
        else:
            n_pass += 1
            if near is not None and checks.violations(row, near):
                close.append(
                    {
                        "parameters": point["parameters"],
                        "kind": point["kind"],
                        "overshoot": row.get("overshoot") or 0.0,
                    }
                )
    return {
        "n": n,
        "n_pass": n_pass,
        "n_infeasible": n_infeasible,
        "failures": failures,
        "max_overshoot": max(overshoots) if overshoots else None,
        "max_reversals_per_hour": max(reversals) if reversals else None,
        "n_oscillating": n_osc,
    } | ({"near": sorted(close, key=lambda c: -c["overshoot"])} if near is not None else {})
