"""Calibration of an FMU's parameters to a measured trend (paper section 3.2).

The measured inputs drive the FMU open loop over each calibration class (a named interval);
the goals compare a measured point with an FMU output by the NRMSE of eq. 5, normalised by the
range (max - min) of the measured values over the scored samples. The objective is the weighted
sum of the goals' NRMSE. Classes run in order; each keeps the values the previous ones fitted.

Simulations: the trend is cut into segments at its gaps; each segment is simulated from the
FMU's initialisation with the inputs of its first sample, and the first ``warmup`` seconds of
each segment are simulated but not scored (the model settles from its start state). Inputs at
t_k are held over [t_k, t_k+1), as the trend resampling holds them; the output at t_k+1 is
compared with the measured value at t_k+1.

Methods:

- ``least_squares`` (default): scipy's bounded trust-region reflective least squares on the
  residuals r = sqrt(w_g / n_g) (y_sim - y_meas) / span_g, whose sum of squares is
  sum_g w_g NRMSE_g^2 (the same minimum as the NRMSE of every goal when the model can fit;
  the square weighs a worse goal more). The tuners are scaled to [0, 1] over their bounds and
  the Jacobian comes from forward differences (p + 1 simulations per iteration). A
  calibration problem is a smooth residual fit with few parameters, which is what this method
  is for: it needs tens of simulations where a population method needs a thousand.
- ``differential_evolution``: scipy's default differential evolution on sum_g w_g NRMSE_g (a
  global search, for objectives with several minima or residuals that are not smooth, e.g. a
  model with switching), capped at ``max_evaluations``.

Both are deterministic for a seed. The uncertainty (:mod:`assessment.measured.identifiability`) comes
from the Jacobian at the optimum in normalised tuners, scaled back to the FMU's units: for
least squares the fit's own last Jacobian, for differential evolution a new one (p
simulations). A tuner is identifiable when ``standard_errors`` (default 3) standard errors stay
within ``tolerance`` (default 5 %) of its value, else reported as weakly identifiable.

Before each fit a screening (:mod:`assessment.measured.screening`) ranks the class's tuners by mu*, the
change of the goals per range of the tuner in NRMSE. The default takes the local effects from
the fit's first Jacobian (computed before the fit, which then starts with it): no simulation of
its own. Morris elementary effects or one-at-a-time over the bounds are on request, at
r (p + 1) and 2 p simulations. With ``drop_below`` a tuner whose mu* is below that fraction of
the largest is not fitted (it keeps its start value and is reported as screened out). That is
off by default: a tuner with a small effect over its bounds may still be needed to fit, and the
uncertainty after the fit already reports the tuners the data cannot fix.

Simulations: ``simulations`` in the result counts every simulation of the FMU over a set of
intervals (one objective evaluation; each runs the intervals' gap-free segments, counted as
``segment_runs``). A simulation asked for again with the same values (the start, the optimum,
the calibration NRMSE over the fitted intervals) is answered from memory and not run again.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import math
import time
import warnings
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from assessment import __version__
from assessment.config.schema_rules import fill
from assessment.errors import SimulationError
from assessment.fmi.fmu import open_system
from assessment.fmi.fmu_description import FmuWarning
from assessment.measured import identifiability, screening
from assessment.measured.calibration_config import (
    CalibrationClass,
    CalibrationSetup,
    Goal,
    Tuner,
    calibration_schema,
)
from assessment.measured.calibration_fit import (
    Tracker,
    fit_differential_evolution,
    fit_least_squares,
    jacobian,
)
from assessment.measured.steps import nrmse
from assessment.measured.trends import runs

PENALTY = 10.0  # NRMSE charged to every goal of a simulation that failed
MEMO_BYTES = 64 * 2**20  # outputs of the latest runs kept to answer a repeated one

Progress = Callable[[dict], None]


def _key(values: dict[str, float]) -> tuple:
    return tuple((k, float(f"{float(v):.12g}")) for k, v in sorted(values.items()))


class Simulator:
    """Runs the FMU open loop over segments of the setup's trend.

    ``count`` is the number of segment runs so far, ``evaluations`` of whole-class
    simulations (one objective evaluation each).
    """

    def __init__(
        self,
        fmu_path,
        *,
        t: np.ndarray,
        inputs: dict[str, np.ndarray],
        outputs: Sequence[str],
        fixed: dict[str, Any] | None = None,
        fmi_type: str = "auto",
    ):
        """t: sample times (s, shape (n,), equally spaced); inputs: FMU input -> values at t
        (shape (n,)); outputs: the FMU variables to record; fixed: parameters held."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FmuWarning)
            self.system = open_system(fmu_path, fmi_type=fmi_type, parameters=fixed or {})
        self.fixed = dict(fixed or {})
        self.t = np.asarray(t, dtype=float) - float(t[0])
        self.h = float(self.t[1] - self.t[0])
        self.in_names = list(inputs)
        columns = [
            np.broadcast_to(np.asarray(v, dtype=float), self.t.shape) for v in inputs.values()
        ]
        self.u = np.ascontiguousarray(np.column_stack(columns), dtype=float)
        self.out_names = list(outputs)
        self.count = 0
        self.evaluations = 0
        self.memo: OrderedDict[tuple, dict[str, np.ndarray]] = OrderedDict()
        self.memo_bytes = 0

    @classmethod
    def from_setup(cls, setup: CalibrationSetup) -> Simulator:
        s = setup.series
        inputs = {var: s.values[p] for var, p in setup.inputs.items()}
        inputs.update(setup.constant_inputs)
        return cls(
            setup.fmu_path,
            t=s.t,
            inputs=inputs,
            outputs=sorted({g.simulated for g in setup.goals}),
            fixed=setup.fixed,
            fmi_type=setup.data["fmi_type"],
        )

    def run(self, values: dict[str, float], i0: int, i1: int) -> dict[str, np.ndarray]:
        """Outputs (name -> shape (i1 - i0,)) at samples i0..i1-1 with the tuners at
        ``values``. Raises SimulationError when the FMU fails. A run asked for again (the
        same segment, the values equal to 12 digits) is answered from memory, not counted."""
        key = (_key(values), i0, i1)
        if key in self.memo:
            self.memo.move_to_end(key)
            return self.memo[key]
        out = self._run(values, i0, i1)
        self._remember(key, out)
        return out

    def _remember(self, key: tuple, out: dict[str, np.ndarray]) -> None:
        self.memo[key] = out
        self.memo_bytes += sum(v.nbytes for v in out.values())
        while self.memo_bytes > MEMO_BYTES and len(self.memo) > 1:
            _, old = self.memo.popitem(last=False)
            self.memo_bytes -= sum(v.nbytes for v in old.values())

    def _run(self, values: dict[str, float], i0: int, i1: int) -> dict[str, np.ndarray]:
        self.count += 1
        system, h = self.system, self.h
        system.parameters = {**self.fixed, **values}
        start = dict(zip(self.in_names, self.u[i0].tolist(), strict=True))
        system.initialize(t0=float(self.t[i0]), inputs=start)
        port_in, port_out = system.port(self.in_names), system.port(self.out_names)
        write, _ = port_in.fast()
        _, read = port_out.fast()
        step = system.stepper()
        dest, size = ctypes.addressof(port_in.values), 8 * len(self.in_names)
        row, base = self.u.strides[0], self.u.ctypes.data
        view = np.ctypeslib.as_array(port_out.values)
        out = np.empty((i1 - i0, len(self.out_names)))
        read()
        out[0] = view
        t0 = float(self.t[i0])
        for j in range(1, i1 - i0):
            ctypes.memmove(dest, base + (i0 + j - 1) * row, size)
            status = write()
            if status <= 1:
                status = step(t0 + (j - 1) * h, h)
            if status > 1:
                raise system.failure(system.status_text(status), t0 + (j - 1) * h)
            read()
            out[j] = view
        return {n: out[:, i] for i, n in enumerate(self.out_names)}


@dataclass
class Objective:
    """The goals over a set of intervals: measured values, spans and weights per goal, and the
    simulation of the tuners in ``names`` with the other parameters at ``base``."""

    sim: Simulator
    setup: CalibrationSetup
    intervals: Sequence[tuple[float, float]]
    goals: Sequence[Goal]
    tuners: Sequence[Tuner] = ()
    base: dict[str, float] = field(default_factory=dict)

    def __post_init__(self):
        s, warmup = self.setup.series, float(self.setup.data["warmup"])
        self.segments = []  # (i0, i1, first scored index)
        for a, b in self.intervals:
            inside = s.valid & (s.t >= a - 1e-6) & (s.t <= b + 1e-6)
            for i0, i1 in runs(inside):
                first = i0 + int(math.ceil(warmup / s.step - 1e-9))
                if i1 - first >= 2:
                    self.segments.append((i0, i1, first))
        if not self.segments:
            raise ValueError("no interval holds a gap-free stretch longer than the warm-up")
        scored = np.concatenate([np.arange(f, i1) for _, i1, f in self.segments])
        self.scored = scored
        self.measured = {g.name: s.values[g.measured][scored] for g in self.goals}
        self.spans = {n: float(np.ptp(v)) or 1.0 for n, v in self.measured.items()}
        total = sum(g.weight for g in self.goals)
        self.weights = {g.name: g.weight / total for g in self.goals}
        self.low = np.array([t.low for t in self.tuners])
        self.width = np.array([t.high - t.low for t in self.tuners])
        self.evaluations = 0

    # ---- parameters

    def values(self, x: np.ndarray) -> dict[str, float]:
        """Tuner values (FMU units) of the normalised point x in [0, 1]^p, over ``base``."""
        p = self.low + self.width * np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
        return {**self.base, **{t.name: float(v) for t, v in zip(self.tuners, p, strict=True)}}

    def normalise(self, values: dict[str, float]) -> np.ndarray:
        return np.array(
            [(values[t.name] - t.low) / w for t, w in zip(self.tuners, self.width, strict=True)]
        )

    # ---- simulation

    def simulate(self, values: dict[str, float]) -> dict[str, np.ndarray] | None:
        """Simulated goal outputs at the scored samples, or None if the FMU failed. Counts
        one evaluation (of the objective and of the simulator) unless every segment was
        answered from the simulator's memory."""
        before = self.sim.count
        parts: dict[str, list] = {g.simulated: [] for g in self.goals}
        try:
            for i0, i1, first in self.segments:
                out = self.sim.run(values, i0, i1)
                for name in parts:
                    parts[name].append(out[name][first - i0 :])
        except SimulationError:
            return None
        finally:
            if self.sim.count > before:
                self.evaluations += 1
                self.sim.evaluations += 1
        return {n: np.concatenate(v) for n, v in parts.items()}

    def residuals_of(self, simulated: dict[str, np.ndarray] | None) -> np.ndarray:
        blocks = []
        for g in self.goals:
            y = self.measured[g.name]
            scale = math.sqrt(self.weights[g.name] / y.size) / self.spans[g.name]
            if simulated is None:
                blocks.append(np.full(y.size, PENALTY * math.sqrt(self.weights[g.name] / y.size)))
            else:
                blocks.append(scale * (simulated[g.simulated] - y))
        return np.concatenate(blocks)

    def nrmse(self, simulated: dict[str, np.ndarray] | None) -> dict[str, float]:
        """NRMSE (eq. 5) per goal; PENALTY for a failed simulation."""
        if simulated is None:
            return {g.name: PENALTY for g in self.goals}
        return {g.name: nrmse(self.measured[g.name], simulated[g.simulated]) for g in self.goals}

    def objective(self, per_goal: dict[str, float]) -> float:
        """Weighted sum of the goals' NRMSE (weights normalised to sum 1)."""
        return float(sum(self.weights[n] * v for n, v in per_goal.items()))


# --------------------------------------------------------------------------- screening


def screening_options(setup: CalibrationSetup, seed: int | None = None) -> dict[str, Any] | None:
    """The config's ``screening`` with its defaults (true: all defaults), None when false;
    a seed of null takes the calibration's (``seed``, else the config's)."""
    value = setup.data["screening"]
    if value is False:
        return None
    schema = calibration_schema()
    options = {} if value is True else dict(value)
    fill(schema["properties"]["screening"], options, schema)
    if options["seed"] is None:
        options["seed"] = setup.data["seed"] if seed is None else seed
    return options


def screen(
    obj: Objective,
    values: dict[str, float],
    options: dict,
    *,
    progress: Progress | None = None,
    jac: np.ndarray | None = None,
) -> dict[str, Any]:
    """Screening of the objective's tuners (:mod:`assessment.measured.screening`) around ``values``:
    f is the goals' residuals, whose changes are the scaled changes of the simulated outputs
    (the measured values cancel), so the effects are in NRMSE per range of a tuner. The
    method "jacobian" takes ``jac``, the Jacobian of the residuals at ``values`` (computed
    here when not given)."""

    def f(x: np.ndarray) -> np.ndarray | None:
        simulated = obj.simulate(obj.values(x))
        return None if simulated is None else obj.residuals_of(simulated)

    names = [t.name for t in obj.tuners]
    x0 = obj.normalise(values)
    if options.get("method") == "jacobian" and jac is None:
        spent = obj.evaluations
        jac = jacobian(lambda x: obj.residuals_of(obj.simulate(obj.values(x))), x0, f(x0))
        options = {**options, "simulations": obj.evaluations - spent}
    ranked = screening.screen(f, names, x0, options, progress=progress, jac=jac)
    return {**ranked, "drop_below": options.get("drop_below")}


# --------------------------------------------------------------------------- the whole run


def calibrate(
    setup: CalibrationSetup,
    *,
    method: str | None = None,
    seed: int | None = None,
    max_evaluations: int | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Screen and fit every calibration class in order; NRMSE on calibration and validation.

    method, seed, max_evaluations: None takes the config's. progress: called with a dict at
    each Morris or one-at-a-time screening simulation ({"phase": "screening", "stage", "done",
    "total"}) and at each simulation of the fit ({"phase": "fit", "stage", "evaluations",
    "budget", "objective"}). Returns
    the results document (written by :func:`assessment.measured.calibration_report.write`).
    """
    d = setup.data
    run = {
        "method": method or d["method"],
        "seed": d["seed"] if seed is None else seed,
        "budget": max_evaluations or d["max_evaluations"],
        "screening": screening_options(setup, seed),
        "progress": progress,
    }
    sim = Simulator.from_setup(setup)
    values = {t.name: t.start for t in setup.tuners}
    stages, started = [], time.perf_counter()
    for cls in setup.classes:
        stage = _stage(setup, sim, cls, values, run)
        values.update(stage["values"])
        stages.append(stage)
    intervals = sorted({(c.start, c.stop) for c in setup.classes})
    starts = {t.name: t.start for t in setup.tuners}
    return {
        "version": __version__,
        "name": d["name"],
        "fmu": str(setup.fmu_path),
        "fmu_sha256": sim.system.sha256,
        "method": run["method"],
        "seed": run["seed"],
        "normalisation": "range (max - min) of the measured values over the scored samples",
        "objective": "weighted sum of the goals' NRMSE (eq. 5), weights normalised to sum 1",
        "config": d,
        "screening": screening_rows(stages),
        "stages": stages,
        "parameters": _parameters(setup, stages, values),
        "nrmse": {
            "start": _nrmse_over(sim, setup, intervals, starts),
            "calibration": _nrmse_over(sim, setup, intervals, values),
            "validation": _nrmse_over(sim, setup, [setup.validation], values)
            if setup.validation
            else None,
        },
        "model_version": model_version(sim.system.sha256, {**setup.fixed, **values}),
        "simulations": sim.evaluations,
        "segment_runs": sim.count,
        "wall_time": time.perf_counter() - started,
        "trend": {"notes": setup.notes, "gaps": [list(g) for g in setup.series.gaps]},
    }


def screening_rows(stages: Sequence[dict]) -> list[dict] | None:
    """Every stage's screening as one list: per tuner {"name", "mu_star", "sigma", "rank"
    (within its stage), "relative", "stage", "method", "simulations" (of that stage's
    screening)}; None when no stage screened."""
    rows = [
        {
            **row,
            "stage": s["name"],
            "method": s["screening"]["method"],
            "simulations": s["screening"]["simulations"],
        }
        for s in stages
        if s["screening"]
        for row in s["screening"]["tuners"]
    ]
    return rows or None


def _stage(setup, sim, cls: CalibrationClass, values, run: dict) -> dict:
    goals = [g for g in setup.goals if g.name in cls.goals]
    tuners = [setup.tuner(n) for n in cls.tuners]
    obj = Objective(sim, setup, [(cls.start, cls.stop)], goals, tuners, dict(values))
    progress = run["progress"]
    report = (lambda info: progress({**info, "stage": cls.name})) if progress else None
    options = run["screening"]
    jac0 = None
    if options and options["method"] == "jacobian":
        # the fit's first Jacobian, computed here so that it ranks the tuners too
        x0 = obj.normalise(values)
        r0 = obj.residuals_of(obj.simulate(obj.values(x0)))
        jac0 = jacobian(lambda x: obj.residuals_of(obj.simulate(obj.values(x))), x0, r0)
        options = {**options, "simulations": obj.evaluations}
    ranked = screen(obj, values, options, progress=report, jac=jac0) if options else None
    dropped = screening.below(ranked["tuners"], options["drop_below"]) if ranked else []
    if dropped:
        kept = [i for i, t in enumerate(tuners) if t.name not in dropped]
        spent = obj.evaluations
        obj = Objective(sim, setup, obj.intervals, goals, [tuners[i] for i in kept], dict(values))
        obj.evaluations = spent
        jac0 = None if jac0 is None else jac0[:, kept]
    start_eval = obj.evaluations
    tracker = Tracker(obj, start_eval + run["budget"], report, cls.name)
    x0 = obj.normalise(values)
    if run["method"] == "least_squares":
        outcome = fit_least_squares(x0, tracker, jac0)
    else:
        outcome = fit_differential_evolution(tracker, len(obj.tuners), run["seed"])
    fit_time = time.perf_counter() - tracker.t0
    x = outcome.pop("x")
    x = x0 if x is None else np.clip(x, 0.0, 1.0)
    fitted = obj.values(x)
    simulated = obj.simulate(fitted)  # the fit's own last simulation: from memory
    per_goal = obj.nrmse(simulated)
    fit_evaluations = obj.evaluations - start_eval
    unc = _uncertainty_at(obj, x, obj.residuals_of(simulated), outcome.pop("jacobian"), setup)
    return {
        "name": cls.name,
        "interval": [cls.start, cls.stop],
        "tuners": [t.name for t in obj.tuners],
        "screened_out": dropped,
        "goals": [g.name for g in goals],
        "screening": ranked,
        "start": {t.name: values[t.name] for t in obj.tuners},
        "values": {t.name: fitted[t.name] for t in obj.tuners},
        "objective": obj.objective(per_goal),
        "nrmse": per_goal,
        "fit_evaluations": fit_evaluations,
        "fit_time": fit_time,
        "evaluations": obj.evaluations,
        "trace": [[n - start_eval, round(t, 4), b] for n, t, b in tracker.trace],
        "uncertainty": unc,
        **outcome,
    }


def _uncertainty_at(obj: Objective, x: np.ndarray, r0, jac, setup) -> dict:
    """The uncertainty at x from the fit's last Jacobian, or a new one (p simulations) when
    the fit has none there (differential evolution, a spent budget)."""
    spent = obj.evaluations
    if jac is None:
        jac = jacobian(lambda xi: obj.residuals_of(obj.simulate(obj.values(xi))), x, r0)
    ident = setup.data["identifiability"]
    out = identifiability.uncertainty(
        obj.tuners,
        obj.values(x),
        x,
        r0,
        jac,
        tolerance=ident["tolerance"],
        n_se=ident["standard_errors"],
        max_corr=ident["correlation"],
    )
    return {**out, "simulations": obj.evaluations - spent}


def _nrmse_over(sim, setup, intervals, values) -> dict[str, float]:
    obj = Objective(sim, setup, intervals, setup.goals, (), dict(values))
    return obj.nrmse(obj.simulate(dict(values)))


def _parameters(setup: CalibrationSetup, stages: list[dict], values: dict) -> dict:
    out = {}
    for t in setup.tuners:
        last = next((s for s in reversed(stages) if t.name in s["tuners"]), None)
        unc = last["uncertainty"]["tuners"][t.name] if last else _screened_out(t.name, stages)
        out[t.name] = {
            "value": values[t.name],
            "start": t.start,
            "bounds": [t.low, t.high],
            "unit": t.unit,
            "stage": last["name"] if last else None,
            **{k: unc.get(k) for k in ("standard_error", "relative_standard_error")},
            "identifiable": unc.get("identifiable"),
            "reason": unc.get("reason"),
        }
    return out


def _screened_out(name: str, stages: list[dict]) -> dict:
    """A tuner that no stage fitted: the screening dropped it (it keeps its start value)."""
    stage = next((s for s in stages if name in s["screened_out"]), None)
    if stage is None:
        return {}
    row = next(r for r in stage["screening"]["tuners"] if r["name"] == name)
    limit = stage["screening"]["drop_below"]
    return {
        "identifiable": False,
        "reason": f"screened out in {stage['name']}: its mu* is {100 * row['relative']:.2g} % "
        f"of the largest (drop_below {100 * limit:g} %); kept at its start value",
    }


def model_version(fmu_sha256: str, parameters: dict[str, Any]) -> dict:
    """The calibrated model: the FMU's sha256 with the parameter values; ``id`` is the
    sha256 of both (sorted JSON), so equal models have equal ids."""
    body = {"fmu_sha256": fmu_sha256, "parameters": dict(sorted(parameters.items()))}
    digest = hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()
    return {**body, "id": digest}


def simulated_series(setup: CalibrationSetup, values: dict[str, float]) -> dict[str, np.ndarray]:
    """FMU output of every goal over the whole trend (NaN in gaps and warm-ups) with the
    tuners at ``values``, for plots."""
    sim = Simulator.from_setup(setup)
    n = setup.series.t.size
    out = {g.simulated: np.full(n, np.nan) for g in setup.goals}
    obj = Objective(sim, setup, [(setup.series.t[0], setup.series.t[-1])], setup.goals)
    for i0, i1, first in obj.segments:
        try:
            run = sim.run(values, i0, i1)
        except SimulationError:
            continue
        for name in out:
            out[name][first:i1] = run[name][first - i0 :]
    return out
