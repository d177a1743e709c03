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
hold at all are counted apart, as in the DOE.

The sample covers the feasible region, not the box: a point whose setpoints the plant cannot
hold is replaced by the nearest holdable point on its line to the centre of the setpoint ranges
(the disturbances stay; bisection on the setpoint to ``edge_tolerance`` of the line), and a
share ``edge_share`` of the points is moved out along the same line to the edge of what the
plant holds (or of the box where the plant holds all of it). Near that edge a start-saturated
PI meets its largest setpoint steps; the points keep whether they start saturated, and the
figures count the edge points, the moved points and the start-saturated ones.
"""

from __future__ import annotations

import copy
import json
import math
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from assessment.advice import checks, horizon, progress
from assessment.config.loading import Config, load_config
from assessment.doe import samplers as doe
from assessment.doe import signals
from assessment.loop.scenario import design_parameters, resolved_signals

#: Holdout points a progress report waits for (the batch is cut into chunks of this many).
PROGRESS_CHUNK = 16

#: Points of the largest overshoots a holdout's figures keep (``_tally``'s "highest").
HIGHEST = 8

#: A bisection's centre end is taken as holdable (checked at the end, counted apart if not).
_CENTRE = 0.0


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
        "edge_share": float(h.get("edge_share", 0.3)),
        "edge_tolerance": float(h.get("edge_tolerance", 0.02)),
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
    label: str = "holdout",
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
    seed = settings["seed"] + 100_003 * round_
    with progress.stage(map_fn, "holdout: placing the points"):
        points = feasible_points(cfg, configs, texts, settings["n_points"], seed, mapper)
    params = [json.dumps(p["parameters"], sort_keys=True) for p in points]
    cfgs = [texts[p["kind"]] for p in points]
    with progress.stage(map_fn, label, len(points), chunk=PROGRESS_CHUNK):
        rows = list(
            mapper(checks.evaluate_point, cfgs, params, [xs] * len(points), [None] * len(points))
        )
    # A point that fails to simulate stays a failure of that point: the points were placed
    # in the region the plant holds before (feasible_points), nothing is redrawn here.
    ran = list(zip(points, rows, strict=True))
    cons = checks.Constraints.of(cfg)
    window = bound.time - cfg.simulation.initialization_time
    noted = {"note": bound.note} if bound.note else {}
    return {
        name: _tally(ran, k, cons, near)
        | {
            "time": window,
            "inputs": {a: list(b) for a, b in settings["inputs"].items()},
            "edge_share": settings["edge_share"],
        }
        | noted
        for k, name in enumerate(names)
    }


def feasible_points(
    cfg: Config,
    configs: Mapping[str, dict],
    texts: Mapping[str, str],
    n: int,
    seed: int,
    mapper: Callable,
    *,
    static: bool = True,
) -> list[dict]:
    """``n`` holdout points (``holdout_points``) in the region the plant can hold (module
    docstring), each {"kind", "parameters", "edge", "moved", "start_saturated"}: the first
    ``edge_share`` of each kind's points (the LHS order is random) go out to the edge.

    The first look at each point prepares it in full (the steady-state search at its initial
    setpoint, whose runs with the output at its limits give the span of y the plant holds at
    the point's inputs). Along a point's line only the setpoints move, so with ``static`` (the
    default) the anchors and the bisection judge each step by that span, as a prepared
    scenario judges its window's setpoints (``_static_row``), without a simulation; where the
    span does not decide (the first look failed or was not steady, or the FMU takes the
    setpoint as an input) every step is a preparation. Every moved point is then prepared in
    full where it was placed, and one whose verdict differs from the span's is placed again
    with a preparation at every step, so each point is where the full bisection's test
    puts it. A sample is placed once per process (the sets run on it in turns)."""
    key = (tuple(sorted(texts.items())), n, seed, static)
    if key not in _PLACED:
        _PLACED[key] = _placed(cfg, configs, texts, n, seed, mapper, static)
        while len(_PLACED) > _PLACED_MAX:
            _PLACED.popitem(last=False)
    return copy.deepcopy(_PLACED[key])


#: Samples placed in this process, by their configs, size, seed and way of placing.
_PLACED: OrderedDict[tuple, list[dict]] = OrderedDict()
_PLACED_MAX = 4


def _placed(cfg, configs, texts, n: int, seed: int, mapper: Callable, static: bool) -> list[dict]:
    """The placement of ``feasible_points``, done."""
    settings = holdout_settings(cfg)
    lines = _lines(cfg, configs, n, seed)
    steps = max(1, math.ceil(math.log2(1.0 / settings["edge_tolerance"])))
    kinds = {k: _loaded(v) for k, v in configs.items()}

    def full(todo, ts, phase):
        _judge(todo, ts, texts, mapper, phase)

    def judge(todo, ts, phase):
        slow = [(line, t) for line, t in zip(todo, ts, strict=True) if line.span is None]
        if slow:
            full([line for line, _ in slow], [t for _, t in slow], phase)
        for line, t in zip(todo, ts, strict=True):
            if line.span is not None:
                line.judged(t, _static_row(kinds[line.point["kind"]], line.at(t), line.span), phase)

    # The first look: each point where it lies (an edge point at the box's edge).
    rows = _judge(lines, [line.hi for line in lines], texts, mapper, "first")
    looked = {id(line): copy.copy(line) for line in lines}
    if static and cfg.system.r is None:
        for line, row in zip(lines, rows, strict=True):
            if not row.get("failed") and row.get("steady") and row.get("y_span"):
                line.span = tuple(row["y_span"])
    _place(lines, judge, steps)
    _place(_disagreeing(lines, looked, texts, mapper), full, steps)
    return [line.result() for line in lines]


def _disagreeing(lines: Sequence[_Line], looked: Mapping[int, _Line], texts, mapper) -> list:
    """Each point that the span placed, prepared in full where it lies (one batch): the lines
    whose full verdict differs from the span's, set back to where their first look left them
    (``looked``), to be placed again with a preparation at every step."""
    moved = [line for line in lines if line.span is not None and not line.held]
    checked = _judge(moved, [line.lo for line in moved], texts, mapper, "check") if moved else []
    again = []
    for line, row in zip(moved, checked, strict=True):
        if bool(row.get("feasible")) == line.anchored:
            line.saturated = bool(row.get("start_saturated")) and line.anchored
        else:
            line.__dict__.update(looked[id(line)].__dict__)
            again.append(line)
    return again


def _lines(cfg: Config, configs: Mapping[str, dict], n: int, seed: int) -> list[_Line]:
    """The lines of the ``n`` points of ``holdout_points``, the first ``edge_share`` of each
    kind aimed at the box's edge."""
    points = holdout_points(cfg, configs, n, seed)
    lines = [_Line(p, _setpoint_ranges(configs[p["kind"]])) for p in points]
    share = holdout_settings(cfg)["edge_share"]
    n_edge = {k: round(share * sum(p["kind"] == k for p in points)) for k in configs}
    for line in lines:
        kind = line.point["kind"]
        if n_edge.get(kind, 0) > 0:
            n_edge[kind] -= 1
            line.to_edge()
    return lines


def _place(lines: Sequence[_Line], judge: Callable, steps: int) -> None:
    """After the first look: for the lines the plant cannot hold where they were drawn, a
    holdable end (the centre, or else the box's edge on the other side of it), then the
    bisection between the two ends; ``judge(lines, ts, phase)`` says what the plant holds."""
    for stage in ("centre", "opposite"):
        todo = [line for line in lines if line.needs_anchor()]
        if todo:
            judge(todo, [line.anchor_t(stage) for line in todo], "anchor")
    for _ in range(steps):
        todo = [line for line in lines if line.open]
        if not todo:
            break
        judge(todo, [0.5 * (line.lo + line.hi) for line in todo], "bisect")


def _static_row(cfg: Config, parameters: Mapping[str, float], span: Sequence[float]) -> dict:
    """Whether the plant holds the setpoints of an operating point whose span of y with the
    output at its limits is ``span`` (low, high): the test of a prepared scenario
    (``PreparedScenario._feasibility`` of a steady start) on the window's setpoints and the
    setpoint before the step, without a simulation."""
    r_before, r = _window_setpoints(cfg, parameters)
    lo, hi = span
    tol = 1e-3 * max(hi - lo, 1e-9)

    def within(value: float) -> bool:
        return lo - tol <= value <= hi + tol

    feasible = within(float(r.min())) and within(float(r.max()))
    return {"feasible": feasible, "start_saturated": feasible and not within(r_before)}


def _window_setpoints(cfg: Config, parameters: Mapping[str, float]) -> tuple[float, np.ndarray]:
    """(the setpoint just before the step, the setpoints over the window) of an operating
    point, on the grid a prepared scenario evaluates them on."""
    sim = cfg.simulation
    t = np.arange(sim.n_steps + 1, dtype=float) * sim.step
    setpoint, _ = resolved_signals(cfg, dict(parameters))
    r_full = signals.evaluate(setpoint, t, default_time=sim.initialization_time)
    return float(r_full[max(sim.n_init - 1, 0)]), r_full[sim.n_init :]


def _setpoint_ranges(data: dict) -> dict[str, tuple[float, float]]:
    """The setpoint's design parameters of a holdout config: name -> (lo, hi)."""
    dims = design_parameters(_loaded(data))
    return {p.name: (p.lo, p.hi) for p in dims if p.variable is None and p.hi > p.lo}


class _Line:
    """One point's line from the centre of the setpoint ranges (t = 0) through the point
    (t = 1), and the bisection for its holdable end: ``lo`` the holdable end once known
    (``anchored``), ``hi`` the end the plant cannot hold; ``open`` while bisecting."""

    def __init__(self, point: dict, ranges: Mapping[str, tuple[float, float]]):
        self.point, self.ranges = point, dict(ranges)
        self.centre = {k: 0.5 * (lo + hi) for k, (lo, hi) in ranges.items()}
        self.lo, self.hi = _CENTRE, 1.0
        self.edge = self.moved = self.open = self.anchored = False
        self.held = False  # the plant holds the point where the first look found it
        self.looked = 0  # anchors tried
        self.saturated = False
        self.span: tuple[float, float] | None = None  # y held at the output's limits, if it decides

    def _box_t(self, sign: float) -> float | None:
        """The t at which the line leaves the setpoint's box, forwards (+1) or backwards."""
        limits = []
        for k, (lo, hi) in self.ranges.items():
            d = sign * (self.point["parameters"][k] - self.centre[k])
            if abs(d) > 1e-12:
                limits.append(((hi if d > 0 else lo) - self.centre[k]) / d)
        return sign * min(limits) if limits else None

    def to_edge(self) -> None:
        """Aim at the box's edge along the line (the largest t inside the ranges)."""
        t = self._box_t(1.0)
        if t is not None:
            self.hi, self.edge = t, True

    def needs_anchor(self) -> bool:
        return not self.held and not self.anchored and self.looked < 2

    def anchor_t(self, stage: str) -> float:
        self.looked += 1
        if stage == "centre":
            return 0.0
        t = self._box_t(-1.0)
        return 0.0 if t is None else t

    def at(self, t: float) -> dict[str, float]:
        out = dict(self.point["parameters"])
        for k, c in self.centre.items():
            out[k] = c + t * (self.point["parameters"][k] - c)
        return out

    def judged(self, t: float, row: Mapping[str, Any], phase: str) -> None:
        """What the plant holds at t: the first look at the point ("first"), a holdable end
        ("anchor") or a step of the bisection ("bisect")."""
        feasible = bool(row.get("feasible"))
        if feasible:
            self.saturated = bool(row.get("start_saturated"))  # of the point at lo
        if phase == "first":
            if feasible:
                self.lo, self.held = t, True
            else:
                self.moved = True
        elif phase == "anchor":
            if feasible:
                self.lo, self.anchored, self.open = t, True, True
            elif self.looked == 1:
                self.hi = t  # the centre is out of reach too: bisect on its far side
        elif feasible:
            self.lo = t
        else:
            self.hi = t

    def result(self) -> dict:
        t = self.lo
        return {
            "kind": self.point["kind"],
            "parameters": self.at(t),
            "edge": self.edge or (self.moved and self.anchored),
            "moved": self.moved,
            "start_saturated": self.saturated,
        }


def _judge(lines, ts, texts, mapper, phase: str) -> list[dict]:
    """Whether the plant holds each line's point at t (one batch over the workers, each point
    prepared in full); the rows of ``checks.point_feasibility``. Phase "check" looks without
    moving the line."""
    at = [line.at(t) for line, t in zip(lines, ts, strict=True)]
    rows = mapper(
        checks.point_feasibility,
        [texts[line.point["kind"]] for line in lines],
        [json.dumps(p, sort_keys=True) for p in at],
        [[] for _ in lines],
        [None] * len(lines),
    )
    rows = [row[0] for row in rows]
    if phase != "check":
        for line, t, row in zip(lines, ts, rows, strict=True):
            line.judged(t, row, phase)
    return rows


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
    highest: list[tuple[float, dict]] = []
    placed = {"edge": 0, "moved": 0, "start_saturated": 0}
    failures, close = [], []
    overshoots, reversals = [], []
    for point, rows in ran:
        row = rows[k]
        if row.get("feasible") is False:
            n_infeasible += 1
            continue
        n += 1
        for key in placed:
            placed[key] += bool(point.get(key))
        reasons = checks.violations(row, cons)
        if row.get("overshoot") is not None:
            overshoots.append(row["overshoot"])
            if (row.get("overshoot_abs") or 0.0) >= cons.overshoot_floor:
                highest.append((row["overshoot"], point["parameters"]))
        if row.get("reversals_per_hour") is not None:
            reversals.append(row["reversals_per_hour"])
        n_osc += bool(row.get("oscillating"))
        if reasons:
            failures.append(
                {
                    "parameters": point["parameters"],
                    "kind": point["kind"],
                    "reason": "; ".join(reasons),
                    "edge": bool(point.get("edge")),
                    "start_saturated": bool(point.get("start_saturated")),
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
        "n_edge": placed["edge"],
        "n_moved": placed["moved"],
        "n_start_saturated": placed["start_saturated"],
        "failures": failures,
        "max_overshoot": max(overshoots) if overshoots else None,
        "max_reversals_per_hour": max(reversals) if reversals else None,
        "n_oscillating": n_osc,
        # the points of the largest overshoots (above the floor): where a search starts
        "highest": [p for _, p in sorted(highest, key=lambda h: -h[0])[:HIGHEST]],
    } | ({"near": sorted(close, key=lambda c: -c["overshoot"])} if near is not None else {})
