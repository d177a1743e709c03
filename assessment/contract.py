"""The results contract: what ``pipeline.run_scenario`` and ``pipeline.summarize`` hand on.

A :class:`ScenarioResult` is one scenario's result, a :class:`Summary` the summary of a run.
Each turns into the JSON of results.json with ``to_dict()`` (keys in the order results.json
has them) and back with ``from_dict()``; the pipeline builds them at its boundary and hands
on their dicts, which the command line writes, the web app stores and the API serves.

:func:`failed_result` is the one constructor of a scenario that could not run: the pipeline,
the web app's tasks and its live sessions all use it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from assessment.errors import LoopcheckError

OK = "ok"
FAILED = "failed"


@dataclass(frozen=True)
class ScenarioError:
    """Why a scenario failed: a stable ``code`` and a ``message`` for the reader."""

    code: str | None
    message: str | None

    @classmethod
    def of(cls, error: Any) -> ScenarioError:
        """The error of a LoopcheckError (its code and message), of a {code, message} mapping,
        or of any other exception ("internal_error", its type and text)."""
        if isinstance(error, ScenarioError):
            return error
        if isinstance(error, Mapping):
            return cls(error.get("code"), error.get("message"))
        if isinstance(error, LoopcheckError):
            return cls(error.code, error.message)
        return cls("internal_error", f"{type(error).__name__}: {error}")

    def to_dict(self) -> dict[str, Any]:
        return {"code": self.code, "message": self.message}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> ScenarioError | None:
        return None if data is None else cls.of(data)


@dataclass(frozen=True)
class Start:
    """The scenario's start point before the step: controller output ``u`` and measurement
    ``y``, the controller's ``action`` and the plant's ``sense``, whether the start is
    ``steady`` (else its ``drift`` and ``swing``), ``saturated`` at an output limit, setpoint
    ``r``."""

    u: float | None
    y: float | None
    action: str | None
    sense: float | None
    steady: bool | None
    drift: float | None
    swing: float | None
    saturated: bool | None
    r: float | None

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> Start | None:
        if data is None:
            return None
        return cls(**{f.name: data.get(f.name) for f in fields(cls)})


@dataclass(frozen=True)
class TestedRun:
    """The controller under test on the scenario: its KPIs and, unless left out (results.json
    keeps the series in timeseries/*.csv), its trajectory."""

    kpis: dict[str, Any]
    trajectory: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kpis": self.kpis}
        if self.trajectory is not None:
            out["trajectory"] = self.trajectory
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> TestedRun | None:
        if data is None:
            return None
        return cls(kpis=dict(data.get("kpis") or {}), trajectory=data.get("trajectory"))


@dataclass(frozen=True)
class ScenarioResult:
    """One scenario's result. ``reference`` is the optimal reference PID as
    ``reference.OptimizationResult.to_dict`` gives it with its ``kpis`` and ``trajectory`` (and
    the cross-check's ``cross_checked``, ``beaten_by``, ``cross_nfev``); ``eta`` the KPI
    ratio optimal / tested, None where there is none; ``suggested`` the recommended
    suggestion's run on it ({"kp", "ti", "td", "trajectory"}), which the summary adds (only
    then is the key there)."""

    index: int
    parameters: dict[str, float]
    status: str = OK
    error: ScenarioError | None = None
    warnings: list[str] = field(default_factory=list)
    tested: TestedRun | None = None
    reference: dict[str, Any] | None = None
    eta: float | None = None
    feasible: bool | None = None
    start_saturated: bool | None = None
    infeasible_reason: str | None = None
    start: Start | None = None
    suggested: dict[str, Any] | None = None

    @property
    def ok(self) -> bool:
        return self.status == OK

    def to_dict(self) -> dict[str, Any]:
        out = {
            "index": self.index,
            "parameters": self.parameters,
            "status": self.status,
            "error": None if self.error is None else self.error.to_dict(),
            "warnings": self.warnings,
            "tested": None if self.tested is None else self.tested.to_dict(),
            "reference": self.reference,
            "eta": self.eta,
            "feasible": self.feasible,
            "start_saturated": self.start_saturated,
            "infeasible_reason": self.infeasible_reason,
            "start": None if self.start is None else self.start.to_dict(),
        }
        if self.suggested is not None:
            out["suggested"] = self.suggested
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ScenarioResult:
        return cls(
            index=int(data["index"]),
            parameters=dict(data.get("parameters") or {}),
            status=data.get("status") or FAILED,
            error=ScenarioError.from_dict(data.get("error")),
            warnings=list(data.get("warnings") or []),
            tested=TestedRun.from_dict(data.get("tested")),
            reference=None if data.get("reference") is None else dict(data["reference"]),
            eta=data.get("eta"),
            feasible=data.get("feasible"),
            start_saturated=data.get("start_saturated"),
            infeasible_reason=data.get("infeasible_reason"),
            start=Start.from_dict(data.get("start")),
            suggested=None if data.get("suggested") is None else dict(data["suggested"]),
        )


def failed(scenario: Mapping[str, Any], error: Any) -> ScenarioResult:
    """A scenario (of ``plan``: index and parameters) that could not run, with ``error``'s
    reason (see :meth:`ScenarioError.of`)."""
    return ScenarioResult(
        index=scenario["index"],
        parameters=dict(scenario.get("parameters") or {}),
        status=FAILED,
        error=ScenarioError.of(error),
    )


def failed_result(scenario: Mapping[str, Any], error: Any) -> dict[str, Any]:
    """:func:`failed` as the dict every stage hands on."""
    return failed(scenario, error).to_dict()


@dataclass(frozen=True)
class EtaStats:
    """Mean, median, min and max of eta over the scenarios that count (None without any)."""

    mean: float | None = None
    median: float | None = None
    min: float | None = None
    max: float | None = None

    def to_dict(self) -> dict[str, float | None]:
        return {"mean": self.mean, "median": self.median, "min": self.min, "max": self.max}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> EtaStats:
        data = data or {}
        return cls(data.get("mean"), data.get("median"), data.get("min"), data.get("max"))


#: The summary's fields in the order results.json has them; the suggestion's further parts
#: (``Summary.parts``) and ``suggestion_error`` follow them.
_SUMMARY_FIELDS = (
    "n_scenarios",
    "n_ok",
    "n_failed",
    "n_infeasible",
    "failed",
    "infeasible",
    "n_start_saturated",
    "start_saturated",
    "kpi",
    "eta",
    "worst_cases",
    "cluster",
    "suggestion",
    "verification",
    "cross_kpi",
    "warnings",
    "units",
)


@dataclass
class Summary:
    """The summary of a run: counts (the failed with their errors, the infeasible and those
    that start saturated by index), the index KPI and eta's statistics, the worst cases and the
    cluster of their optima, the suggestion and its verification, the cross-check's KPI count,
    warnings and units; ``parts`` holds the suggestion's further parts (cluster_choice,
    tested_checks, holdout, scheduling, comparison), ``suggestion_error`` why there is no
    suggestion when its re-simulations could not run."""

    n_scenarios: int
    n_ok: int
    n_failed: int
    n_infeasible: int
    failed: list[dict[str, Any]]
    infeasible: list[int]
    n_start_saturated: int
    start_saturated: list[int]
    kpi: str
    eta: EtaStats
    worst_cases: list[int] = field(default_factory=list)
    cluster: dict[str, Any] | None = None
    suggestion: dict[str, Any] | None = None
    verification: dict[str, Any] | None = None
    cross_kpi: Any = None
    warnings: list[str] = field(default_factory=list)
    units: dict[str, Any] = field(default_factory=dict)
    parts: dict[str, Any] = field(default_factory=dict)
    suggestion_error: ScenarioError | None = None

    def to_dict(self) -> dict[str, Any]:
        out = {name: getattr(self, name) for name in _SUMMARY_FIELDS}
        out["eta"] = self.eta.to_dict()
        out.update(self.parts)
        if self.suggestion_error is not None:
            out["suggestion_error"] = self.suggestion_error.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Summary:
        known = {name: data.get(name) for name in _SUMMARY_FIELDS}
        known["eta"] = EtaStats.from_dict(data.get("eta"))
        rest = {
            k: v for k, v in data.items() if k not in _SUMMARY_FIELDS and k != "suggestion_error"
        }
        return cls(
            **known,
            parts=rest,
            suggestion_error=ScenarioError.from_dict(data.get("suggestion_error")),
        )
