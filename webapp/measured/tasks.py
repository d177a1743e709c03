"""Celery tasks of the measured data: a calibration, run by ``calibrations.run``, and the replay
of a measured step (``replays``), both FMU code, run here in the worker and never in the web
process."""

from __future__ import annotations

import functools
import logging

from celery import shared_task
from celery.exceptions import SoftTimeLimitExceeded
from django.db import InterfaceError, OperationalError

from assessment.errors import LoopcheckError
from assessment.loop import sandbox
from assessment.measured.replay import replay_step
from webapp.measured import calibrations, replays, steps
from webapp.measured.models import Trend

log = logging.getLogger("webapp.measured")


@shared_task(
    acks_late=True,
    ignore_result=True,
    autoretry_for=(OperationalError, InterfaceError),
    retry_backoff=1,
    max_retries=5,
)
def run_calibration(calibration_id: int) -> None:
    """Calibrate, storing progress and result on the Calibration row (a finished one is left
    as it is, so a task delivered again does nothing)."""
    calibrations.run(calibration_id)


@shared_task(
    acks_late=True,
    ignore_result=True,
    soft_time_limit=replays.LIMIT_S,
    time_limit=replays.LIMIT_S + 30,
)
def replay_measured_step(key: str, trend_id: int, loop: dict, controller: dict, n: int) -> None:
    """Replay step ``n`` of ``loop`` on the trend's model in this process's sandbox (a crash or
    a hang of the FMU ends the replay with the reason, not the worker) and store the outcome
    under ``key`` for the page and the API that asked (``replays.ask``)."""
    try:
        trend = Trend.objects.select_related("system_model").get(pk=trend_id)
        config, series, step, keywords = steps.replay_job(trend, loop, controller, n)
        call = functools.partial(replay_step, **keywords)
        result = sandbox.shared().call(call, config, series, step)
    except Trend.DoesNotExist:
        replays.store(key, error="the trend was deleted")
    except SoftTimeLimitExceeded:
        replays.store(key, error=f"the replay ran longer than its limit of {replays.LIMIT_S:g} s")
    except LoopcheckError as exc:  # the sandbox's too: a crash, a hang, a limit
        replays.store(key, error=exc.message)
    except ValueError as exc:
        replays.store(key, error=str(exc))
    else:
        replays.store(key, result=result)
