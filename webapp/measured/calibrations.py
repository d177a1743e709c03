"""Calibrations of a trend's system model: the engine's calibration config built from a request
(no server paths in it), the run with its progress stored, and the calibrated model stored as a
new version of the system model.

A request is the part of a calibration config (``assessment/config/schema/calibration.schema.json``)
that is the engineer's: goals, tuners with bounds, classes, validation, parameters held fixed,
warmup, method, seed and max_evaluations. The FMU, the trend file with its reading options and
units, and the FMU inputs come from the trend and its mapping.
"""

from __future__ import annotations

import json
import logging
import math
import time

from django.db import transaction
from django.utils import timezone

from assessment.errors import ConfigError, ConfigIssue, LoopcheckError
from assessment.measured.calibration_config import load_calibration
from webapp.assessments import blobs
from webapp.assessments.figures import figure_json
from webapp.assessments.models import SystemModel
from webapp.measured import clock, leases
from webapp.measured.models import Calibration, CalibrationStatus, Trend
from webapp.measured.trendfile import local_file, options_of, variables

log = logging.getLogger("webapp.measured")


REQUEST_KEYS = (
    "parameters",
    "goals",
    "tuners",
    "classes",
    "validation",
    "warmup",
    "method",
    "seed",
    "max_evaluations",
    "screening",
    "identifiability",
)
#: Seconds between two progress writes of a running calibration.
PROGRESS_EVERY = 0.3


def engine_config(trend: Trend, request: dict) -> dict:
    """The calibration config the engine runs: ``request`` with this host's paths of the FMU
    and the trend, the trend's options and units, and its mapped inputs."""
    model = trend.system_model
    options = options_of(trend.options)
    known = variables(model)
    inputs = {
        m["variable"]: point
        for point, m in trend.mapping.items()
        if known.get(m["variable"], {}).get("causality") == "input"
    }
    units = {p: m["unit"] for p, m in trend.mapping.items() if m.get("unit")}
    config = {k: request[k] for k in REQUEST_KEYS if k in request}
    # A model version's values are the model: held unless tuned or given.
    held = {k: v for k, v in model.parameters.items() if k not in _tuned(request)}
    config["parameters"] = {**held, **(request.get("parameters") or {})}
    config.update(
        name=request.get("name") or f"calibration of {model.name}",
        fmu=str(blobs.fmu_path(model)),
        trend={
            "file": str(local_file(trend)),
            "timezone": options["timezone"],
            "time_column": options["time_column"],
            "units": units,
            "change_of_value": options["change_of_value"],
            # read as the upload was: the same separator, decimal mark and time order
            **{k: options[k] for k in ("separator", "decimal", "order", "duplicates")},
        },
        step=options["step"],
        max_gap=options["max_gap"],
        inputs=inputs,
    )
    return config


def _tuned(request: dict) -> set:
    tuners = request.get("tuners")
    if not isinstance(tuners, list):
        return set()
    return {t.get("name") for t in tuners if isinstance(t, dict)}


def check(trend: Trend, request: dict) -> list[ConfigIssue]:
    """Every problem of ``request`` on this trend (schema, model description, trend), with
    the JSON pointers of the config (none when it can run)."""
    if not trend.mapping:
        return [ConfigIssue("/inputs", "map the trend's points to the FMU's variables first")]
    try:
        load_calibration(engine_config(trend, request))
    except ConfigError as exc:
        return list(exc.issues)
    except LoopcheckError as exc:
        return [ConfigIssue("", exc.message)]
    return []


def start(trend: Trend, request: dict, user, *, name: str = "") -> Calibration:
    """Store a calibration of ``trend`` and queue its task once the transaction commits."""
    calibration = Calibration.objects.create(
        site=trend.site,
        trend=trend,
        name=name or request.get("name") or f"calibration of {trend.name}",
        request=request,
        progress={"percent": 0.0, "phase": "queued"},
        created_by=user,
    )
    pk = calibration.pk
    transaction.on_commit(lambda: _send(pk))
    return calibration


def _send(pk: int) -> None:
    try:
        leases.send(pk)  # by name: tasks.py loads the engine's FMU layer
    except Exception as exc:  # noqa: BLE001 - kombu's and redis's connection errors differ
        log.warning("could not queue calibration %s", pk, exc_info=True)
        Calibration.objects.filter(pk=pk).update(
            status=CalibrationStatus.FAILED,
            error={
                "code": "broker_unavailable",
                "message": f"the task queue cannot be reached ({exc})",
            },
            finished_at=timezone.now(),
        )


ACTIVE = (CalibrationStatus.QUEUED, CalibrationStatus.RUNNING)


class Cancelled(Exception):
    """The calibration was cancelled while it ran."""


def cancel(calibration: Calibration) -> bool:
    """Stop a queued or running calibration: it is marked cancelled, a queued task does
    nothing, a running one stops at its next progress report. False when it was not active."""
    updated = Calibration.objects.filter(pk=calibration.pk, status__in=ACTIVE).update(
        status=CalibrationStatus.CANCELLED, finished_at=timezone.now()
    )
    return bool(updated)


class _Progress:
    """The engine's progress reports as a percentage stored on the row (at most every
    PROGRESS_EVERY s). Each stage is an equal share; within one, its Morris or one-at-a-time
    screening simulations (their total comes with the first report) and then the fit's
    simulations against what the fit is expected to take: eight Jacobian rounds (p + 1
    simulations each) at first, and once it runs past that one round more than it has spent,
    never more than its budget. So the bar moves with every simulation of the fit, never goes
    back, and reaches its stage's end only when the stage is done."""

    def __init__(self, pk: int, setup):
        self.pk = pk
        self.stages = [c.name for c in setup.classes]
        self.round = {c.name: len(c.tuners) + 1 for c in setup.classes}
        self.screening: dict[str, int] = {}
        self.last = 0.0

    def expected(self, stage: str, evaluations: int, budget: int | None) -> int:
        """Simulations the fit of ``stage`` is expected to take, ``evaluations`` spent."""
        per_round = self.round.get(stage, 1)
        expected = max(8 * per_round, evaluations + per_round)
        return min(expected, budget) if budget else expected

    def percent(self, info: dict) -> float:
        stage = info.get("stage")
        i = self.stages.index(stage) if stage in self.stages else 0
        if info.get("phase") == "screening":
            total = self.screening.setdefault(stage, max(1, int(info.get("total") or 1)))
            within = info.get("done", 0) / (total + self.expected(stage, 0, None))
        else:
            screened = self.screening.get(stage, 0)
            spent = int(info.get("evaluations") or 0)
            fit = max(self.expected(stage, spent, info.get("budget")), spent + 1)
            within = (screened + spent) / (screened + fit)
        return round(min(99.9, 100.0 * (i + within) / max(1, len(self.stages))), 1)

    def __call__(self, info: dict) -> None:
        now = time.monotonic()
        if now - self.last < PROGRESS_EVERY:
            return
        self.last = now
        objective = info.get("objective")
        progress = {
            "percent": self.percent(info),
            "phase": info.get("phase"),
            "stage": info.get("stage"),
            "evaluations": info.get("evaluations"),
            "budget": info.get("budget"),
            "objective": objective if objective is None or math.isfinite(objective) else None,
        }
        running = Calibration.objects.filter(pk=self.pk, status=CalibrationStatus.RUNNING)
        if not running.update(progress=progress):
            raise Cancelled  # cancelled meanwhile: the calibration stops here


def run(pk: int) -> None:
    """Run calibration ``pk``: load its setup here, calibrate in a sandbox (a supervised child
    process: an FMU that crashes, hangs or exceeds a limit fails the calibration with the
    reason, and this process goes on), store the result and the fit figure; a config or
    simulation problem fails it with its message. In a worker (``measured/tasks.py``): the
    web process never loads the sandbox's FMU code."""
    # FMU code: in workers only. The child's modules load here, before the sandbox forks: an
    # import of seconds there (scipy's optimisers) would look like a hung FMU.
    import scipy.optimize  # noqa: F401

    from assessment.loop import sandbox
    from assessment.measured import calibration as _engine  # noqa: F401
    from assessment.measured.calibration_report import fit_figure

    calibration = Calibration.objects.select_related("trend__system_model").get(pk=pk)
    if calibration.status not in (CalibrationStatus.QUEUED, CalibrationStatus.RUNNING):
        return  # done, failed or cancelled
    Calibration.objects.filter(pk=pk, status__in=ACTIVE).update(
        status=CalibrationStatus.RUNNING, started_at=timezone.now()
    )
    box = sandbox.Sandbox()
    try:
        setup = load_calibration(engine_config(calibration.trend, calibration.request))
        zone = clock.zone_of(calibration.site).key  # the pages show the site's time
        # The progress comes back from the child as reports; a cancel seen there kills it.
        result, simulated = box.call(calibrate_job, setup, on_report=_Progress(pk, setup))
        figure = figure_json(fit_figure(setup, simulated, result, zone=zone))
    except Cancelled:
        return
    except ConfigError as exc:
        _fail(
            pk,
            {"code": exc.code, "message": exc.message, "issues": [i.to_dict() for i in exc.issues]},
        )
        return
    except (LoopcheckError, ValueError) as exc:
        message = getattr(exc, "message", None) or str(exc)
        _fail(pk, {"code": getattr(exc, "code", "calibration_failed"), "message": message})
        return
    finally:
        box.close()
    result = json_ready(result)
    result.pop("fmu", None)  # a path of the worker host
    result["config"]["fmu"] = calibration.trend.system_model.original_filename
    result["config"]["trend"]["file"] = calibration.trend.original_filename
    Calibration.objects.filter(pk=pk, status=CalibrationStatus.RUNNING).update(
        status=CalibrationStatus.DONE,
        result=result,
        figure=figure,
        progress={"percent": 100.0, "phase": "done", "evaluations": result["simulations"]},
        finished_at=timezone.now(),
    )


def calibrate_job(setup) -> tuple[dict, dict]:
    """The calibration of ``setup`` and the simulated series at its values, run in the
    sandbox's child: its progress goes to the parent as the sandbox's reports."""
    from assessment.loop import sandbox  # FMU code: in workers only
    from assessment.measured.calibration import calibrate, simulated_series

    result = calibrate(setup, progress=sandbox.report)
    values = {name: p["value"] for name, p in result["parameters"].items()}
    return result, simulated_series(setup, values)


def json_ready(value):
    """``value`` as the database's JSON holds it: numpy numbers as Python's, NaN and the
    infinities as None."""
    text = json.dumps(value, default=lambda o: o.item())
    return json.loads(text, parse_constant=lambda _: None)


def _fail(pk: int, error: dict) -> None:
    Calibration.objects.filter(pk=pk, status__in=ACTIVE).update(
        status=CalibrationStatus.FAILED, error=error, finished_at=timezone.now()
    )


def recovery(result: dict) -> list[dict]:
    """One row per tuner: value, start, bounds, unit, standard error, relative standard
    error, the tuners it correlates with, identifiable and why not."""
    rows = []
    last = {}
    for stage in result.get("stages") or []:
        for name, u in ((stage.get("uncertainty") or {}).get("tuners") or {}).items():
            last[name] = u
    for name, p in (result.get("parameters") or {}).items():
        rows.append(
            {"name": name, **p, "correlated_with": last.get(name, {}).get("correlated_with", [])}
        )
    return rows


def screening(result: dict) -> list[dict]:
    """The screening ranking: the result's own (``result["screening"]``) when it has one,
    else each stage's one-at-a-time ranking, named by stage."""
    if result.get("screening"):
        return [{"stage": None, **row} for row in result["screening"]]
    return [
        {"stage": stage["name"], **row}
        for stage in result.get("stages") or []
        for row in stage.get("screening") or []
    ]


def store_version(calibration: Calibration, user) -> SystemModel:
    """The calibrated model as a new version of the trend's system model: the same FMU, the
    parent's parameter values, those held fixed during the calibration and the calibrated ones
    over them, the parent's bundled system type, the next version number of
    the site's models of that FMU. Returns the version already stored if there is one."""
    if calibration.model_version_id:
        return calibration.model_version
    if calibration.status != CalibrationStatus.DONE or not calibration.result:
        raise ValueError("only a finished calibration can be stored as a model version")
    parent = calibration.trend.system_model
    calibrated = {n: p["value"] for n, p in calibration.result["parameters"].items()}
    # The parameters held during the calibration are part of the model that was fitted.
    held = (calibration.result.get("config") or {}).get("parameters") or {}
    with transaction.atomic():
        family = SystemModel.objects.select_for_update().filter(
            site_id=parent.site_id, sha256=parent.sha256
        )
        number = 1 + max([m.version for m in family] or [0])
        root = parent
        while root.parent_id:
            root = root.parent
        version = SystemModel(
            site_id=parent.site_id,
            name=f"{root.name} v{number}",
            description=f"{parent.name} calibrated by '{calibration.name}'",
            original_filename=parent.original_filename,
            sha256=parent.sha256,
            size_bytes=parent.size_bytes,
            fmi_version=parent.fmi_version,
            model_name=parent.model_name,
            model_info=parent.model_info,
            warnings=parent.warnings,
            uploaded_by=user,
            parent=parent,
            version=number,
            parameters={**parent.parameters, **held, **calibrated},
            system_type=parent.system_type,
        )
        version.file.name = parent.file.name  # the same stored FMU
        version.save()
        calibration.model_version = version
        calibration.save(update_fields=["model_version"])
    return version
