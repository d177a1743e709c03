"""Celery task of the measured data: a calibration, run by ``calibrations.run``."""

from __future__ import annotations

from celery import shared_task
from django.db import InterfaceError, OperationalError

from webapp.measured import calibrations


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
